//! `halflow odometry`: poses from scene flow over a folder of scans.

use std::path::{Path, PathBuf};

use halflow::io;
use halflow::odometry::{self, Rigid, Solver};
use halflow::scan_flow::{net_to_velodyne, pair_increment, read_velodyne_scan, Region};
use halflow::{Error, Result};

use super::common::{check_writable, EngineArgs};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum SolverArg {
    /// One closed-form SVD (Kabsch) on all network points, as the paper.
    Plain,
    /// Iteratively reweighted SVD with Cauchy weights (c = 0.1 m, 3 passes): robust to moving objects.
    Cauchy,
}

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow odometry seq00/velodyne -o poses.txt
  halflow odometry data/kitti-00 --calib data/kitti-00/calib.txt --gt data/kitti-00/poses.txt --plot traj.png
  halflow odometry sim/velodyne --gt sim/poses.txt --solver plain

Every .bin in DIR, in name order; for each consecutive pair the network's
flow, a rigid fit, and the chained pose (KITTI format, 12 numbers a line,
first pose identity). Poses are in the Velodyne frame, or in the camera-0
frame with --calib (as KITTI ground truth is). The pose file is rewritten
after every pair, so an interrupted run leaves a valid prefix; --resume
continues from it. With --gt: the KITTI devkit metric (100..800 m), or for
shorter sequences the same formula over shorter lengths (labelled).")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// Folder of KITTI Velodyne .bin scans.
    dir: PathBuf,
    /// Output poses (KITTI format).
    #[arg(short, long, default_value = "poses.txt")]
    output: PathBuf,
    /// KITTI calib.txt with Tr (velodyne -> camera 0): write camera-frame poses.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Ground-truth poses (same frame as the output) to score against.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Trajectory picture (PNG), estimate vs ground truth.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "cauchy")]
    solver: SolverArg,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue an interrupted run from the poses already in OUTPUT.
    #[arg(long)]
    resume: bool,
    /// Use all points (default: the paper's region, 0 < depth < 35 m, ground removed).
    #[arg(long)]
    no_region: bool,
}

fn scans(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bin")))
        .collect();
    v.sort();
    if v.len() < 2 {
        return Err(Error::file(dir, format!("needs at least 2 .bin scans, found {}", v.len())));
    }
    Ok(v)
}

pub fn run(a: Args) -> Result<()> {
    let files = scans(&a.dir)?;
    check_writable(&a.output)?;
    let tr = a.calib.as_deref().map(io::read_calib_tr).transpose()?.map(|m| Rigid::from_matrix(&m));
    let to_out = |p: &[Rigid]| -> Vec<Rigid> {
        let mut out = tr.as_ref().map_or(p.to_vec(), |tr| odometry::to_camera_frame(p, tr));
        // The first pose is the identity in any frame; conjugating it leaves ~1e-8 round-off.
        if let Some(first) = out.first_mut() {
            *first = Rigid::identity();
        }
        out
    };
    let from_out = |p: &[Rigid]| -> Vec<Rigid> { tr.as_ref().map_or(p.to_vec(), |tr| odometry::to_sensor_frame(p, tr)) };
    let solver = match a.solver {
        SolverArg::Plain => Solver::Plain,
        SolverArg::Cauchy => Solver::cauchy_default(),
    };
    let mut increments: Vec<Rigid> = Vec::new();
    if a.resume && a.output.exists() {
        let done: Vec<Rigid> = io::read_poses(&a.output)?.iter().map(Rigid::from_matrix).collect();
        increments = odometry::increments_of(&from_out(&done));
        eprintln!("resuming after {} poses", done.len());
    }
    let engine = a.engine.engine()?;
    let frame_name = if tr.is_some() { "camera 0" } else { "Velodyne" };
    eprintln!("{} scans, engine on {}; poses in the {frame_name} frame", files.len(), engine.gpu().describe());
    let region = if a.no_region { Region::ALL } else { Region::LIDAR };
    let bar = indicatif::ProgressBar::new((files.len() - 1) as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs, {elapsed} elapsed, ETA {eta}").unwrap());
    bar.set_position(increments.len() as u64);
    let mut prev: Option<Vec<[f32; 3]>> = None;
    for k in increments.len()..files.len() - 1 {
        let pc1 = match prev.take() {
            Some(p) => p,
            None => read_velodyne_scan(&files[k])?,
        };
        let pc2 = read_velodyne_scan(&files[k + 1])?;
        let inc = pair_increment(&engine, &pc1, &pc2, region, solver, a.seed)?;
        increments.push(net_to_velodyne(&inc));
        let poses = to_out(&odometry::chain_increments(&increments));
        io::write_poses(&a.output, &poses.iter().map(|p| p.to_matrix()).collect::<Vec<_>>())?;
        prev = Some(pc2);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let poses = to_out(&odometry::chain_increments(&increments));
    println!("wrote {}: {} poses ({frame_name} frame)", a.output.display(), poses.len());

    let gt: Option<Vec<Rigid>> = a.gt.as_deref().map(io::read_poses).transpose()?.map(|g| g.iter().map(Rigid::from_matrix).collect());
    if let Some(gt) = &gt {
        if gt.len() < poses.len() {
            return Err(Error::file(a.gt.as_ref().unwrap(), format!("{} poses for {} scans", gt.len(), poses.len())));
        }
        let gt = odometry::relative_to_first(&gt[..poses.len()]);
        let m = odometry::kitti_metric(&gt, &poses, &odometry::KITTI_LENGTHS, odometry::KITTI_STEP)?;
        let m = if m.n_segments > 0 { m } else { odometry::short_length_metric(&gt, &poses, 1)? };
        println!("{}", m.summary());
    }
    if let Some(png) = &a.plot {
        let est = odometry::positions(&poses);
        let gtp = gt.as_ref().map(|g| odometry::positions(&odometry::relative_to_first(&g[..poses.len()])));
        let view = if tr.is_some() { halflow::viz::TopView::Camera } else { halflow::viz::TopView::Velodyne };
        let opts = halflow::viz::TrajectoryOptions { view, ..Default::default() };
        halflow::viz::trajectory_plot(gtp.as_deref(), &est, &opts)?.save_png(png)?;
        println!("wrote {}", png.display());
    }
    Ok(())
}
