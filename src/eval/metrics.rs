//! Scene flow metrics of the paper (NETWORK.md "Metrics", HPLFlowNet's evaluation).

use std::path::Path;

use crate::io::{find_calib_matrix, read_calib_text};
use crate::{Error, Result};
use serde::Serialize;

/// Relative errors divide by |gt| + this (3D) as HPLFlowNet's evaluate_3d does, so a
/// zero ground-truth flow does not give 0/0. NETWORK.md writes plain e / |gt|.
pub const REL_EPS_3D: f64 = 1e-4;
/// The same for 2D (HPLFlowNet's evaluate_2d).
pub const REL_EPS_2D: f64 = 1e-5;

/// Pinhole projection of network-frame points (x left, y up, z forward):
/// `u = (x f + cx z) / z`, `v = (−y f + cy z) / z`, onto an image of `width` × `height`
/// pixels. The 2-D metrics count only points whose PC1 position lands in the image: the
/// paper's data is made from camera images, so all of it does, but a LiDAR sweep has
/// points beside the sensor (z near 0) that would project millions of pixels out and
/// swamp the mean.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Camera {
    /// Focal length (pixels; negative flips x left to image u right).
    pub f: f64,
    /// Principal point, u (pixels).
    pub cx: f64,
    /// Principal point, v (pixels).
    pub cy: f64,
    /// Image width (pixels).
    pub width: f64,
    /// Image height (pixels).
    pub height: f64,
}

impl Camera {
    /// FlyingThings3D constants used by HPLFlowNet and the paper (960 × 540 images).
    pub const FLYINGTHINGS3D: Camera = Camera { f: -1050.0, cx: 479.5, cy: 269.5, width: 960.0, height: 540.0 };

    /// KITTI's rectified image size where a calibration file does not give one.
    pub const KITTI_IMAGE: [f64; 2] = [1242.0, 375.0];

    /// From a KITTI rectified projection matrix P_rect_02 (3×4, row-major):
    /// `f = P[0][0]`, `cx = P[0][2]`, `cy = P[1][2]`, and the image size. The `P[·][3]`
    /// offsets (stereo baseline terms) are not used.
    pub fn from_p_rect(p: &[[f64; 4]; 3], size: [f64; 2]) -> Camera {
        Camera { f: p[0][0], cx: p[0][2], cy: p[1][2], width: size[0], height: size[1] }
    }

    /// From the text of a KITTI calibration named `name` in errors: the `P_rect_02:` line
    /// of a scene flow `calib_cam_to_cam.txt` (image size from `S_rect_02:`, else
    /// [`Self::KITTI_IMAGE`]), or the `P2:` line of an odometry `calib.txt`.
    pub fn from_kitti_calib(text: &str, name: &str) -> Result<Camera> {
        let mut found = None;
        for key in ["P_rect_02", "P2"] {
            if let Some(v) = find_calib_matrix(text, name, key)? {
                found = Some((key, v));
                break;
            }
        }
        let (key, v) = found.ok_or_else(|| Error::file(name, "no P_rect_02: or P2: line"))?;
        if v.len() != 12 {
            return Err(Error::file(name, format!("{key} has {} numbers, expected 12", v.len())));
        }
        if v[0] == 0.0 {
            return Err(Error::file(name, format!("{key} has a zero focal length")));
        }
        let size = match find_calib_matrix(text, name, "S_rect_02")?.as_deref() {
            None => Self::KITTI_IMAGE,
            Some(&[w, h]) if w >= 1.0 && h >= 1.0 => [w, h],
            Some(_) => return Err(Error::file(name, "S_rect_02 needs 2 numbers of at least 1 (width, height)")),
        };
        Ok(Camera::from_p_rect(&[[v[0], v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]], [v[8], v[9], v[10], v[11]]], size))
    }

    /// [`Self::from_kitti_calib`] on a file (at most [`crate::io::poses::MAX_CALIB_BYTES`]).
    pub fn read_kitti_calib(path: &Path) -> Result<Camera> {
        Self::from_kitti_calib(&read_calib_text(path)?, &path.display().to_string())
    }

    /// Pixel coordinates, or None for points not in front of the camera (z ≤ 0).
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let z = p[2];
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        Some([(p[0] * self.f + self.cx * z) / z, (-p[1] * self.f + self.cy * z) / z])
    }

    /// Whether pixel `uv` is in the image (one pixel of slack for the rounding of
    /// points made from pixel centres).
    pub fn in_image(&self, uv: [f64; 2]) -> bool {
        (-1.0..=self.width).contains(&uv[0]) && (-1.0..=self.height).contains(&uv[1])
    }
}

