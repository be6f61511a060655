//! Closed-form rigid alignment (Kabsch / Umeyama without scale) and its
//! robust, iteratively reweighted variant.

use super::Rigid;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};

/// How to fit a rigid transform to point correspondences.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solver {
    /// One weighted least-squares SVD.
    Plain,
    /// Iteratively reweighted SVD with Cauchy weights `w = 1 / (1 + (r/c)²)`, `r` the
    /// residual of the previous fit, starting from the plain fit; `iters` reweighting passes.
    Cauchy {
        /// The Cauchy scale (metres): residuals of `c` get weight 1/2.
        c: f64,
        /// Reweighting passes after the plain fit.
        iters: usize,
    },
}

impl Solver {
    /// Cauchy with c = 0.1 m and 3 reweighting passes (see the crate report for the
    /// measurement behind the choice).
    pub const fn cauchy_default() -> Self {
        Solver::Cauchy { c: 0.1, iters: 3 }
    }
}

impl Default for Solver {
    fn default() -> Self {
        Self::cauchy_default()
    }
}

fn to_v(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// The rigid transform (R, t) minimising Σ wᵢ |R srcᵢ + t − dstᵢ|², computed in f64,
/// with R a proper rotation (det +1: the reflection an SVD may give is corrected).
///
/// Fails when the lengths differ, weights are negative/non-finite or sum to zero, or the
/// weighted points are degenerate (fewer than 3 non-collinear points with weight).
pub fn kabsch(src: &[[f32; 3]], dst: &[[f32; 3]], weights: Option<&[f64]>) -> Result<Rigid> {
    if src.len() != dst.len() {
        return Err(Error::invalid(format!("kabsch: {} source points but {} destination points", src.len(), dst.len())));
    }
    if let Some(w) = weights {
        if w.len() != src.len() {
            return Err(Error::invalid(format!("kabsch: {} weights for {} points", w.len(), src.len())));
        }
        if let Some(bad) = w.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::invalid(format!("kabsch: weight {bad} is not a finite non-negative number")));
        }
    }
    let weight = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: f64 = (0..src.len()).map(weight).sum();
    if total.is_nan() || total <= 0.0 {
        return Err(Error::invalid("kabsch: no points with positive weight"));
    }
    let mut cs = Vector3::zeros();
    let mut cd = Vector3::zeros();
    for i in 0..src.len() {
        cs += weight(i) * to_v(&src[i]);
        cd += weight(i) * to_v(&dst[i]);
    }
    cs /= total;
    cd /= total;
    // Cross-covariance H = Σ w (s − c_s)(d − c_d)ᵀ; R = V diag(1, 1, ±1) Uᵀ.
    let mut h = Matrix3::zeros();
    let mut spread = 0.0;
    for i in 0..src.len() {
        let s = to_v(&src[i]) - cs;
        let d = to_v(&dst[i]) - cd;
        h += weight(i) * s * d.transpose();
        spread += weight(i) * s.norm_squared();
    }
    let svd = h.svd(true, true); // singular values sorted in descending order
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let sv = svd.singular_values;
    // Rank < 2 (all points on a line or coincident) leaves a rotation about that line free.
    if sv[1].is_nan() || sv[1] <= 1e-12 * spread.max(f64::MIN_POSITIVE) {
        return Err(Error::invalid("kabsch: points are degenerate (coincident or collinear)"));
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let t = cd - r * cs;
    Ok(Rigid::from_parts(&r, &t))
}

/// Residual distances |R srcᵢ + t − dstᵢ| of a fit.
pub fn residuals(fit: &Rigid, src: &[[f32; 3]], dst: &[[f32; 3]]) -> Vec<f64> {
    src.iter()
        .zip(dst)
        .map(|(s, d)| {
            let p = fit.apply([s[0] as f64, s[1] as f64, s[2] as f64]);
            let e = [p[0] - d[0] as f64, p[1] - d[1] as f64, p[2] - d[2] as f64];
            (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
        })
        .collect()
}

/// Fit src → dst with the chosen solver (unit prior weights).
pub fn solve(src: &[[f32; 3]], dst: &[[f32; 3]], solver: Solver) -> Result<Rigid> {
    solve_weighted(src, dst, None, solver)
}

/// Fit src → dst with the chosen solver; `prior` weights (e.g. learned confidences)
/// multiply the robust weights.
pub fn solve_weighted(src: &[[f32; 3]], dst: &[[f32; 3]], prior: Option<&[f64]>, solver: Solver) -> Result<Rigid> {
    let mut fit = kabsch(src, dst, prior)?;
    if let Solver::Cauchy { c, iters } = solver {
        if !(c > 0.0 && c.is_finite()) {
            return Err(Error::invalid(format!("kabsch: Cauchy scale c = {c} must be positive")));
        }
        for _ in 0..iters {
            let weights: Vec<f64> = residuals(&fit, src, dst)
                .iter()
                .enumerate()
                .map(|(i, r)| prior.map_or(1.0, |p| p[i]) / (1.0 + (r / c).powi(2)))
                .collect();
            fit = kabsch(src, dst, Some(&weights))?;
        }
    }
    Ok(fit)
}
