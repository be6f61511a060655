//! The paper's evaluation protocol (NETWORK.md "Input preparation" 5): depth limit in
//! both frames, and for KITTI ground removal, in the network frame (x left, y up,
//! z forward). The KITTI protocol is the region `scan_flow::Region::LIDAR` feeds the
//! network with on raw scans.

use super::PairData;
use crate::scan_flow::region::{GROUND_Y, MAX_DEPTH, MIN_DEPTH};

/// Which points of a pair count.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Protocol {
    /// Keep a point only if pc1.z > min_depth and (pc1 + gt).z > min_depth.
    pub min_depth: Option<f64>,
    /// Keep a point only if pc1.z < max_depth and (pc1 + gt).z < max_depth.
    pub max_depth: Option<f64>,
    /// Drop a point as ground if pc1.y < ground_y and (pc1 + gt).y < ground_y.
    pub ground_y: Option<f64>,
}

impl Protocol {
    /// No filtering.
    pub const NONE: Protocol = Protocol { min_depth: None, max_depth: None, ground_y: None };
    /// FlyingThings3D: depth < 35 m in both frames.
    pub const FT3D: Protocol = Protocol { min_depth: None, max_depth: Some(MAX_DEPTH), ground_y: None };
    /// KITTI: depth 0..35 m and ground removed below net-frame y = −1.35 m, the value of
    /// NETWORK.md. (HPLFlowNet's code uses −1.4 on its processed KITTI frame, and the
    /// official-graph fixture kept y > −1.4; pass `ground_y: Some(-1.4)` to match those.)
    /// Processed KITTI frames hold only points in front (z > 0); the lower bound matters
    /// for whole LiDAR scans, where it drops what lies behind the sensor.
    pub const KITTI: Protocol = Protocol { min_depth: Some(MIN_DEPTH), max_depth: Some(MAX_DEPTH), ground_y: Some(GROUND_Y) };

    /// The network's region with the protocol's depth and ground limits (on
    /// PC1's points alone: the region never sees the ground truth).
    pub fn region(&self) -> crate::scan_flow::Region {
        crate::scan_flow::Region {
            min_depth: self.min_depth.map(|v| v as f32),
            max_depth: self.max_depth.map(|v| v as f32),
            ground_y: self.ground_y.map(|v| v as f32),
            max_radius: None,
        }
    }

    /// Whether a point p of PC1 with ground-truth destination q = p + gt counts. As in
    /// HPLFlowNet, "ground" needs both p and q below the threshold; depth needs both in range.
    pub fn keeps(&self, p: [f32; 3], q: [f32; 3]) -> bool {
        let near = self.max_depth.is_none_or(|d| (p[2] as f64) < d && (q[2] as f64) < d);
        let ahead = self.min_depth.is_none_or(|d| (p[2] as f64) > d && (q[2] as f64) > d);
        let ground = self.ground_y.is_some_and(|h| (p[1] as f64) < h && (q[1] as f64) < h);
        near && ahead && !ground
    }

    /// Whether a point of an uncorresponded PC2 counts (its own depth and height only).
    pub fn keeps_single(&self, p: [f32; 3]) -> bool {
        self.keeps(p, p)
    }

    /// Indices of PC1 rows that count (ground-truth flow `gt`, same rows; rows marked
    /// invalid in `valid` are dropped too).
    pub fn keep_indices(&self, pc1: &[[f32; 3]], gt: &[[f32; 3]], valid: Option<&[bool]>) -> Vec<usize> {
        (0..pc1.len().min(gt.len()))
            .filter(|&i| valid.is_none_or(|v| v[i]))
            .filter(|&i| {
                let (p, f) = (pc1[i], gt[i]);
                self.keeps(p, [p[0] + f[0], p[1] + f[1], p[2] + f[2]])
            })
            .collect()
    }

    /// The pair with the protocol applied: PC1 rows (and their flow; PC2 rows too when
    /// they correspond) filtered by [`Self::keep_indices`], an uncorresponded PC2 by
    /// [`Self::keeps_single`]. The pair must already be in the network frame.
    pub fn apply(&self, pair: &PairData) -> PairData {
        let idx = self.keep_indices(&pair.pc1, &pair.flow, pair.valid.as_deref());
        let pick = |v: &[[f32; 3]]| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
        let pc2 = if pair.pc2_corresponds {
            pick(&pair.pc2)
        } else {
            pair.pc2.iter().copied().filter(|p| self.keeps_single(*p)).collect()
        };
        PairData {
            name: pair.name.clone(),
            pc1: pick(&pair.pc1),
            pc2,
            flow: pick(&pair.flow),
            valid: None,
            pc2_corresponds: pair.pc2_corresponds,
            frame: pair.frame,
        }
    }
}