impl Default for Camera {
    fn default() -> Self {
        Camera::FLYINGTHINGS3D
    }
}

/// Metrics of one pair (per-point means) or their mean over pairs.
/// Shares are fractions in [0, 1]. NaN where no point counted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FlowMetrics {
    /// Mean |pred − gt| in metres.
    pub epe3d: f64,
    /// Median |pred − gt| in metres (robust to the few points a ground truth gets wrong,
    /// e.g. moving objects under an ego-motion ground truth).
    pub epe3d_median: f64,
    /// Share with e < 0.05 m or e/|gt| < 0.05.
    pub acc3d_strict: f64,
    /// Share with e < 0.1 m or e/|gt| < 0.1.
    pub acc3d_relax: f64,
    /// Share with e > 0.3 m or e/|gt| > 0.1.
    pub outliers3d: f64,
    /// Mean 2D end-point error in pixels.
    pub epe2d: f64,
    /// Share with e2 < 3 px or e2/|gt2| < 0.05.
    pub acc2d: f64,
    /// Points counted in the 3D metrics (summed over pairs for a mean).
    pub n: usize,
    /// Points counted in the 2D metrics: those whose pc1 projects into the camera's image
    /// and whose pc1+gt and pc1+pred are in front of it (z > 0).
    pub n2d: usize,
}

fn add(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    [a[0] as f64 + b[0] as f64, a[1] as f64 + b[1] as f64, a[2] as f64 + b[2] as f64]
}

