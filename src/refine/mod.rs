//! Geometric refinement of the network's flow on real scans, as a pure
//! service over arrays (network frame: x left, y up, z forward; no GPU):
//!
//! 1. [`ego`]: the sensor's motion, by point-to-plane registration of the
//!    whole scans started from the network's rigid fit;
//! 2. the static test: is there a PC2 surface where the ego-motion puts a
//!    point? ([`ground`] points are static);
//! 3. [`objects`]: clusters that move against the ego-motion, each a rigid
//!    motion from the network's flow refined by ICP, with rejection tests;
//! 4. flow for every point: static points from the ego-motion (ground and
//!    points outside the network's region included), moving ones from their
//!    object, the rest from the network where it clearly disagrees with the
//!    ego-motion, else from the ego-motion.
//!
//! Each step says in [`Refined::notes`] when it fell back.
//!
//! ```
//! use halflow::odometry::Rigid;
//! use halflow::refine::{refine, RefineOptions};
//! // A box room 20 m wide, seen twice with the sensor 0.5 m further forward.
//! let mut pc1 = Vec::new();
//! for i in 0..80 {
//!     for j in 0..40 {
//!         let (a, b) = (i as f32 * 0.25 - 10.0, j as f32 * 0.1 - 1.5);
//!         pc1.extend([[a, b, 12.0], [-10.0, b, a + 2.0], [10.0, b, a + 2.0], [a, -1.7, j as f32 * 0.3]]);
//!     }
//! }
//! let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0], p[1], p[2] - 0.5]).collect();
//! let no_network = vec![[f32::NAN; 3]; pc1.len()];
//! let out = refine(&pc1, &pc2, &no_network, None, &RefineOptions::default());
//! assert!((out.ego.transform.translation[2] + 0.5).abs() < 0.01);
//! assert!(out.flow.iter().all(|f| f.iter().all(|v| v.is_finite())));
//! ```

pub mod ego;
pub mod ground;
pub mod icp;
pub mod normals;
pub mod objects;
pub mod voxel;

use std::time::{Duration, Instant};

use rayon::prelude::*;

pub use ego::{EgoMotion, EgoOptions, EgoSource};
pub use objects::{ObjectMotion, ObjectOptions};

use crate::odometry::{fit_of_flow, Rigid, Solver};
use voxel::{downsample, PointGrid};

/// What the refinement decided for a point (the `u8` of the labels file).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Label {
    /// Where the ego-motion puts it there is a PC2 surface (ground included).
    Static = 0,
    /// On a moving object, or the network's flow clearly disagrees with the ego-motion.
    Moving = 1,
    /// No PC2 surface near it either way (occluded, out of PC2's view, or a non-finite input row).
    Unknown = 2,
}

/// Options of [`refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineOptions {
    /// The registration's voxels and trust threshold.
    pub ego: EgoOptions,
    /// Clustering and the rejection tests of moving objects.
    pub objects: ObjectOptions,
    /// Look for moving objects (off: every point gets the ego-motion or the network's flow).
    pub find_objects: bool,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self { ego: EgoOptions::default(), objects: ObjectOptions::default(), find_objects: true }
    }
}

/// The refined flow of every PC1 point, with what it was made of.
#[derive(Clone, Debug)]
pub struct Refined {
    /// One row per PC1 point, finite for every finite point.
    pub flow: Vec<[f32; 3]>,
    /// One label per PC1 point.
    pub labels: Vec<Label>,
    /// The sensor's motion between the scans.
    pub ego: EgoMotion,
    /// The network's rigid fit of its own flow (the registration's first guess), if it had flow.
    pub network_fit: Option<Rigid>,
    /// The moving objects found, each with its rigid motion.
    pub objects: Vec<ObjectMotion>,
    /// One line for each fallback taken.
    pub notes: Vec<String>,
    /// Time of each step, in order.
    pub timings: Vec<(&'static str, Duration)>,
    /// Share of the points with network flow whose flow departs from the
    /// ego-motion's by more than 0.3 m (moving objects, or the network's errors).
    pub disagreement: f64,
}

impl Refined {
    /// The same result with its vectors and motions in `frame` (it is
    /// computed in the network frame).
    pub fn in_frame(mut self, frame: crate::io::Frame) -> Refined {
        use crate::io::Frame;
        if frame == Frame::Net {
            return self;
        }
        Frame::Net.convert_all(frame, &mut self.flow);
        let to = |t: &Rigid| crate::scan_flow::net_to_velodyne(t);
        self.ego.transform = to(&self.ego.transform);
        self.network_fit = self.network_fit.as_ref().map(to);
        for o in &mut self.objects {
            o.transform = to(&o.transform);
            o.centroid = Frame::Net.convert(frame, o.centroid);
        }
        self
    }

