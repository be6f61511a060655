//! `odometry --resume`: the poses an interrupted run left, read back exactly
//! (the files hold every f64 to 17 digits), so the resumed file is
//! byte-identical to an uninterrupted run's. A file it cannot extend is refused,
//! naming its first bad line, never cut or overwritten.

use std::path::{Path, PathBuf};

use halflow::odometry::{self, Rigid};
use halflow::{Error, Result};

/// Line number (1-based) of the `k`-th pose (0-based): the pose reader skips blank lines.
fn line_of_pose(path: &Path, k: usize) -> usize {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).nth(k).map_or(k + 1, |(i, _)| i + 1)
}

fn is_identity(p: &Rigid) -> bool {
    let id = Rigid::identity().to_kitti_row();
    p.to_kitti_row().iter().zip(&id).all(|(a, b)| (a - b).abs() <= 1e-9)
}

/// The poses of one earlier output, checked: each line a pose, the first the
/// identity (every run starts there), no more poses than scans.
fn read_one(path: &Path, scans: usize, dir: &Path) -> Result<Vec<Rigid>> {
    let refuse = |line: usize, why: String| Error::file(path, format!("cannot resume: line {line}: {why}"));
    let poses = odometry::read_rigid_poses(path).map_err(|e| match e {
        Error::File { path, msg } => Error::file(path, format!("cannot resume: {msg}")),
        other => other,
    })?;
    if let Some(k) = poses.iter().position(|p| p.to_kitti_row().iter().any(|v| !v.is_finite())) {
        return Err(refuse(line_of_pose(path, k), "a non-finite number".to_string()));
    }
    if !is_identity(&poses[0]) {
        let why = "the first pose is not the identity (not a pose file of `halflow odometry`)".to_string();
        return Err(refuse(line_of_pose(path, 0), why));
    }
    if poses.len() > scans {
        let why = format!("pose {} but {} holds {scans} scans (poses of another sequence?)", scans + 1, dir.display());
        return Err(refuse(line_of_pose(path, scans), why));
    }
    Ok(poses)
}

/// The poses to continue from, one list per output (output frame), all cut to
/// the shortest: outputs are rewritten one after another, so an interruption
/// can leave them one pose apart, and the cut poses come back identical. When
/// some output is missing all start over (from the identity).
pub fn poses_done(outputs: &[PathBuf], scans: usize, dir: &Path) -> Result<Vec<Vec<Rigid>>> {
    let mut done = Vec::new();
    for path in outputs {
        done.push(if path.exists() { Some(read_one(path, scans, dir)?) } else { None });
    }
    let common = if done.iter().all(Option::is_some) { done.iter().flatten().map(Vec::len).min().unwrap_or(1) } else { 1 };
    if done.iter().any(Option::is_some) {
        eprintln!("resuming after {common} poses");
    }
    Ok(done
        .into_iter()
        .map(|poses| match poses {
            Some(mut p) => {
                p.truncate(common);
                p
            }
            None => vec![Rigid::identity()],
        })
        .collect())
}