fn norm3(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Metrics of one pair: predicted and ground-truth flow for the points `pc1` (all in the
/// network frame, same row order). Fails on length mismatch.
pub fn flow_metrics(pred: &[[f32; 3]], gt: &[[f32; 3]], pc1: &[[f32; 3]], camera: &Camera) -> Result<FlowMetrics> {
    Ok(score(pred, gt, pc1, camera)?.0)
}

/// [`flow_metrics`] and the EPE3D of every point.
fn score(pred: &[[f32; 3]], gt: &[[f32; 3]], pc1: &[[f32; 3]], camera: &Camera) -> Result<(FlowMetrics, Vec<f32>)> {
    if pred.len() != gt.len() || pc1.len() != gt.len() {
        return Err(Error::invalid(format!(
            "flow metrics: {} predicted, {} ground-truth flows for {} points",
            pred.len(),
            gt.len(),
            pc1.len()
        )));
    }
    let (mut epe, mut strict, mut relax, mut outl) = (0.0, 0usize, 0usize, 0usize);
    let (mut epe2, mut acc2, mut n2) = (0.0, 0usize, 0usize);
    let mut errors = Vec::with_capacity(pc1.len());
    for i in 0..pc1.len() {
        let d = [0, 1, 2].map(|k| pred[i][k] as f64 - gt[i][k] as f64);
        let e = norm3(d);
        let r = e / (norm3(gt[i].map(|v| v as f64)) + REL_EPS_3D);
        epe += e;
        errors.push(e as f32);
        strict += (e < 0.05 || r < 0.05) as usize;
        relax += (e < 0.1 || r < 0.1) as usize;
        outl += (e > 0.3 || r > 0.1) as usize;
        let p1 = pc1[i].map(|v| v as f64);
        let (Some(u1), Some(ug), Some(up)) =
            (camera.project(p1), camera.project(add(pc1[i], gt[i])), camera.project(add(pc1[i], pred[i])))
        else {
            continue;
        };
        if !camera.in_image(u1) {
            continue;
        }
        let e2 = ((up[0] - ug[0]).powi(2) + (up[1] - ug[1]).powi(2)).sqrt();
        let gt2 = ((ug[0] - u1[0]).powi(2) + (ug[1] - u1[1]).powi(2)).sqrt();
        epe2 += e2;
        acc2 += (e2 < 3.0 || e2 / (gt2 + REL_EPS_2D) < 0.05) as usize;
        n2 += 1;
    }
    let n = pc1.len();
    let share = |c: usize, n: usize| if n == 0 { f64::NAN } else { c as f64 / n as f64 };
    let metrics = FlowMetrics {
        epe3d: if n == 0 { f64::NAN } else { epe / n as f64 },
        epe3d_median: median(&mut errors.clone()),
        acc3d_strict: share(strict, n),
        acc3d_relax: share(relax, n),
        outliers3d: share(outl, n),
        epe2d: if n2 == 0 { f64::NAN } else { epe2 / n2 as f64 },
        acc2d: share(acc2, n2),
        n,
        n2d: n2,
    };
    Ok((metrics, errors))
}

/// Median of `v` (mean of the two middle values for an even count; NaN when empty).
/// Reorders `v`.
pub fn median(v: &mut [f32]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (below, &mut upper, _) = v.select_nth_unstable_by(n / 2, f32::total_cmp);
    if n % 2 == 1 {
        return upper as f64;
    }
    let lower = below.iter().copied().max_by(f32::total_cmp).unwrap();
    (lower as f64 + upper as f64) / 2.0
}

/// Metrics of one named pair, and the EPE3D of each of its scored points (kept for the
/// median pooled over pairs; not written to JSON).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairResult {
    /// The pair's name.
    pub name: String,
    /// Its metrics over the scored points.
    pub metrics: FlowMetrics,
    /// End-point error (metres) of each scored point.
    #[serde(skip)]
    pub epe3d: Vec<f32>,
}

impl PairResult {
    /// Scores a pair: see [`flow_metrics`].
    pub fn score(
        name: impl Into<String>,
        pred: &[[f32; 3]],
        gt: &[[f32; 3]],
        pc1: &[[f32; 3]],
        camera: &Camera,
    ) -> Result<PairResult> {
        let (metrics, epe3d) = score(pred, gt, pc1, camera)?;
        Ok(PairResult { name: name.into(), metrics, epe3d })
    }

    /// A result without per-point errors (the pooled median of a summary holding it is NaN).
    pub fn new(name: impl Into<String>, metrics: FlowMetrics) -> PairResult {
        PairResult { name: name.into(), metrics, epe3d: Vec::new() }
    }
}

/// Mean over pairs of the per-pair means (each pair weighs the same, whatever its point
/// count: the HPLFlowNet-style evaluation the paper reports). Pairs with no counted
/// point are listed but left out of the mean (`pairs_empty`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalSummary {
    /// Per-pair metrics averaged over pairs, except `epe3d_median`: the median over all
    /// scored points of all pairs (NaN unless every pair kept its per-point errors).
    pub mean: FlowMetrics,
    /// Pairs evaluated.
    pub pairs: usize,
    /// Pairs with no scored point (left out of the mean).
    pub pairs_empty: usize,
    /// Every pair's result, in evaluation order.
    pub per_pair: Vec<PairResult>,
}

impl EvalSummary {
    /// The mean over `per_pair` (see the type's doc) and the pooled EPE3D median.
    pub fn from_pairs(per_pair: Vec<PairResult>) -> EvalSummary {
        let used: Vec<&FlowMetrics> = per_pair.iter().map(|p| &p.metrics).filter(|m| m.n > 0).collect();
        let used2: Vec<&FlowMetrics> = used.iter().copied().filter(|m| m.n2d > 0).collect();
        let mean = |v: &[&FlowMetrics], f: fn(&FlowMetrics) -> f64| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().map(|m| f(m)).sum::<f64>() / v.len() as f64
            }
        };
        let complete = per_pair.iter().all(|p| p.epe3d.len() == p.metrics.n);
        let pooled = if complete {
            median(&mut per_pair.iter().flat_map(|p| p.epe3d.iter().copied()).collect::<Vec<_>>())
        } else {
            f64::NAN
        };
        let m = FlowMetrics {
            epe3d: mean(&used, |m| m.epe3d),
            epe3d_median: pooled,
            acc3d_strict: mean(&used, |m| m.acc3d_strict),
            acc3d_relax: mean(&used, |m| m.acc3d_relax),
            outliers3d: mean(&used, |m| m.outliers3d),
            epe2d: mean(&used2, |m| m.epe2d),
            acc2d: mean(&used2, |m| m.acc2d),
            n: used.iter().map(|m| m.n).sum(),
            n2d: used.iter().map(|m| m.n2d).sum(),
        };
        EvalSummary { mean: m, pairs: per_pair.len(), pairs_empty: per_pair.len() - used.len(), per_pair }
    }
}
