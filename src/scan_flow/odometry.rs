//! Odometry helpers over the engine: one network pass per pair, rigid
//! increments from it, and the frame change back to Velodyne.

use super::Region;
use crate::engine::{Engine, FlowOptions, FlowResult, Sampling};
use crate::{Error, Result};

/// One network pass over a pair (both in the network frame), inside `region`:
/// the network's sampled PC1 points and their flow, ready for rigid fits.
pub fn pair_flow(engine: &Engine, pc1: &[[f32; 3]], pc2: &[[f32; 3]], region: Region, seed: u64) -> Result<FlowResult> {
    let k1: Vec<[f32; 3]> = pc1.iter().copied().filter(|p| region.keeps(*p)).collect();
    let k2: Vec<[f32; 3]> = pc2.iter().copied().filter(|p| region.keeps(*p)).collect();
    if k1.len() < 3 || k2.len() < 3 {
        return Err(Error::invalid(format!("only {} and {} points inside the region", k1.len(), k2.len())));
    }
    engine.flow(&k1, &k2, &FlowOptions { sampling: Sampling::Random { seed }, all_levels: false })
}

/// The pose of frame k+1 in frame k's coordinates, once per solver, from ONE
/// network pass over a pair ([`pair_flow`]; the pass is the expensive part):
/// a rigid fit of the network's points `p → p + f`, inverted. Results are in
/// the network frame, in `solvers` order; see [`net_to_velodyne`].
pub fn pair_increments(
    engine: &Engine,
    pc1: &[[f32; 3]],
    pc2: &[[f32; 3]],
    region: Region,
    solvers: &[crate::odometry::Solver],
    seed: u64,
) -> Result<Vec<crate::odometry::Rigid>> {
    let r = pair_flow(engine, pc1, pc2, region, seed)?;
    solvers.iter().map(|&s| crate::odometry::increment_from_flow(&r.points, &r.flow, None, s)).collect()
}

/// A rigid transform expressed in the network frame, re-expressed in the
/// Velodyne frame (`net = M velo` with `M` the axis permutation `(y, z, x)`).
pub fn net_to_velodyne(t: &crate::odometry::Rigid) -> crate::odometry::Rigid {
    // Columns of M^-1: net x (left) is velo y, net y (up) is velo z, net z (forward) is velo x.
    let m_inv = crate::odometry::Rigid::new([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [0.0; 3]);
    t.conjugate(&m_inv)
}

/// [`pair_increments`] with each rigid fit refined by registering the whole
/// scans (both in the network frame, every finite point; [`crate::refine::ego`]):
/// the fit, `prior` (the last pair's motion, a constant-velocity
/// prediction) and no motion are the registration's starts. Returns per
/// solver the increment (pose of frame k+1 in frame k) and how the
/// ego-motion was found; `notes` gets a line per fallback.
#[allow(clippy::too_many_arguments)] // the odometry loop's state, passed through
pub fn refined_pair_increments(
    engine: &Engine,
    pc1: &[[f32; 3]],
    pc2: &[[f32; 3]],
    region: Region,
    solvers: &[crate::odometry::Solver],
    seed: u64,
    prior: Option<&crate::odometry::Rigid>,
    opts: &crate::refine::EgoOptions,
    notes: &mut Vec<String>,
) -> Result<Vec<(crate::odometry::Rigid, crate::refine::EgoMotion)>> {
    use crate::refine::{ego, ground::ground_mask, EgoSource};
    let r = pair_flow(engine, pc1, pc2, region, seed)?;
    let ground = ground_mask(pc1);
    let targets = ego::Targets::new(pc2, opts);
    let mut out = Vec::new();
    for &s in solvers {
        let mut guesses = Vec::new();
        // The fit takes p to p + f (PC1 → PC2 coordinates), as the ego-motion does.
        if let Ok(fit) = crate::odometry::fit_of_flow(&r.points, &r.flow, None, s) {
            guesses.push((fit, EgoSource::NetworkFit));
        }
        guesses.extend(prior.map(|p| (p.inverse(), EgoSource::Prediction)));
        guesses.push((crate::odometry::Rigid::identity(), EgoSource::Prediction));
        let e = ego::ego_motion(pc1, &ground, &targets, &guesses, opts, notes);
        out.push((e.transform.inverse(), e));
    }
    Ok(out)
}
