//! `halflow odometry`: poses from scene flow over a folder of scans.

use std::path::{Path, PathBuf};

use halflow::io;
use halflow::odometry::{self, Rigid, Solver};
use halflow::refine::EgoOptions;
use halflow::scan_flow::{net_to_velodyne, pair_increments, refined_pair_increments, Region};
use halflow::{Error, Result};

use super::common::{EngineArgs, RefineArg};
use super::frame_note::frame_mismatch_note;
use super::outputs::check_outputs;
use super::resume;

#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub enum SolverArg {
    /// One closed-form SVD (Kabsch) on all network points, as the paper.
    Plain,
    /// Iteratively reweighted SVD with Cauchy weights (c = 0.1 m, 3 passes): robust to moving objects.
    Cauchy,
}

impl SolverArg {
    fn name(self) -> String {
        clap::ValueEnum::to_possible_value(&self).map(|v| v.get_name().to_owned()).unwrap_or_default()
    }

    fn solver(self) -> Solver {
        match self {
            SolverArg::Plain => Solver::Plain,
            SolverArg::Cauchy => Solver::cauchy_default(),
        }
    }
}

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow odometry seq00/velodyne -o poses.txt
  halflow odometry data/kitti-00 --calib data/kitti-00/calib.txt --gt data/kitti-00/poses.txt --plot traj.png
  halflow odometry sim/velodyne --gt sim/poses.txt --solver plain
  halflow odometry sim/velodyne --gt sim/poses.txt --solver cauchy,plain -o ours.txt
      one network pass per pair, both fits: ours.txt (cauchy) and ours-plain.txt
  halflow odometry drive.bag --topic /velodyne_points -o poses.txt
      poses.txt and poses.times.txt (each pose's message header stamp)

Every .bin in DIR, in name order; for each consecutive pair the network's
flow, a rigid fit, and the chained pose (KITTI format, 12 numbers a line,
first pose identity). Poses are in the Velodyne frame, or in the camera-0
frame with --calib (as KITTI ground truth is). The pose file is rewritten
after every pair, so an interrupted run leaves a valid prefix; --resume
continues from it. Several solvers (--solver a,b,...) share each pair's
network pass: the first writes OUTPUT, each other one <stem>-<solver>.<ext>
beside it (poses.txt -> poses-plain.txt); --resume continues all of them
from the shortest. With --gt: the KITTI devkit metric (100..800 m), or for
shorter sequences the same formula over shorter lengths (labelled), one line
per solver. --plot draws the first solver's trajectory.

A recording (ROS 1 .bag; ROS 2 bag folder, or its .db3 or .mcap file; a
plain .mcap) with --topic: that topic's sensor_msgs/PointCloud2 messages
in stored order are the scans (taken in the sensor frame, x forward, y left,
z up, as Velodyne scans; invalid points dropped). Without --topic the error
lists the topics with their types and message counts. Every message is
checked before the run; OUTPUT's <stem>.times.txt gets each pose's
header stamp (seconds, 9 decimals), one line per pose.")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// Folder of KITTI Velodyne .bin scans, or a recording (with --topic).
    dir: PathBuf,
    /// The sensor_msgs/PointCloud2 topic of a recording.
    #[arg(long)]
    topic: Option<String>,
    /// Output poses (KITTI format) of the first solver.
    #[arg(short, long, default_value = "poses.txt")]
    output: PathBuf,
    /// KITTI calib.txt with Tr (velodyne -> camera 0): write camera-frame poses.
    #[arg(long)]
    calib: Option<PathBuf>,
    /// Ground-truth poses (same frame as the output) to score against: one
    /// pose per scan, each finite, rigid and within 1e14 m, over a path long
    /// enough to score (at least 0.1 m). Checked before the run: a bad file
    /// fails at once and writes nothing. Should scoring still fail after the
    /// run, the poses are kept, one warning line says why, and the exit is 0.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Trajectory picture (PNG), estimate vs ground truth.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Rigid fit(s) of each pair's flow, comma-separated (e.g. cauchy,plain).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "cauchy")]
    solver: Vec<SolverArg>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue an interrupted run from the poses already in the output(s).
    #[arg(long)]
    resume: bool,
    /// Use all points (default: the paper's region, 0 < depth < 35 m, ground removed).
    #[arg(long)]
    no_region: bool,
    /// on: each pair's rigid fit of the network's flow starts a point-to-plane
    /// registration of the whole scans (every point, ground thinned), beside
    /// a constant-velocity prediction and no motion; the registration's
    /// motion is the pose increment (the fit where the registration is not
    /// trustworthy, with a note). off: the rigid fit alone.
    #[arg(long, value_enum, default_value_t = RefineArg::On)]
    refine: RefineArg,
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

/// OUTPUT for the first solver, `<stem>-<solver>.<ext>` beside it for the others.
fn output_paths(output: &Path, solvers: &[SolverArg]) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for (i, s) in solvers.iter().enumerate() {
        if solvers[..i].contains(s) {
            return Err(Error::invalid(format!("--solver lists {} twice", s.name())));
        }
        if i == 0 {
            paths.push(output.to_path_buf());
            continue;
        }
        let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let name = match output.extension() {
            Some(ext) => format!("{stem}-{}.{}", s.name(), ext.to_string_lossy()),
            None => format!("{stem}-{}", s.name()),
        };
        paths.push(output.with_file_name(name));
    }
    Ok(paths)
}

