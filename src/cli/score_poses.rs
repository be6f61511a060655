//! `halflow score-poses`: the KITTI odometry metric of any pose file, so ours
//! and the baselines (ICP, KISS-ICP) are scored by the same code.

use std::path::PathBuf;

use halflow::io;
use halflow::odometry::{self, MetricResult};
use halflow::{Error, Result};

use super::frame_note::frame_mismatch_note;
use super::outputs::check_outputs;

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow score-poses poses.txt --gt sim/poses.txt
  halflow score-poses baselines/kiss.txt --gt sim/poses.txt --json kiss-score.json

Both files: KITTI format (12 numbers a line, one pose per scan, the same
frame and the same number of poses). Prints the KITTI devkit metric over
lengths 100..800 m (first frames every 10th), t_err in % and r_err in
deg/100m, and a table per length; a sequence too short for any 100 m
segment gets the same formula over shorter lengths, labelled as NOT the
KITTI metric. This is the scoring `halflow odometry --gt` prints, with its
note when the two files travel along different axes (different frames).")]
pub struct Args {
    /// Estimated poses (KITTI format).
    est: PathBuf,
    /// Ground-truth poses (KITTI format, same frame and length as EST).
    #[arg(long)]
    gt: PathBuf,
    /// Also write the result (overall and per length) as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// One row per segment length: length, t_err, r_err, segment count.
fn per_length_table(m: &MetricResult) -> String {
    let mut out = format!("{:>9}  {:>9}  {:>14}  {:>8}\n", "length", "t_err %", "r_err deg/100m", "segments");
    for l in &m.per_length {
        out += &format!("{:>7} m  {:>9.4}  {:>14.4}  {:>8}\n", l.length_m, l.t_err_pct, l.r_err_deg_per_100m, l.n_segments);
    }
    out
}

pub fn run(a: Args) -> Result<()> {
    if let Some(j) = &a.json {
        check_outputs(&[j], &[&a.est, &a.gt])?;
    }
    let est = odometry::read_rigid_poses(&a.est)?;
    let gt = odometry::read_rigid_poses(&a.gt)?;
    if est.len() != gt.len() {
        return Err(Error::file(&a.est, format!("{} poses but the ground truth {} has {}", est.len(), a.gt.display(), gt.len())));
    }
    for (path, poses) in [(&a.est, &est), (&a.gt, &gt)] {
        if let Some(k) = odometry::first_non_finite(poses) {
            return Err(Error::file(path, format!("pose {} holds a NaN or infinite number", k + 1)));
        }
    }
    let hint = "halflow odometry writes the Velodyne frame unless --calib turns it into KITTI's camera-0 frame";
    if let Some(note) = frame_mismatch_note(&gt, &est, hint) {
        eprintln!("note: {}: {note}", a.gt.display());
    }
    let m = odometry::kitti_or_short_metric(&gt, &est)
        .map_err(|e| Error::file(&a.est, format!("against {}: {e}", a.gt.display())))?;
    println!("{}: {} poses against {}", a.est.display(), est.len(), a.gt.display());
    println!("{}", m.summary());
    print!("{}", per_length_table(&m));
    if let Some(j) = &a.json {
        let doc = serde_json::json!({ "est": a.est, "gt": a.gt, "poses": est.len(), "metric": m });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| Error::file(j, e.to_string()))?;
        io::atomic_write(j, |w| w.write_all(text.as_bytes()))?;
        eprintln!("wrote {}", j.display());
    }
    Ok(())
}
