//! Rigid objects that move against the ego-motion: clusters of PC1's
//! non-ground points, each fitted from the network's flow (Kabsch), then
//! refined by point-to-point ICP against PC2 near the predicted place, kept
//! only where the fit explains the cluster clearly better than standing
//! still and passes the rejection tests (too few points, poor fit,
//! implausible speed, roll or pitch).

use rayon::prelude::*;

use super::icp::{coverage_cost, point_to_point, Stage};
use super::voxel::{cell_of, key, CellMap, PointGrid};
use crate::odometry::{solve, Rigid, Solver};

/// A moving object: its points and rigid motion between the scans.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectMotion {
    /// The transform taking the object's PC1 points to its place in PC2's coordinates.
    pub transform: Rigid,
    /// PC1 rows (of the arrays given to [`super::refine`]) on the object.
    pub rows: Vec<usize>,
    /// Centroid of the object in PC1 (network frame).
    pub centroid: [f32; 3],
    /// Mean distance of its points to PC2 after the fit, and when left static (metres).
    pub residual: f64,
    pub static_residual: f64,
}

/// Cluster and acceptance settings (metres, radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectOptions {
    /// Voxel of the connected-component clustering (neighbouring voxels join).
    pub cluster_voxel: f32,
    pub min_points: usize,
    /// Largest horizontal extent and height of an object.
    pub max_extent: f32,
    pub max_height: f32,
    /// Largest motion against the ego-motion between two scans (4 m: 144 km/h at 10 Hz).
    pub max_step: f64,
    /// Smallest motion that counts as moving.
    pub min_step: f64,
    /// Largest roll or pitch change of an object between scans.
    pub max_tilt: f64,
}

impl Default for ObjectOptions {
    fn default() -> Self {
        Self {
            cluster_voxel: 0.4,
            min_points: 25,
            max_extent: 14.0,
            max_height: 4.5,
            max_step: 4.0,
            min_step: 0.05,
            max_tilt: 10f64.to_radians(),
        }
    }
}

