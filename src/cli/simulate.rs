//! `halflow simulate`: synthetic KITTI-style LiDAR sequences (or
//! FlyingThings3D-like pairs) with exact ground truth.

use std::path::PathBuf;

use halflow::sim::{self, SimConfig, SimMode};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Mode {
    /// A procedural street seen by an HDL-64E-like LiDAR (KITTI layout).
    Street,
    /// Random flying shapes seen by a depth camera (HPLFlowNet layout).
    Flying,
}

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow simulate out --frames 200 --seed 1
      200 scans (about 170 m of street) with poses, calib, flow and labels under out/
  halflow simulate out --frames 1100 --seed 2 --kitti-bias
      a 1.1 km sequence, long enough for every KITTI odometry length, with KITTI's elevation bias
  halflow simulate ft3d --mode flying --frames 500 --seed 3
      500 flying-objects pairs: ft3d/000000/{pc1,pc2,flow}.npy, ...

See OUT/README.txt for the file layout.")]
pub struct Args {
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Number of scans (street) or pairs (flying).
    #[arg(long)]
    pub frames: usize,
    /// Seed: the same seed gives the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, value_enum, default_value_t = Mode::Street)]
    pub mode: Mode,
    /// Azimuth columns per scan.
    #[arg(long, default_value_t = 2000)]
    pub columns: usize,
    /// Subtract KITTI's known 0.205 degree from reported elevations.
    #[arg(long)]
    pub kitti_bias: bool,
    /// Moving cars (oncoming, leading and trailing).
    #[arg(long, default_value_t = 6)]
    pub moving_cars: usize,
    /// Pedestrians walking on the sidewalks.
    #[arg(long, default_value_t = 12)]
    pub pedestrians: usize,
    /// Replace an earlier run in OUT.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: Args) -> halflow::Result<()> {
    let cfg = SimConfig {
        mode: match args.mode {
            Mode::Street => SimMode::Street,
            Mode::Flying => SimMode::Flying,
        },
        frames: args.frames,
        seed: args.seed,
        columns: args.columns,
        kitti_bias: args.kitti_bias,
        moving_cars: args.moving_cars,
        pedestrians: args.pedestrians,
        overwrite: args.overwrite,
        ..SimConfig::default()
    };
    cfg.validate()?;
    super::outputs::check_output_folder(&args.out)?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let bar = indicatif::ProgressBar::new(args.frames as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}, eta {eta}") {
            bar.set_style(style);
        }
        bar
    };
    let summary = sim::simulate(&cfg, &args.out, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let mean = summary.points_total as f64 / summary.frames.max(1) as f64;
    let fps = summary.frames as f64 / summary.total_seconds.max(1e-9);
    let cast_ms = 1e3 * summary.cast_seconds / summary.frames.max(1) as f64;
    println!(
        "{}: {} {} in {:.1} s ({fps:.1}/s, {cast_ms:.1} ms casting each); points {:.0} mean ({}..{})",
        args.out.display(),
        summary.frames,
        if cfg.mode == SimMode::Street { "scans" } else { "pairs" },
        summary.total_seconds,
        mean,
        summary.points_min,
        summary.points_max,
    );
    if cfg.mode == SimMode::Street {
        println!(
            "  {:.0} m driven, {} sharp turn(s), {} moving objects",
            summary.distance_m, summary.turns, summary.moving_objects
        );
    }
    Ok(())
}
