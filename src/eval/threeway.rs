//! Threeway EPE (the AV2 scene flow challenge's: foreground dynamic,
//! foreground static, background static, ground counted as background) and
//! the moving-point IoU of a labelled prediction.
//!
//! Classes come from the simulator's per-point files where they exist
//! (`labels/%06d.npy`: 0 static, else the moving object's id;
//! `semantic/%06d.npy`: SemanticKITTI ids, cars and people are foreground);
//! elsewhere a point is dynamic when its ground-truth flow departs from the
//! robust rigid fit of all ground-truth flow (the ego-motion) by more than
//! [`DYNAMIC_M`], and foreground means dynamic (so the foreground-static
//! class is empty).

use std::path::Path;

use serde::Serialize;

use crate::odometry::{solve, Solver};

/// Motion against the ego-motion above which a point is dynamic: 0.05 m
/// between scans, the AV2 challenge's 0.5 m/s at 10 Hz.
pub const DYNAMIC_M: f32 = 0.05;

/// SemanticKITTI classes that are foreground: cars (10, 252), trucks and
/// other vehicles (13-20, 256-259), people and riders (30-32, 253-255).
pub fn is_foreground_class(id: u16) -> bool {
    matches!(id, 10..=20 | 30..=32 | 252..=259)
}

/// Per-point classes of PC1.
#[derive(Clone, Debug, PartialEq)]
pub struct Classes {
    /// Whether each PC1 point moves on its own (beyond the ego-motion).
    pub dynamic: Vec<bool>,
    /// Whether each PC1 point is on a car or a person (or, without labels, dynamic).
    pub foreground: Vec<bool>,
    /// Whether they came from labels files (else from the ground truth's departure from its rigid fit).
    pub labelled: bool,
}

impl Classes {
    /// Classes from the simulator's files beside a `velodyne/%06d.bin` scan, if both are there.
    pub fn from_simulator(scan1: &Path, points: usize) -> Option<Classes> {
        let dir = scan1.parent()?.parent()?;
        let stem = scan1.file_stem()?.to_str()?;
        let labels: Vec<u32> = read_npy_1d(&dir.join("labels").join(format!("{stem}.npy")))?;
        let semantic: Vec<u16> = read_npy_1d(&dir.join("semantic").join(format!("{stem}.npy")))?;
        if labels.len() != points || semantic.len() != points {
            return None;
        }
        let dynamic: Vec<bool> = labels.iter().map(|&l| l != 0).collect();
        let foreground = semantic.iter().zip(&dynamic).map(|(&s, &d)| d || is_foreground_class(s)).collect();
        Some(Classes { dynamic, foreground, labelled: true })
    }

    /// Classes from the ground truth alone (see the module doc).
    pub fn from_flow(pc1: &[[f32; 3]], gt: &[[f32; 3]]) -> Classes {
        let dst: Vec<[f32; 3]> = pc1.iter().zip(gt).map(|(p, f)| [p[0] + f[0], p[1] + f[1], p[2] + f[2]]).collect();
        let dynamic: Vec<bool> = match solve(pc1, &dst, Solver::cauchy_default()) {
            Ok(ego) => pc1
                .iter()
                .zip(&dst)
                .map(|(p, d)| {
                    let q = ego.apply(p.map(|v| v as f64));
                    let e = (0..3).map(|k| (q[k] - d[k] as f64).powi(2)).sum::<f64>().sqrt();
                    e > DYNAMIC_M as f64
                })
                .collect(),
            Err(_) => vec![false; pc1.len()],
        };
        Classes { foreground: dynamic.clone(), dynamic, labelled: false }
    }

    /// The classes of the given rows.
    pub fn select(&self, rows: &[usize]) -> Classes {
        Classes {
            dynamic: rows.iter().map(|&i| self.dynamic[i]).collect(),
            foreground: rows.iter().map(|&i| self.foreground[i]).collect(),
            labelled: self.labelled,
        }
    }
}

fn read_npy_1d<T: npyz::Deserialize>(path: &Path) -> Option<Vec<T>> {
    // Regular files of sane size only (a label array is 1-4 bytes a point).
    let meta = std::fs::metadata(path).ok()?;
    if !meta.is_file() || meta.len() > 1 << 28 {
        return None;
    }
    let bytes = std::fs::read(path).ok()?;
    npyz::NpyFile::new(&bytes[..]).ok()?.into_vec().ok()
}

