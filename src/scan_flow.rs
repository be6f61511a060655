//! Flow for every row of a real scan: the paper's region of interest, one or
//! more network passes over disjoint random samples, and 3-NN interpolation
//! for the kept points no pass sampled. Frame conversion is the caller's
//! (this works in the network frame).

use rayon::prelude::*;

use crate::engine::{Engine, FlowOptions, FlowResult, Sampling};
use crate::{Error, Result};

/// Which points of a LiDAR scan the network sees (network frame: x left, y up, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Keep `min_depth < z < max_depth` (the paper: 0 < z < 35 m, in front of the sensor).
    pub min_depth: Option<f32>,
    pub max_depth: Option<f32>,
    /// Drop ground: points with `y < ground_y` (NETWORK.md: -1.35 m for KITTI).
    pub ground_y: Option<f32>,
    /// Keep points within this horizontal distance `sqrt(x² + z²)`.
    pub max_radius: Option<f32>,
}

impl Region {
    /// The paper's KITTI protocol.
    pub const LIDAR: Region = Region { min_depth: Some(0.0), max_depth: Some(35.0), ground_y: Some(-1.35), max_radius: None };
    /// Keep everything.
    pub const ALL: Region = Region { min_depth: None, max_depth: None, ground_y: None, max_radius: None };

    pub fn keeps(&self, p: [f32; 3]) -> bool {
        let [x, y, z] = p;
        self.min_depth.is_none_or(|d| z > d)
            && self.max_depth.is_none_or(|d| z < d)
            && self.ground_y.is_none_or(|g| y >= g)
            && self.max_radius.is_none_or(|r| x * x + z * z <= r * r)
    }
}

/// Flow for every row of PC1.
#[derive(Clone, Debug)]
pub struct DenseFlow {
    /// One row per PC1 row: network flow, interpolated flow, or NaN (filtered out).
    pub flow: Vec<[f32; 3]>,
    /// Rows inside the region.
    pub kept: usize,
    /// Kept rows that some pass fed to the network (their flow is the network's).
    pub from_network: usize,
    /// Kept rows whose flow is 3-NN interpolated from the network's points.
    pub interpolated: usize,
    /// The passes (network points and flow of each).
    pub passes: Vec<FlowResult>,
}

/// Runs `passes` network passes over PC1's kept points (pass `i` samples
/// with seed `seed + i`; later passes prefer rows earlier passes did not
/// see), then fills every other kept row by 3-NN inverse-squared-distance
/// interpolation from all network points.
pub fn dense_flow(engine: &Engine, pc1: &[[f32; 3]], pc2: &[[f32; 3]], region: Region, passes: usize, seed: u64) -> Result<DenseFlow> {
    let kept1: Vec<usize> = (0..pc1.len()).filter(|&i| region.keeps(pc1[i])).collect();
    let kept2: Vec<[f32; 3]> = pc2.iter().copied().filter(|p| region.keeps(*p)).collect();
    let need = engine.preset().n0;
    if kept1.len() < 3 || kept2.len() < 3 {
        return Err(Error::invalid(format!(
            "only {} PC1 and {} PC2 points are inside the region (need at least 3 each; the network samples {} per cloud)",
            kept1.len(),
            kept2.len(),
            engine.preset().n
        )));
    }
    let mut flow = vec![[f32::NAN; 3]; pc1.len()];
    let mut seen = vec![false; pc1.len()];
    let mut results = Vec::new();
    for pass in 0..passes.max(1) {
        // Rows not yet seen first, so passes cover disjoint samples while enough remain.
        let mut order: Vec<usize> = kept1.iter().copied().filter(|&i| !seen[i]).collect();
        if order.len() < need {
            order.extend(kept1.iter().copied().filter(|&i| seen[i]));
        }
        let cloud: Vec<[f32; 3]> = order.iter().map(|&i| pc1[i]).collect();
        let opts = FlowOptions { sampling: Sampling::Random { seed: seed.wrapping_add(pass as u64) }, all_levels: false };
        let r = engine.flow(&cloud, &kept2, &opts)?;
        for (k, &row) in r.pc1_rows.iter().enumerate() {
            let orig = order[row];
            if !seen[orig] {
                seen[orig] = true;
                flow[orig] = r.flow[k];
            }
        }
        results.push(r);
    }
    let sources: Vec<([f32; 3], [f32; 3])> = results.iter().flat_map(|r| r.points.iter().copied().zip(r.flow.iter().copied())).collect();
    let missing: Vec<usize> = kept1.iter().copied().filter(|&i| !seen[i]).collect();
    let filled: Vec<[f32; 3]> = missing.par_iter().map(|&i| interpolate3(&sources, pc1[i])).collect();
    for (&i, f) in missing.iter().zip(filled) {
        flow[i] = f;
    }
    Ok(DenseFlow { flow, kept: kept1.len(), from_network: kept1.len() - missing.len(), interpolated: missing.len(), passes: results })
}