    /// The JSON sidecar `halflow flow` writes beside the flow: the
    /// ego-motion (row-major 4×4, PC1 → PC2 coordinates), how it was found,
    /// each moving object's motion, point count and fit, the label counts,
    /// the notes and the time of each step.
    pub fn summary_json(&self) -> serde_json::Value {
        let m = |t: &Rigid| t.to_matrix().to_vec();
        let [s, mv, u] = self.label_counts();
        serde_json::json!({
            "ego_motion": m(&self.ego.transform),
            "ego_source": self.ego.source,
            "ego_overlap": self.ego.overlap,
            "ego_residual_m": if self.ego.residual.is_finite() { Some(self.ego.residual) } else { None },
            "ego_degenerate_directions": self.ego.degenerate,
            "network_fit": self.network_fit.as_ref().map(m),
            "objects": self.objects.iter().map(|o| serde_json::json!({
                "motion": m(&o.transform),
                "points": o.rows.len(),
                "centroid": o.centroid,
                "residual_m": o.residual,
                "static_residual_m": o.static_residual,
            })).collect::<Vec<_>>(),
            "labels": { "static": s, "moving": mv, "unknown": u },
            "label_values": { "static": Label::Static as u8, "moving": Label::Moving as u8, "unknown": Label::Unknown as u8 },
            "notes": self.notes,
            "timings_ms": self.timings.iter().map(|(n, t)| (n.to_string(), serde_json::Value::from(t.as_secs_f64() * 1e3))).collect::<serde_json::Map<_, _>>(),
        })
    }

    /// The labels as bytes, one per PC1 point.
    pub fn label_bytes(&self) -> Vec<u8> {
        self.labels.iter().map(|l| *l as u8).collect()
    }

