//! Iterative closest point: point-to-plane with a robust kernel (the
//! ego-motion) and point-to-point (objects), both in f64 from f32 clouds.

use nalgebra::{Matrix6, Rotation3, SymmetricEigen, Vector3, Vector6};
use rayon::prelude::*;

use super::normals::Surface;
use super::voxel::PointGrid;
use crate::odometry::{kabsch, Rigid};

/// One stage of a registration: correspondences up to `max_distance`
/// apart, Geman-McClure weights of scale `kernel` on the residual.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage {
    /// Farthest correspondence (metres; at most the target grid's cell).
    pub max_distance: f32,
    /// Scale of the robust weights (metres).
    pub kernel: f64,
    /// Most correspondence passes.
    pub iterations: usize,
}

/// How a registration ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    /// The transform taking the source onto the target.
    pub transform: Rigid,
    /// Share of source points with a correspondence in the last stage.
    pub overlap: f64,
    /// Robust mean of the residuals of the last stage (metres).
    pub residual: f64,
    /// Directions the target's surfaces left unconstrained (kept at the start).
    pub degenerate: usize,
    /// Whether any stage had too few correspondences to solve.
    pub starved: bool,
    /// Correspondence passes run.
    pub iterations: usize,
}

fn v3(p: [f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

fn apply(t: &Rigid, p: [f32; 3]) -> Vector3<f64> {
    Vector3::from(t.apply([p[0] as f64, p[1] as f64, p[2] as f64]))
}

/// Left-multiplies `t` by the small motion `(ω, v)`.
fn update(t: &Rigid, omega: Vector3<f64>, v: Vector3<f64>) -> Rigid {
    let r = Rotation3::new(omega);
    let step = Rigid::from_parts(r.matrix(), &v);
    step.compose(t)
}

fn geman_mcclure(r2: f64, kernel: f64) -> f64 {
    let k2 = kernel * kernel;
    (k2 / (k2 + r2)).powi(2)
}

/// Normal equations of one point-to-plane pass: H, g, correspondences, Σ w r², Σ w.
type Normal = (Matrix6<f64>, Vector6<f64>, usize, f64, f64);

fn plane_pass(source: &[[f32; 3]], target: &Surface, t: &Rigid, stage: &Stage, lever: f64) -> Normal {
    let chunks: Vec<Normal> = source
        .par_chunks(1024)
        .map(|chunk| {
            let mut acc: Normal = (Matrix6::zeros(), Vector6::zeros(), 0, 0.0, 0.0);
            for s in chunk {
                let p = apply(t, *s);
                let pf = [p[0] as f32, p[1] as f32, p[2] as f32];
                let Some((j, _)) = target.grid.nearest_within(pf, stage.max_distance) else { continue };
                let n = v3(target.normals[j]);
                if n == Vector3::zeros() {
                    continue;
                }
                let r = n.dot(&(p - v3(target.grid.points[j])));
                let w = geman_mcclure(r * r, stage.kernel);
                // Rotation scaled by the lever so both halves of H share units.
                let pn = p.cross(&n) / lever;
                let jac = Vector6::new(pn[0], pn[1], pn[2], n[0], n[1], n[2]);
                acc.0 += w * jac * jac.transpose();
                acc.1 += w * r * jac;
                acc.2 += 1;
                acc.3 += w * r * r;
                acc.4 += w;
            }
            acc
        })
        .collect();
    // Summed in chunk order: the same bytes whatever the thread count.
    chunks
        .into_iter()
        .fold((Matrix6::zeros(), Vector6::zeros(), 0, 0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3 + b.3, a.4 + b.4))
}

/// Eigenvalues of H below this share of the largest leave their direction
/// to the start (a corridor's axis, a lone plane's in-plane motion).
const DEGENERATE: f64 = 2e-3;

/// Point-to-plane ICP of `source` onto `target` from `start`, stage by stage.
pub fn point_to_plane(source: &[[f32; 3]], target: &Surface, start: Rigid, stages: &[Stage]) -> Fit {
    let lever = (source.iter().map(|p| v3(*p).norm_squared()).sum::<f64>() / source.len().max(1) as f64).sqrt().max(1.0);
    let mut t = start;
    let mut fit = Fit { transform: t, overlap: 0.0, residual: f64::INFINITY, degenerate: 0, starved: false, iterations: 0 };
    for stage in stages {
        for _ in 0..stage.iterations {
            let (h, g, count, wr2, wsum) = plane_pass(source, target, &t, stage, lever);
            fit.iterations += 1;
            fit.overlap = count as f64 / source.len().max(1) as f64;
            fit.residual = if wsum > 0.0 { (wr2 / wsum).sqrt() } else { f64::INFINITY };
            if count < 12 {
                fit.starved = true;
                break;
            }
            let eig = SymmetricEigen::new(h);
            let top = eig.eigenvalues.max();
            let mut delta = Vector6::zeros();
            let mut degenerate = 0;
            for k in 0..6 {
                let lambda = eig.eigenvalues[k];
                if lambda > DEGENERATE * top {
                    let e = eig.eigenvectors.column(k);
                    delta -= e * (e.dot(&g) / lambda);
                } else {
                    degenerate += 1;
                }
            }
            fit.degenerate = degenerate;
            let omega = Vector3::new(delta[0], delta[1], delta[2]) / lever;
            let v = Vector3::new(delta[3], delta[4], delta[5]);
            t = update(&t, omega, v);
            if omega.norm() < 2e-5 && v.norm() < 2e-4 {
                break;
            }
        }
    }
    fit.transform = t;
    fit
}

/// Point-to-point ICP of `source` onto `target` points from `start`:
/// nearest neighbours within each stage's distance, Cauchy-weighted Kabsch.
/// The residual is the mean distance of the matched points; `overlap` the
/// share matched.
pub fn point_to_point(source: &[[f32; 3]], target: &PointGrid, start: Rigid, stages: &[Stage]) -> Fit {
    let mut t = start;
    let mut fit = Fit { transform: t, overlap: 0.0, residual: f64::INFINITY, degenerate: 0, starved: false, iterations: 0 };
    for stage in stages {
        for _ in 0..stage.iterations {
            let mut src = Vec::with_capacity(source.len());
            let mut dst = Vec::with_capacity(source.len());
            let mut weights = Vec::with_capacity(source.len());
            let mut dist = 0.0;
            fit.iterations += 1;
            for s in source {
                let p = apply(&t, *s);
                let Some((j, d2)) = target.nearest_within([p[0] as f32, p[1] as f32, p[2] as f32], stage.max_distance) else {
                    continue;
                };
                src.push(*s);
                dst.push(target.points[j]);
                weights.push(1.0 / (1.0 + d2 as f64 / (stage.kernel * stage.kernel)));
                dist += (d2 as f64).sqrt();
            }
            fit.overlap = src.len() as f64 / source.len().max(1) as f64;
            fit.residual = if src.is_empty() { f64::INFINITY } else { dist / src.len() as f64 };
            if src.len() < 6 {
                fit.starved = true;
                break;
            }
            let Ok(next) = kabsch(&src, &dst, Some(&weights)) else {
                fit.starved = true;
                break;
            };
            let moved = next.compose(&t.inverse());
            t = next;
            if moved.rotation_angle() < 1e-6 && moved.translation_norm() < 1e-5 {
                break;
            }
        }
    }
    fit.transform = t;
    fit
}

/// Mean distance from each transformed source point to its nearest target
/// point within `max_distance`, counting misses as `max_distance`: how well
/// a motion explains a set of points.
pub fn coverage_cost(source: &[[f32; 3]], target: &PointGrid, t: &Rigid, max_distance: f32) -> f64 {
    let total: f64 = source
        .iter()
        .map(|s| {
            let p = apply(t, *s);
            target
                .nearest_within([p[0] as f32, p[1] as f32, p[2] as f32], max_distance)
                .map_or(max_distance as f64, |(_, d2)| (d2 as f64).sqrt())
        })
        .sum();
    total / source.len().max(1) as f64
}