/// Inverse-squared-distance average of the 3 nearest sources' flows (the
/// network's own interpolation rule: weights `1 / max(d², 1e-10)`).
pub fn interpolate3(sources: &[([f32; 3], [f32; 3])], q: [f32; 3]) -> [f32; 3] {
    let mut best = [(f32::INFINITY, 0usize); 3];
    for (j, (p, _)) in sources.iter().enumerate() {
        let d = crate::kernels::dist2(&q, p);
        if d < best[2].0 {
            best[2] = (d, j);
            if best[2].0 < best[1].0 {
                best.swap(1, 2);
            }
            if best[1].0 < best[0].0 {
                best.swap(0, 1);
            }
        }
    }
    let mut out = [0f32; 3];
    let mut wsum = 0f32;
    for &(d, j) in best.iter().filter(|b| b.0.is_finite()) {
        let w = 1.0 / d.max(1e-10);
        wsum += w;
        for k in 0..3 {
            out[k] += w * sources[j].1[k];
        }
    }
    out.map(|v| v / wsum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_follows_the_protocol() {
        let r = Region::LIDAR;
        assert!(r.keeps([0.0, 0.0, 10.0]));
        assert!(!r.keeps([0.0, 0.0, 36.0]));
        assert!(!r.keeps([0.0, 0.0, -5.0]));
        assert!(!r.keeps([0.0, -1.5, 10.0]));
        assert!(Region::ALL.keeps([0.0, -100.0, -100.0]));
    }

    #[test]
    fn interpolation_weights_nearest_most() {
        let src = vec![([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), ([10.0, 0.0, 0.0], [0.0, 1.0, 0.0]), ([0.0, 10.0, 0.0], [0.0, 0.0, 1.0]), ([50.0, 0.0, 0.0], [9.0, 9.0, 9.0])];
        let f = interpolate3(&src, [0.0, 0.0, 0.0]);
        assert!((f[0] - 1.0).abs() < 1e-6 && f[1].abs() < 1e-6, "{f:?}");
        let f = interpolate3(&src, [5.0, 0.0, 0.0]);
        assert!((f[0] - f[1]).abs() < 0.2 && f[0] > 0.3, "{f:?}");
        assert!(f[2] < f[0]);
    }
}

/// The pose of frame k+1 in frame k's coordinates from one network pass over
/// a pair (both in the network frame): a rigid fit of the network's points
/// `p → p + f` (plain Kabsch or robust), inverted. The result is in the
/// network frame; see [`net_to_velodyne`].
pub fn pair_increment(
    engine: &Engine,
    pc1: &[[f32; 3]],
    pc2: &[[f32; 3]],
    region: Region,
    solver: crate::odometry::Solver,
    seed: u64,
) -> Result<crate::odometry::Rigid> {
    let k1: Vec<[f32; 3]> = pc1.iter().copied().filter(|p| region.keeps(*p)).collect();
    let k2: Vec<[f32; 3]> = pc2.iter().copied().filter(|p| region.keeps(*p)).collect();
    if k1.len() < 3 || k2.len() < 3 {
        return Err(Error::invalid(format!("only {} and {} points inside the region", k1.len(), k2.len())));
    }
    let r = engine.flow(&k1, &k2, &FlowOptions { sampling: Sampling::Random { seed }, all_levels: false })?;
    crate::odometry::increment_from_flow(&r.points, &r.flow, None, solver)
}

/// A rigid transform expressed in the network frame, re-expressed in the
/// Velodyne frame (`net = M velo` with `M` the axis permutation `(y, z, x)`).
pub fn net_to_velodyne(t: &crate::odometry::Rigid) -> crate::odometry::Rigid {
    // Columns of M^-1: net x (left) is velo y, net y (up) is velo z, net z (forward) is velo x.
    let m_inv = crate::odometry::Rigid::new([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [0.0; 3]);
    t.conjugate(&m_inv)
}