    /// How many points have each label: static, moving, unknown.
    pub fn label_counts(&self) -> [usize; 3] {
        let mut c = [0; 3];
        for l in &self.labels {
            c[*l as usize] += 1;
        }
        c
    }
}

/// The network's flow fitted by one rigid motion (robust, over at most 8192
/// of its finite rows): the registration's first guess.
pub fn network_fit(pc1: &[[f32; 3]], net_flow: &[[f32; 3]]) -> Option<Rigid> {
    let rows: Vec<usize> = (0..pc1.len()).filter(|&i| pc1[i].iter().chain(&net_flow[i]).all(|v| v.is_finite())).collect();
    if rows.len() < 10 {
        return None;
    }
    let step = rows.len().div_ceil(8192);
    let (src, flow): (Vec<[f32; 3]>, Vec<[f32; 3]>) = rows.iter().step_by(step).map(|&i| (pc1[i], net_flow[i])).unzip();
    fit_of_flow(&src, &flow, None, Solver::cauchy_default()).ok()
}

/// Where a point's static test looks for PC2 (metres): nearer points are
/// denser, so the allowance grows with range.
fn static_tolerance(p: [f32; 3]) -> (f32, f32) {
    let range = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let plane = 0.08 + 0.004 * range;
    let reach = (0.3 + 0.01 * range).min(0.6);
    (plane, reach)
}

/// Flow that differs from the ego-motion's by more than this is the
/// network's evidence of motion on its own (about three times its error on
/// static points).
const NETWORK_MOTION: f32 = 0.3;

/// Share of the points with network flow whose flow departs from `flow` by
/// more than [`NETWORK_MOTION`].
fn disagreement(net_flow: &[[f32; 3]], flow: &[[f32; 3]]) -> f64 {
    let (mut with, mut off) = (0usize, 0usize);
    for (n, f) in net_flow.iter().zip(flow) {
        if n.iter().all(|v| v.is_finite()) {
            with += 1;
            off += ((0..3).map(|k| (n[k] - f[k]).powi(2)).sum::<f32>() > NETWORK_MOTION * NETWORK_MOTION) as usize;
        }
    }
    if with == 0 {
        0.0
    } else {
        off as f64 / with as f64
    }
}

/// How far `q` is from PC2's surface: plane distance where the nearest
/// point within `reach` has a normal, point distance otherwise; `None` when
/// nothing is that near.
fn surface_offset(fine: &normals::Surface, q: [f32; 3], reach: f32) -> Option<f32> {
    let (j, d2) = fine.grid.nearest_within(q, reach)?;
    let (n, s) = (fine.normals[j], fine.grid.points[j]);
    Some(if n == [0.0; 3] { d2.sqrt() } else { (n[0] * (q[0] - s[0]) + n[1] * (q[1] - s[1]) + n[2] * (q[2] - s[2])).abs() })
}

/// [`surface_offset`], `reach` when nothing is near.
fn surface_distance(fine: &normals::Surface, q: [f32; 3], reach: f32) -> f32 {
    surface_offset(fine, q, reach).unwrap_or(reach)
}

/// Where the network's flow lands on a PC2 surface and the refined flow
/// clearly does not, the network's flow is kept (moving if it departs from
/// the ego-motion): the geometric model never overrides what the scans
/// contradict. Returns how many points kept it.
fn keep_supported(
    flow: &mut [[f32; 3]],
    labels: &mut [Label],
    pc1: &[[f32; 3]],
    net_flow: &[[f32; 3]],
    fine: &normals::Surface,
    ego_flow: &(dyn Fn([f32; 3]) -> [f32; 3] + Sync),
) -> usize {
    let reach = fine.grid.cell();
    let swap: Vec<bool> = (0..pc1.len())
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| {
            let (p, n, r) = (pc1[i], net_flow[i], flow[i]);
            if !n.iter().all(|v| v.is_finite()) {
                return false;
            }
            let d_net = surface_distance(fine, [p[0] + n[0], p[1] + n[1], p[2] + n[2]], reach);
            let d_ref = surface_distance(fine, [p[0] + r[0], p[1] + r[1], p[2] + r[2]], reach);
            d_net < 0.15 && d_ref > d_net + 0.1
        })
        .collect();
    let mut count = 0;
    for i in (0..pc1.len()).filter(|&i| swap[i]) {
        flow[i] = net_flow[i];
        let e = ego_flow(pc1[i]);
        let d = (0..3).map(|k| (net_flow[i][k] - e[k]).powi(2)).sum::<f32>().sqrt();
        labels[i] = if d > NETWORK_MOTION { Label::Moving } else { Label::Unknown };
        count += 1;
    }
    count
}

