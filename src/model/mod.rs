//! HALFlow as a [`Graph`]: presets and the layer table of NETWORK.md, step by
//! step. Knows nothing of wgpu: the graph is data that an executor runs.
//!
//! Graph inputs ([`names`]): `xyz` `[2, N, 3]` (PC1 then PC2, centred,
//! network frame) and `centres0` `[2, n0, 3]` (the first n0 points of each
//! cloud). Outputs: `flow_l0..flow_l3`, the sampled coordinates of each
//! level and, for tests, the intermediates named as in
//! `tests/golden/README.md`. Blocks pass tensor handles; batch, point counts
//! and channels travel in the graph's shapes, layer widths come from the
//! weights.

mod blocks;

use crate::graph::Graph;
use crate::Result;
use blocks::Net;

/// Input size and neighbourhood sizes (NETWORK.md "Presets").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Preset {
    /// Points per input cloud.
    pub n: usize,
    /// Layer-0 centres = output points (n / 4).
    pub n0: usize,
    /// Layer-0 kNN.
    pub k0: usize,
    /// Layer-1 kNN.
    pub k1: usize,
}

impl Preset {
    /// The released FlyingThings3D configuration: 8192 points, K = 32 / 24.
    pub const FT3D: Preset = Preset { n: 8192, n0: 2048, k0: 32, k1: 24 };
    /// The larger KITTI configuration: 16384 points, K = 64 / 64.
    pub const KITTI: Preset = Preset { n: 16384, n0: 4096, k0: 64, k1: 64 };

    /// Another input size with ft3d's neighbourhoods; n0 = n / 4 must be at least 1024.
    pub fn custom(n: usize) -> Result<Preset> {
        if !n.is_multiple_of(4) || n / 4 < 1024 {
            return Err(crate::Error::invalid(format!("preset: N = {n} must be a multiple of 4 with N/4 >= 1024")));
        }
        Ok(Preset { n, n0: n / 4, ..Preset::FT3D })
    }

    /// `ft3d`, `kitti` or a number N.
    pub fn parse(s: &str) -> Result<Preset> {
        match s {
            "ft3d" => Ok(Preset::FT3D),
            "kitti" => Ok(Preset::KITTI),
            _ => s
                .parse::<usize>()
                .map_err(|_| crate::Error::invalid(format!("preset {s:?}: expected ft3d, kitti or a point count")))
                .and_then(Preset::custom),
        }
    }
}

/// One 1x1 convolution with BatchNorm folded in: `y = x W + b`, `W [cin][cout]`.
#[derive(Clone, Debug)]
pub struct Conv {
    /// `W [cin][cout]`, row-major.
    pub w: Vec<f32>,
    /// `b [cout]`.
    pub b: Vec<f32>,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
}

/// Where the model gets its (folded) layers from, by scope name (e.g. `sa1.layer0.conv0`).
pub trait ConvSource {
    /// The folded layer at `scope`, or an error naming what is missing or mis-sized.
    fn conv(&self, scope: &str) -> Result<Conv>;
}

/// Names of the graph's inputs and of the outputs the engine reads, shared
/// by the model, the engine and `halflow bench`.
pub mod names {
    /// `[2, N, 3]`: PC1 then PC2, centred, network frame.
    pub const XYZ: &str = "xyz";
    /// `[2, n0, 3]`: the first n0 points of each cloud (layer 0's centres).
    pub const CENTRES0: &str = "centres0";
    /// Flow at levels 0..3 (`[1, points, 3]`).
    pub const FLOW: [&str; 4] = ["flow_l0", "flow_l1", "flow_l2", "flow_l3"];
    /// PC1's points at levels 0..3, where `FLOW` is given (level 3: `layer3_flow`'s FPS).
    pub const POINTS: [&str; 4] = ["xyz.pc1.l0", "xyz.pc1.l1", "xyz.pc1.l2", "xyz.l3_flow"];
}

/// Level sizes: l0 = n0, then 1024, 256, 64, 16.
pub const L1: usize = 1024;
/// Points at level 2.
pub const L2: usize = 256;
/// Points at level 3.
pub const L3: usize = 64;
/// Points at level 4 (the coarsest set conv).
pub const L4: usize = 16;

/// Builds the whole forward pass (NETWORK.md "Whole graph", steps 1-21).
/// Readable outputs: flows, level coordinates, FPS lists.
pub fn build(preset: Preset, weights: &dyn ConvSource) -> Result<Graph> {
    build_graph(preset, weights, false)
}

/// [`build`] with every named intermediate (features, cost volumes, ...)
/// readable, as `tests/golden` names them. Uses more device memory.
pub fn build_debug(preset: Preset, weights: &dyn ConvSource) -> Result<Graph> {
    build_graph(preset, weights, true)
}