/// Threeway EPE of one pair (NaN where a class has no point) and its mean
/// over the classes that have points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Threeway {
    /// Mean EPE (metres) of the dynamic points (background ones included).
    pub foreground_dynamic: f64,
    /// Mean EPE (metres) of the static foreground points.
    pub foreground_static: f64,
    /// Mean EPE (metres) of the static background points, ground included.
    pub background_static: f64,
    /// Mean of the three classes that have points.
    pub mean: f64,
    /// Points in each class.
    pub counts: [usize; 3],
}

impl Threeway {
    /// Scores `pred` against `gt` on the classes.
    pub fn score(pred: &[[f32; 3]], gt: &[[f32; 3]], classes: &Classes) -> Threeway {
        let mut sums = [0.0f64; 3];
        let mut counts = [0usize; 3];
        for i in 0..pred.len() {
            let e = (0..3).map(|k| (pred[i][k] as f64 - gt[i][k] as f64).powi(2)).sum::<f64>().sqrt();
            let c = match (classes.foreground[i], classes.dynamic[i]) {
                (true, true) | (false, true) => 0,
                (true, false) => 1,
                (false, false) => 2,
            };
            sums[c] += e;
            counts[c] += 1;
        }
        let avg = |c: usize| if counts[c] == 0 { f64::NAN } else { sums[c] / counts[c] as f64 };
        let classes: Vec<f64> = (0..3).map(avg).filter(|v| !v.is_nan()).collect();
        let mean = if classes.is_empty() { f64::NAN } else { classes.iter().sum::<f64>() / classes.len() as f64 };
        Threeway { foreground_dynamic: avg(0), foreground_static: avg(1), background_static: avg(2), mean, counts }
    }

    /// The mean over pairs of each class (pairs without points in a class left out of it).
    pub fn average(pairs: &[Threeway]) -> Threeway {
        let avg = |f: fn(&Threeway) -> f64| {
            let v: Vec<f64> = pairs.iter().map(f).filter(|v| !v.is_nan()).collect();
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let mut counts = [0; 3];
        for p in pairs {
            for (c, n) in counts.iter_mut().zip(p.counts) {
                *c += n;
            }
        }
        Threeway {
            foreground_dynamic: avg(|t| t.foreground_dynamic),
            foreground_static: avg(|t| t.foreground_static),
            background_static: avg(|t| t.background_static),
            mean: avg(|t| t.mean),
            counts,
        }
    }
}

/// Intersection over union of the predicted and true moving points (NaN
/// when the truth has none: an ego-motion ground truth says nothing of movers).
pub fn moving_iou(predicted: &[bool], truth: &[bool]) -> f64 {
    let both = predicted.iter().zip(truth).filter(|(p, t)| **p && **t).count();
    let either = predicted.iter().zip(truth).filter(|(p, t)| **p || **t).count();
    if !truth.iter().any(|t| *t) {
        f64::NAN
    } else {
        both as f64 / either as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_are_scored_apart() {
        let gt = [[1.0f32, 0.0, 0.0]; 4];
        let pred = [[1.0f32, 0.0, 0.0], [1.5, 0.0, 0.0], [1.0, 0.2, 0.0], [1.0, 0.0, 0.0]];
        let c = Classes { dynamic: vec![false, true, false, false], foreground: vec![false, true, true, false], labelled: true };
        let t = Threeway::score(&pred, &gt, &c);
        assert_eq!(t.counts, [1, 1, 2]);
        assert!((t.foreground_dynamic - 0.5).abs() < 1e-6);
        assert!((t.foreground_static - 0.2).abs() < 1e-6);
        assert_eq!(t.background_static, 0.0);
        assert!((moving_iou(&[true, true, false], &[true, false, false]) - 0.5).abs() < 1e-12);
        assert!(moving_iou(&[false], &[false]).is_nan());
        assert!(moving_iou(&[true], &[false]).is_nan(), "no true movers: undefined");
    }

    #[test]
    fn dynamic_points_depart_from_the_rigid_fit() {
        let pc1: Vec<[f32; 3]> = (0..200).map(|i| [(i % 20) as f32, (i / 20) as f32 * 0.3, 5.0 + (i % 7) as f32]).collect();
        let mut gt = vec![[0.0f32, 0.0, -0.7]; 200];
        for g in gt.iter_mut().take(10) {
            *g = [0.5, 0.0, 0.3];
        }
        let c = Classes::from_flow(&pc1, &gt);
        assert_eq!(c.dynamic.iter().filter(|d| **d).count(), 10);
        assert!(c.dynamic[..10].iter().all(|d| *d));
    }
}