/// Refines `net_flow` (one row per PC1 point, NaN where the network gave
/// none) with the scans' geometry. `pc1` and `pc2` are finite points in
/// the network frame; `prior` is a predicted ego-motion (odometry's constant
/// velocity), tried as a start beside the network's fit and no motion.
pub fn refine(pc1: &[[f32; 3]], pc2: &[[f32; 3]], net_flow: &[[f32; 3]], prior: Option<Rigid>, opts: &RefineOptions) -> Refined {
    assert_eq!(pc1.len(), net_flow.len(), "one network flow row per PC1 point");
    let mut notes = Vec::new();
    let mut timings = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |name: &'static str, timings: &mut Vec<(&'static str, Duration)>| {
        timings.push((name, clock.elapsed()));
        clock = Instant::now();
    };
    let (ground1, ground2) = rayon::join(|| ground::ground_mask(pc1), || ground::ground_mask(pc2));
    let fit = network_fit(pc1, net_flow);
    lap("ground", &mut timings);

    let targets = ego::Targets::new(pc2, &opts.ego);
    let mut guesses: Vec<(Rigid, EgoSource)> = Vec::new();
    guesses.extend(fit.map(|f| (f, EgoSource::NetworkFit)));
    guesses.extend(prior.map(|p| (p, EgoSource::Prediction)));
    guesses.push((Rigid::identity(), EgoSource::Prediction));
    let ego = ego::ego_motion(pc1, &ground1, &targets, &guesses, &opts.ego, &mut notes);
    lap("ego-motion", &mut timings);

    let t = ego.transform;
    let ego_flow = |p: [f32; 3]| {
        let q = t.apply(p.map(|v| v as f64));
        [0, 1, 2].map(|k| (q[k] - p[k] as f64) as f32)
    };
    let fine = &targets.fine;
    let mut labels: Vec<Label> = (0..pc1.len())
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| {
            if ground1[i] {
                return Label::Static;
            }
            let p = pc1[i];
            let q = ego_flow(p);
            let q = [p[0] + q[0], p[1] + q[1], p[2] + q[2]];
            let (plane, reach) = static_tolerance(p);
            match surface_offset(fine, q, reach) {
                Some(off) if off < plane => Label::Static,
                _ => Label::Unknown,
            }
        })
        .collect();
    lap("static test", &mut timings);

    let mut objects = Vec::new();
    if opts.find_objects && ego.source == EgoSource::Registration {
        let candidates: Vec<usize> = (0..pc1.len()).filter(|&i| !ground1[i]).collect();
        let rest2: Vec<[f32; 3]> = pc2.iter().zip(&ground2).filter(|(_, g)| !**g).map(|(p, _)| *p).collect();
        let target = PointGrid::new(&downsample(&rest2, 0.15), objects::REACH);
        let fits: Vec<bool> = labels.iter().map(|l| *l == Label::Static).collect();
        objects = objects::moving_objects(pc1, net_flow, &candidates, &fits, &target, &t, &opts.objects);
    }
    lap("objects", &mut timings);

    let mut flow: Vec<[f32; 3]> = pc1.par_iter().with_min_len(1024).map(|p| ego_flow(*p)).collect();
    let disagreement = disagreement(net_flow, &flow);
    for (i, label) in labels.iter_mut().enumerate() {
        let n = net_flow[i];
        if *label == Label::Static || !n.iter().all(|v| v.is_finite()) {
            continue;
        }
        let e = flow[i];
        let d = [n[0] - e[0], n[1] - e[1], n[2] - e[2]];
        // The network's evidence of motion counts where PC2 has a surface at
        // its destination (else the point is occluded, or the network wrong).
        let p = pc1[i];
        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > NETWORK_MOTION * NETWORK_MOTION
            && surface_distance(fine, [p[0] + n[0], p[1] + n[1], p[2] + n[2]], fine.grid.cell()) < 0.15
        {
            flow[i] = n;
            *label = Label::Moving;
        }
    }
    for o in &objects {
        for &i in &o.rows {
            let p = pc1[i];
            let q = o.transform.apply(p.map(|v| v as f64));
            flow[i] = [0, 1, 2].map(|k| (q[k] - p[k] as f64) as f32);
            labels[i] = Label::Moving;
        }
    }
    if disagreement > 0.5 {
        notes.push(format!(
            "ego-motion: the network's flow departs from it on {:.0} % of its points: most of the scene may be \
             moving, and the registration may have followed the movers",
            100.0 * disagreement
        ));
    }
    let kept = keep_supported(&mut flow, &mut labels, pc1, net_flow, fine, &ego_flow);
    if kept * 20 > pc1.len() {
        notes.push(format!(
            "refinement: {kept} points kept the network's flow, which PC2's surfaces support better than the \
             refined flow (a scene where most points move?)"
        ));
    }
    lap("flow", &mut timings);
    Refined { flow, labels, ego, network_fit: fit, objects, notes, timings, disagreement }
}
