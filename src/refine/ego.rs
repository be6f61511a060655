//! The sensor's motion between two scans: point-to-plane registration of
//! the whole of PC1 onto PC2 (ground and far points included), started from
//! the best of a few guesses (the network's rigid fit, a constant-velocity
//! prediction, no motion), coarse to fine.

use super::icp::{point_to_plane, Fit, Stage};
use super::normals::Surface;
use super::voxel::downsample;
use crate::odometry::Rigid;

/// Where the ego-motion came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EgoSource {
    /// Registration of the scans converged with enough overlap.
    Registration,
    /// Registration was not trustworthy: the network's rigid fit of its flow.
    NetworkFit,
    /// Neither: the given prediction (constant velocity), or no motion.
    Prediction,
}

/// The ego-motion: the rigid transform taking PC1's static points to where
/// they are in PC2's coordinates (a static point's flow is `T p - p`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoMotion {
    /// PC1 → PC2 coordinates of a static point.
    pub transform: Rigid,
    /// How it was found.
    pub source: EgoSource,
    /// Share of PC1's registration points with a PC2 surface within 0.5 m at the end.
    pub overlap: f64,
    /// Robust RMS of the point-to-plane residuals at the end (metres).
    pub residual: f64,
    /// Directions of motion the scans' surfaces left unconstrained (kept at the guess).
    pub degenerate: usize,
}

/// Voxel sizes and stages of the registration (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoOptions {
    /// PC1's voxel for the coarse and the fine stages.
    pub coarse_voxel: f32,
    /// PC1's voxel for the fine stages.
    pub fine_voxel: f32,
    /// PC2's voxel for the fine stages (the coarse one is twice it).
    pub target_voxel: f32,
    /// Least overlap for a trusted registration.
    pub min_overlap: f64,
}

impl Default for EgoOptions {
    fn default() -> Self {
        Self { coarse_voxel: 1.0, fine_voxel: 0.4, target_voxel: 0.2, min_overlap: 0.35 }
    }
}

/// The coarse stages: from a guess up to about a metre off.
pub const COARSE: [Stage; 2] =
    [Stage { max_distance: 1.5, kernel: 0.5, iterations: 10 }, Stage { max_distance: 1.0, kernel: 0.25, iterations: 8 }];
/// The fine stages, from the coarse result.
pub const FINE: [Stage; 2] =
    [Stage { max_distance: 0.6, kernel: 0.12, iterations: 10 }, Stage { max_distance: 0.5, kernel: 0.06, iterations: 10 }];

/// PC1 prepared for registration: ground thinned to a coarse voxel, so its
/// many points (which fix height, roll and pitch only) do not outweigh the
/// walls and objects that fix the motion along the road.
pub fn thinned(pc1: &[[f32; 3]], ground: &[bool], voxel: f32) -> Vec<[f32; 3]> {
    let (mut flat, mut rest): (Vec<[f32; 3]>, Vec<[f32; 3]>) = (Vec::new(), Vec::new());
    for (p, g) in pc1.iter().zip(ground) {
        if *g {
            flat.push(*p);
        } else {
            rest.push(*p);
        }
    }
    let mut out = downsample(&rest, voxel);
    out.extend(downsample(&flat, (2.0 * voxel).max(1.0)));
    out
}

/// The targets of both stages, built once per PC2 (odometry reuses them).
pub struct Targets {
    /// PC2 at twice the target voxel, normals over 1 m.
    pub coarse: Surface,
    /// PC2 at the target voxel, normals over 0.6 m.
    pub fine: Surface,
}

impl Targets {
    /// Downsamples PC2 and estimates its normals for both stages.
    pub fn new(pc2: &[[f32; 3]], opts: &EgoOptions) -> Self {
        let coarse = Surface::new(&downsample(pc2, 2.0 * opts.target_voxel), 1.0, COARSE[0].max_distance);
        let fine = Surface::new(&downsample(pc2, opts.target_voxel), FINE[0].max_distance, FINE[0].max_distance);
        Self { coarse, fine }
    }
}

/// Registers PC1 (with its ground mask) onto `targets` from the best of
/// `guesses` (first wins ties). The result falls back to `fallback` (the
/// network's fit, or the first guess) with a note when the registration
/// starves or overlaps too little.
pub fn ego_motion(
    pc1: &[[f32; 3]],
    ground: &[bool],
    targets: &Targets,
    guesses: &[(Rigid, EgoSource)],
    opts: &EgoOptions,
    notes: &mut Vec<String>,
) -> EgoMotion {
    let coarse_src = thinned(pc1, ground, opts.coarse_voxel);
    let fine_src = thinned(pc1, ground, opts.fine_voxel);
    let fallback = guesses.first().copied().unwrap_or((Rigid::identity(), EgoSource::Prediction));
    // Each guess gets two coarse passes; the best goes on (a full coarse run
    // per guess would cost as much as the rest of the registration).
    let trial = [Stage { iterations: 2, ..COARSE[0] }];
    let mut best: Option<Fit> = None;
    for (guess, _) in guesses {
        let fit = point_to_plane(&coarse_src, &targets.coarse, *guess, &trial);
        let better = best.is_none_or(|b| score(&fit) > score(&b) + 1e-9);
        if better {
            best = Some(fit);
        }
    }
    let best = best.map(|b| point_to_plane(&coarse_src, &targets.coarse, b.transform, &COARSE));
    let Some(coarse) = best else {
        return EgoMotion { transform: fallback.0, source: fallback.1, overlap: 0.0, residual: f64::INFINITY, degenerate: 0 };
    };
    let fine = point_to_plane(&fine_src, &targets.fine, coarse.transform, &FINE);
    let trusted = !fine.starved && fine.overlap >= opts.min_overlap && fine.transform.translation_norm().is_finite();
    if !trusted {
        notes.push(format!(
            "ego-motion: the registration is not trustworthy ({:.0} % of PC1 near a PC2 surface, need {:.0} %): {}; \
             no moving objects looked for",
            100.0 * fine.overlap,
            100.0 * opts.min_overlap,
            match fallback.1 {
                EgoSource::NetworkFit => "the network's rigid fit is used",
                _ => "the predicted motion is used",
            }
        ));
        let source = if fallback.1 == EgoSource::Registration { EgoSource::Prediction } else { fallback.1 };
        return EgoMotion {
            transform: fallback.0,
            source,
            overlap: fine.overlap,
            residual: fine.residual,
            degenerate: fine.degenerate,
        };
    }
    if fine.degenerate > 0 {
        notes.push(format!(
            "ego-motion: the scans' surfaces leave {} direction(s) of motion unconstrained (a corridor, an open \
             field): the starting guess is kept along them",
            fine.degenerate
        ));
    }
    EgoMotion {
        transform: fine.transform,
        source: EgoSource::Registration,
        overlap: fine.overlap,
        residual: fine.residual,
        degenerate: fine.degenerate,
    }
}

/// Overlap first, then a low residual.
fn score(fit: &Fit) -> f64 {
    if fit.starved || !fit.residual.is_finite() {
        return -1.0;
    }
    fit.overlap - 0.5 * fit.residual
}
