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
    /// The same with the ego-motion alone.
    pub static_residual: f64,
}

/// Cluster and acceptance settings (metres, radians).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectOptions {
    /// Voxel of the connected-component clustering (neighbouring voxels join).
    pub cluster_voxel: f32,
    /// Fewest points of an object.
    pub min_points: usize,
    /// Largest horizontal extent and height of an object.
    pub max_extent: f32,
    /// Largest height of an object (metres).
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
            cluster_voxel: 0.3,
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

/// The object target's grid cell: the farthest a match may be.
pub const REACH: f32 = 0.6;

const STAGES: [Stage; 3] = [
    Stage { max_distance: REACH, kernel: 0.3, iterations: 10 },
    Stage { max_distance: 0.4, kernel: 0.15, iterations: 10 },
    Stage { max_distance: 0.25, kernel: 0.08, iterations: 10 },
];

/// Misses count this far in the explained-or-not cost.
const COST_REACH: f32 = 0.5;

/// Explained by the ego-motion already when the cluster's mean distance to
/// PC2 is below this: the sensor's noise, not motion.
const STILL: f64 = 0.02;

/// Starting motions of a cluster's ICP: the network's flow fitted rigidly
/// and its mean departure from the ego-motion as a plain shift (where the
/// network saw the cluster), no motion of its own, and steps along its
/// longest horizontal axis (vehicles move along it) of up to 2 m either way:
/// the network's fit of a large near object can be a metre off.
fn starts(pc1: &[[f32; 3]], net_flow: &[[f32; 3]], sample: &[usize], ego: &Rigid) -> Vec<Rigid> {
    let (src, dst): (Vec<[f32; 3]>, Vec<[f32; 3]>) = sample
        .iter()
        .filter(|&&r| net_flow[r].iter().all(|v| v.is_finite()))
        .map(|&r| (pc1[r], [0, 1, 2].map(|k| pc1[r][k] + net_flow[r][k])))
        .unzip();
    let mut out = Vec::new();
    if src.len() >= 10 {
        if let Ok(fit) = solve(&src, &dst, Solver::cauchy_default()) {
            out.push(fit);
        }
        let mut shift = [0.0f64; 3];
        for (p, d) in src.iter().zip(&dst) {
            let q = ego.apply(p.map(|v| v as f64));
            for k in 0..3 {
                shift[k] += (d[k] as f64 - q[k]) / src.len() as f64;
            }
        }
        out.push(Rigid::translation(shift).compose(ego));
    }
    out.push(*ego);
    let axis = horizontal_axis(pc1, sample);
    for d in [-2.0, -1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0] {
        out.push(Rigid::translation([axis[0] * d, 0.0, axis[1] * d]).compose(ego));
    }
    out
}

/// Unit direction (x, z) of the largest horizontal spread.
fn horizontal_axis(pc1: &[[f32; 3]], rows: &[usize]) -> [f64; 2] {
    let c = centroid(pc1, rows);
    let (mut xx, mut xz, mut zz) = (0.0f64, 0.0f64, 0.0f64);
    for &r in rows {
        let (x, z) = ((pc1[r][0] - c[0]) as f64, (pc1[r][2] - c[2]) as f64);
        xx += x * x;
        xz += x * z;
        zz += z * z;
    }
    // The larger eigenvector of [[xx, xz], [xz, zz]].
    let angle = 0.5 * (2.0 * xz).atan2(xx - zz);
    [angle.cos(), angle.sin()]
}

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
    if static_cost < STILL {
        return None;
    }
    // Each start gets a short trial on a few points; the best goes on.
    let trial_points: Vec<[f32; 3]> = thin(&sample, 300).iter().map(|&r| pc1[r]).collect();
    let trial = [Stage { iterations: 5, ..STAGES[0] }];
    let best = starts(pc1, net_flow, &sample, ego)
        .into_iter()
        .map(|s| {
            let f = point_to_point(&trial_points, target, s, &trial);
            (coverage_cost(&trial_points, target, &f.transform, COST_REACH), f.transform)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    let fit = point_to_point(&points, target, best.1, &STAGES);
    if fit.starved || fit.overlap < 0.5 {
        return None;
    }
    let cost = coverage_cost(&points, target, &fit.transform, COST_REACH);
    // Far clusters are sparse: sliding them along their scan lines lowers the
    // cost by chance, so the gain needed grows with range.
    let c = centroid(pc1, rows);
    let range = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() as f64;
    if !(cost < 0.75 * static_cost && static_cost - cost > 0.01 + 0.001 * range) {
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
        centroid: c,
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

/// Share of a cluster's points that must pass the static test for it to be
/// left static without a fit (most of the scene: walls, poles, trees).
const STATIC_SHARE: f64 = 0.9;

/// The moving objects among PC1's `candidates` rows (non-ground points),
/// against `target` (PC2's non-ground points) and the ego-motion; `fits`
/// says which rows passed the static test.
pub fn moving_objects(
    pc1: &[[f32; 3]],
    net_flow: &[[f32; 3]],
    candidates: &[usize],
    fits: &[bool],
    target: &PointGrid,
    ego: &Rigid,
    opts: &ObjectOptions,
) -> Vec<ObjectMotion> {
    let found: Vec<Vec<usize>> = clusters(pc1, candidates, opts.cluster_voxel)
        .into_iter()
        .filter(|c| {
            let fitting = c.iter().filter(|&&r| fits[r]).count();
            c.len() >= opts.min_points && (fitting as f64) < STATIC_SHARE * c.len() as f64 && plausible_shape(pc1, c, opts)
        })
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