/// Clusters of `points` (indices into it): connected components of the
/// occupied voxels of side `voxel` (26-neighbourhood), in order of their
/// first point; deterministic.
pub fn clusters(points: &[[f32; 3]], rows: &[usize], voxel: f32) -> Vec<Vec<usize>> {
    let mut slot: CellMap<usize> = CellMap::default();
    let mut cells: Vec<[i32; 3]> = Vec::new();
    let mut member: Vec<usize> = Vec::with_capacity(rows.len());
    for &r in rows {
        let c = cell_of(points[r], voxel);
        let next = cells.len();
        let s = *slot.entry(key(c)).or_insert(next);
        if s == next {
            cells.push(c);
        }
        member.push(s);
    }
    let mut parent: Vec<usize> = (0..cells.len()).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for (i, c) in cells.iter().enumerate() {
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(&j) = slot.get(&key([c[0] + dx, c[1] + dy, c[2] + dz])) {
                        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                        if a != b {
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    let mut label: Vec<usize> = vec![usize::MAX; cells.len()];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for (k, &r) in rows.iter().enumerate() {
        let root = find(&mut parent, member[k]);
        if label[root] == usize::MAX {
            label[root] = out.len();
            out.push(Vec::new());
        }
        out[label[root]].push(r);
    }
    out
}

fn plausible_shape(points: &[[f32; 3]], rows: &[usize], opts: &ObjectOptions) -> bool {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &r in rows {
        for k in 0..3 {
            lo[k] = lo[k].min(points[r][k]);
            hi[k] = hi[k].max(points[r][k]);
        }
    }
    let (dx, dz) = (hi[0] - lo[0], hi[2] - lo[2]);
    (dx * dx + dz * dz).sqrt() <= opts.max_extent && hi[1] - lo[1] <= opts.max_height
}

/// At most `cap` rows, evenly spaced (the fit's cost stays bounded).
fn thin(rows: &[usize], cap: usize) -> Vec<usize> {
    if rows.len() <= cap {
        return rows.to_vec();
    }
    (0..cap).map(|k| rows[k * rows.len() / cap]).collect()
}

const STAGES: [Stage; 3] = [
    Stage { max_distance: 1.0, kernel: 0.3, iterations: 10 },
    Stage { max_distance: 0.5, kernel: 0.15, iterations: 10 },
    Stage { max_distance: 0.3, kernel: 0.08, iterations: 10 },
];

/// Misses count this far in the explained-or-not cost.
const COST_REACH: f32 = 0.5;

/// Fits one cluster; `None` when it stays static or a rejection test fails.
fn fit_cluster(
    pc1: &[[f32; 3]],
    net_flow: &[[f32; 3]],
    rows: &[usize],
    target: &PointGrid,
    ego: &Rigid,
    opts: &ObjectOptions,
) -> Option<ObjectMotion> {
    let sample = thin(rows, 1500);
    let points: Vec<[f32; 3]> = sample.iter().map(|&r| pc1[r]).collect();
    let static_cost = coverage_cost(&points, target, ego, COST_REACH);
    // Explained by the ego-motion already: the sensor's noise, not motion.
    if static_cost < 0.05 {
        return None;
    }
    let (src, dst): (Vec<[f32; 3]>, Vec<[f32; 3]>) = sample
        .iter()
        .filter(|&&r| net_flow[r].iter().all(|v| v.is_finite()))
        .map(|&r| (pc1[r], [0, 1, 2].map(|k| pc1[r][k] + net_flow[r][k])))
        .unzip();
    if src.len() < opts.min_points.min(10) {
        return None;
    }
    let start = solve(&src, &dst, Solver::cauchy_default()).ok()?;
    let fit = point_to_point(&points, target, start, &STAGES);
    if fit.starved || fit.overlap < 0.5 {
        return None;
    }
    let cost = coverage_cost(&points, target, &fit.transform, COST_REACH);
    if !(cost < 0.7 * static_cost && static_cost - cost > 0.03) {
        return None;
    }
    // The object's own motion, with the sensor's taken out.
    let own = ego.inverse().compose(&fit.transform);
    let step = {
        let c = centroid(pc1, rows);
        let moved = own.apply(c.map(|v| v as f64));
        ((moved[0] - c[0] as f64).powi(2) + (moved[1] - c[1] as f64).powi(2) + (moved[2] - c[2] as f64).powi(2)).sqrt()
    };
    if !(opts.min_step..=opts.max_step).contains(&step) || tilt(&own) > opts.max_tilt {
        return None;
    }
    Some(ObjectMotion {
        transform: fit.transform,
        rows: rows.to_vec(),
        centroid: centroid(pc1, rows),
        residual: cost,
        static_residual: static_cost,
    })
}

fn centroid(pc1: &[[f32; 3]], rows: &[usize]) -> [f32; 3] {
    let mut s = [0.0f64; 3];
    for &r in rows {
        for k in 0..3 {
            s[k] += pc1[r][k] as f64;
        }
    }
    s.map(|v| (v / rows.len().max(1) as f64) as f32)
}

/// Roll or pitch of a motion (network frame, y up): the angle its rotation
/// tips the vertical by.
fn tilt(t: &Rigid) -> f64 {
    t.rotation[1][1].clamp(-1.0, 1.0).acos()
}

/// The moving objects among PC1's `candidates` rows (non-ground points),
/// against `target` (PC2's non-ground points) and the ego-motion.
pub fn moving_objects(
    pc1: &[[f32; 3]],
    net_flow: &[[f32; 3]],
    candidates: &[usize],
    target: &PointGrid,
    ego: &Rigid,
    opts: &ObjectOptions,
) -> Vec<ObjectMotion> {
    let found: Vec<Vec<usize>> = clusters(pc1, candidates, opts.cluster_voxel)
        .into_iter()
        .filter(|c| c.len() >= opts.min_points && plausible_shape(pc1, c, opts))
        .collect();
    found.par_iter().filter_map(|c| fit_cluster(pc1, net_flow, c, target, ego, opts)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clusters_split_at_gaps() {
        let mut pts: Vec<[f32; 3]> = (0..20).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
        pts.extend((0..20).map(|i| [5.0 + i as f32 * 0.1, 0.0, 0.0]));
        let rows: Vec<usize> = (0..pts.len()).collect();
        let c = clusters(&pts, &rows, 0.4);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0], (0..20).collect::<Vec<_>>());
    }
}