pub fn run(a: Args) -> Result<()> {
    let files = super::recording_args::scans(&a.dir, a.topic.as_deref(), scans)?;
    let outputs = output_paths(&a.output, &a.solver)?;
    let times = files.times_path(&a.output);
    let mut written: Vec<&Path> = outputs.iter().map(PathBuf::as_path).collect();
    written.extend(a.plot.as_deref());
    written.extend(times.as_deref());
    let mut inputs: Vec<&Path> = files.input_paths();
    inputs.extend([&a.calib, &a.gt, &a.engine.weights].into_iter().flatten().map(PathBuf::as_path));
    check_outputs(&written, &inputs)?;
    a.engine.preset()?;
    let tr = a.calib.as_deref().map(io::read_calib_tr).transpose()?.map(|m| Rigid::from_matrix(&m));
    // Read before the (long) run so a bad GT file fails at once.
    let gt: Option<Vec<Rigid>> = a.gt.as_deref().map(odometry::read_rigid_poses).transpose()?;
    if let (Some(gt), Some(path)) = (&gt, &a.gt) {
        // One per scan, finite, rigid, a path the metric can score: else nothing is written.
        odometry::check_ground_truth(gt, files.len()).map_err(|m| Error::file(path, m))?;
    }
    let solvers: Vec<Solver> = a.solver.iter().map(|s| s.solver()).collect();
    let mut all_poses: Vec<Vec<Rigid>> =
        if a.resume { resume::poses_done(&outputs, files.len(), &a.dir)? } else { vec![vec![Rigid::identity()]; solvers.len()] };
    let region = if a.no_region { Region::ALL } else { Region::LIDAR };
    // Every scan read and checked before any pose is written: a bad scan in
    // the middle fails now, leaving no poses behind.
    files.check_all(all_poses[0].len() - 1, region, "--no-region")?;
    let engine = a.engine.engine()?;
    let frame_name = if tr.is_some() { "camera 0" } else { "Velodyne" };
    eprintln!("{} scans, engine on {}; poses in the {frame_name} frame", files.len(), engine.gpu().describe());
    let bar = indicatif::ProgressBar::new((files.len() - 1) as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs, {elapsed} elapsed, ETA {eta}").unwrap());
    let start = all_poses[0].len() - 1;
    bar.set_position(start as u64);
    let mut prev: Option<Vec<[f32; 3]>> = None;
    // The last pair's increment (network frame): the constant-velocity start of the next registration.
    let mut last_increment: Option<Rigid> = None;
    let mut reader = files.reader(start);
    for _ in start..files.len() - 1 {
        let pc1 = match prev.take() {
            Some(p) => p,
            None => reader.next_scan()?,
        };
        let pc2 = reader.next_scan()?;
        // One network pass, one fit per solver (each refined by registration with --refine on).
        let incs = if a.refine == RefineArg::On {
            let mut notes = Vec::new();
            let prior = last_increment.as_ref();
            let refined = refined_pair_increments(
                &engine,
                &pc1,
                &pc2,
                region,
                &solvers,
                a.seed,
                prior,
                &EgoOptions::default(),
                &mut notes,
            )?;
            for n in notes {
                bar.suspend(|| eprintln!("note: pair {}: {n}", all_poses[0].len() - 1));
            }
            refined.into_iter().map(|(inc, _)| inc).collect()
        } else {
            pair_increments(&engine, &pc1, &pc2, region, &solvers, a.seed)?
        };
        last_increment = incs.first().copied();
        // Chained in the output frame (next_output_pose), so a resumed run continues
        // from the file's own numbers and writes the same bytes.
        for ((inc, poses), path) in incs.iter().zip(&mut all_poses).zip(&outputs) {
            let next = odometry::next_output_pose(&poses[poses.len() - 1], &net_to_velodyne(inc), tr.as_ref());
            poses.push(next);
            io::write_poses(path, &poses.iter().map(|p| p.to_matrix()).collect::<Vec<_>>())?;
        }
        prev = Some(pc2);
        bar.inc(1);
    }
    bar.finish_and_clear();
    for (poses, path) in all_poses.iter().zip(&outputs) {
        // Again at the end: a resumed run with nothing left to do still leaves equal lengths.
        io::write_poses(path, &poses.iter().map(|p| p.to_matrix()).collect::<Vec<_>>())?;
        println!("wrote {}: {} poses ({frame_name} frame)", path.display(), poses.len());
    }
    if let Some(times) = files.write_times(&a.output, all_poses[0].len())? {
        println!("wrote {}: pose times", times.display());
    }
    if let (Some(gt), Some(gt_path)) = (&gt, &a.gt) {
        let ours = &all_poses[0];
        let hint = if tr.is_some() {
            "drop --calib if the ground truth is in the Velodyne frame"
        } else {
            "if it is KITTI camera-0 poses, add --calib with the sequence's calib.txt (Tr)"
        };
        if let Some(note) = frame_mismatch_note(gt, ours, hint) {
            eprintln!("note: {}: {note}", gt_path.display());
        }
        for ((poses, s), path) in all_poses.iter().zip(&a.solver).zip(&outputs) {
            // The poses are valid whatever the score: a metric failing now is a warning, exit 0.
            match odometry::kitti_or_short_metric(&gt[..poses.len()], poses) {
                Ok(m) => println!("{}: {}", s.name(), m.summary()),
                Err(e) => {
                    eprintln!("warning: {}: {} kept, not scored against {}: {e}", s.name(), path.display(), gt_path.display())
                }
            }
        }
    }
    let poses = &all_poses[0];
    if let Some(png) = &a.plot {
        let est = odometry::positions(poses);
        let gtp = gt.as_ref().map(|g| odometry::positions(&odometry::relative_to_first(&g[..poses.len()])));
        let view = if tr.is_some() { halflow::viz::TopView::Camera } else { halflow::viz::TopView::Velodyne };
        let opts = halflow::viz::TrajectoryOptions { view, ..Default::default() };
        halflow::viz::trajectory_plot(gtp.as_deref(), &est, &opts)?.save_png(png)?;
        println!("wrote {}", png.display());
    }
    Ok(())
}