fn build_graph(preset: Preset, weights: &dyn ConvSource, debug: bool) -> Result<Graph> {
    let Preset { n, n0, k0, k1 } = preset;
    let mut net = Net::new(weights, debug);
    let xyz = net.g.input(names::XYZ, [2, n, 3]);
    let centres0 = net.g.input(names::CENTRES0, [2, n0, 3]);

    // Step 1: encoder, PC1 and PC2 together (batch 2, shared weights).
    let f_l0 = net.set_conv("sa1.layer0", xyz, None, centres0, k0, "feat.l0")?;
    let (xyz_l1, f_l1) = net.fps_set_conv("sa1.layer1", centres0, f_l0, L1, k1, "l1")?;
    let (xyz_l2, f_l2) = net.fps_set_conv("sa1.layer2", xyz_l1, f_l1, L2, 16, "l2")?;
    // Layer 3 runs on PC2 only (PC1's is never used).
    let xyz2_l2 = net.second(xyz_l2, "xyz.pc2.l2");
    let f2_l2 = net.second(f_l2, "feat.pc2.l2");
    let (xyz2_l3, f2_l3) = net.fps_set_conv("sa1.layer3", xyz2_l2, f2_l2, L3, 16, "pc2.l3")?;
    net.name_fps("fps.pc2.l3");
    net.output("feat.pc2.l3", f2_l3);

    let xyz1_l0 = net.first(centres0, names::POINTS[0]);
    let xyz1_l1 = net.first(xyz_l1, names::POINTS[1]);
    let xyz2_l1 = net.second(xyz_l1, "xyz.pc2.l1");
    let xyz1_l2 = net.first(xyz_l2, names::POINTS[2]);
    let f1_l0 = net.first(f_l0, "feat.pc1.l0");
    let f1_l1 = net.first(f_l1, "feat.pc1.l1");
    let f2_l1 = net.second(f_l1, "feat.pc2.l1");
    let f1_l2 = net.first(f_l2, "feat.pc1.l2");
    net.second(f_l0, "feat.pc2.l0");

    // Step 2: attentive embedding at level 2.
    let emb_l2 = net.cost_volume("flow_embedding_2", xyz1_l2, f1_l2, xyz2_l2, f2_l2, 4, 32, "emb_l2")?;
    // Steps 3-4: set conv down to levels 3 and 4 on PC1's embedding.
    let (xyz1_l3, feat_l3) = net.fps_set_conv("layer3_flow", xyz1_l2, emb_l2, L3, 16, "l3_flow")?;
    net.name_fps("fps.l3_flow");
    net.output("feat_l3", feat_l3);
    let (xyz1_l4, feat_l4) = net.fps_set_conv("layer4", xyz1_l3, feat_l3, L4, 8, "l4")?;
    net.name_fps("fps.l4");
    net.output("feat_l4", feat_l4);
    // Steps 5-9: level 3.
    let up_l3 = net.set_upconv("up_sa_layer1", xyz1_l3, feat_l3, xyz1_l4, feat_l4, 8, "up_l3")?;
    let coarse_l3 = net.linear("fc2_flow3", up_l3)?;
    let warped_l3 = net.add(xyz1_l3, coarse_l3, "warped_l3");
    let cv_l3 = net.cost_volume("l3_cost_volume", warped_l3, feat_l3, xyz2_l3, f2_l3, 4, 6, "cv_l3")?;
    let fine_l3 = net.finer("l3_finer", &[coarse_l3, feat_l3, cv_l3, up_l3], "fine_l3")?;
    let flow_l3 = net.linear("flow3", fine_l3)?;
    net.output(names::FLOW[3], flow_l3);
    // Steps 10-14: level 2.
    let up_l2 = net.set_upconv("up_sa_layer2", xyz1_l2, f1_l2, xyz1_l3, fine_l3, 8, "up_l2")?;
    let coarse_l2 = net.interpolate(xyz1_l2, xyz1_l3, flow_l3, "coarse_l2")?;
    let warped_l2 = net.add(xyz1_l2, coarse_l2, "warped_l2");
    let cv_l2 = net.cost_volume("l2_cost_volume", warped_l2, f1_l2, xyz2_l2, f2_l2, 4, 6, "cv_l2")?;
    let fine_l2 = net.finer("l2_finer", &[coarse_l2, f1_l2, cv_l2, up_l2], "fine_l2")?;
    let flow_l2 = net.linear("flow2", fine_l2)?;
    net.output(names::FLOW[2], flow_l2);
    // Steps 15-19: level 1.
    let up_l1 = net.set_upconv("up_sa_layer1_folw", xyz1_l1, f1_l1, xyz1_l2, fine_l2, 8, "up_l1")?;
    let coarse_l1 = net.interpolate(xyz1_l1, xyz1_l2, flow_l2, "coarse_l1")?;
    let warped_l1 = net.add(xyz1_l1, coarse_l1, "warped_l1");
    let cv_l1 = net.cost_volume("l1_cost_volume", warped_l1, f1_l1, xyz2_l1, f2_l1, 4, 6, "cv_l1")?;
    let fine_l1 = net.finer("l1_finer", &[coarse_l1, f1_l1, cv_l1, up_l1], "fine_l1")?;
    let flow_l1 = net.linear("flow1", fine_l1)?;
    net.output(names::FLOW[1], flow_l1);
    // Steps 20-21: back to the n0 layer-0 centres.
    let fine_l0 = net.interpolate(xyz1_l0, xyz1_l1, fine_l1, "interp_l0")?;
    let h_l0 = net.mlp("fa_layer4", &["conv_0", "conv_1"], &[fine_l0, f1_l0], "h_l0")?;
    let h_fc1 = net.mlp("", &["fc1"], &[h_l0], "fc1")?;
    let flow_l0 = net.linear("fc2", h_fc1)?;
    net.output(names::FLOW[0], flow_l0);
    net.g.check()?;
    Ok(net.g)
}

impl ConvSource for crate::weights::Weights {
    fn conv(&self, scope: &str) -> Result<Conv> {
        let name = format!("{scope}.weight");
        let shape = &self.try_get(&name).ok_or_else(|| crate::Error::Weights(format!("missing tensor {name}")))?.shape;
        let (cin, cout) = (shape[0], shape[1]);
        let (w, b) = self.folded_conv(scope);
        Ok(Conv { w, b, cin, cout })
    }
}
