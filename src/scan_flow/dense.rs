//! Flow for every row of a real scan: one or more network passes over
//! disjoint random samples, and 3-NN interpolation for the kept points no
//! pass sampled.

use rayon::prelude::*;

use super::{Nearest3, Region};
use crate::engine::{Engine, FlowOptions, FlowResult, Sampling};
use crate::{Error, Result};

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
    /// The passes (network points and flow of each); their `pc1_rows` are
    /// rows of PC1 and their `points` PC1's coordinates of those rows.
    pub passes: Vec<FlowResult>,
}

/// Runs `passes` network passes over PC1's kept points (pass `i` samples
/// with seed `seed + i`; later passes prefer rows earlier passes did not
/// see), then fills every other kept row by 3-NN inverse-squared-distance
/// interpolation from all network points.
pub fn dense_flow(
    engine: &Engine,
    pc1: &[[f32; 3]],
    pc2: &[[f32; 3]],
    region: Region,
    passes: usize,
    seed: u64,
) -> Result<DenseFlow> {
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
        let mut r = engine.flow(&cloud, &kept2, &opts)?;
        // The pass saw `cloud`; callers want rows (and exact coordinates) of PC1.
        for (k, row) in r.pc1_rows.iter_mut().enumerate() {
            *row = order[*row];
            r.points[k] = pc1[*row];
            if !seen[*row] {
                seen[*row] = true;
                flow[*row] = r.flow[k];
            }
        }
        results.push(r);
    }
    let sources: Vec<([f32; 3], [f32; 3])> =
        results.iter().flat_map(|r| r.points.iter().copied().zip(r.flow.iter().copied())).collect();
    let missing: Vec<usize> = kept1.iter().copied().filter(|&i| !seen[i]).collect();
    let grid = Nearest3::new(&sources);
    let filled: Vec<[f32; 3]> = missing.par_iter().map(|&i| grid.interpolate(pc1[i])).collect();
    for (&i, f) in missing.iter().zip(filled) {
        flow[i] = f;
    }
    Ok(DenseFlow {
        flow,
        kept: kept1.len(),
        from_network: kept1.len() - missing.len(),
        interpolated: missing.len(),
        passes: results,
    })
}
