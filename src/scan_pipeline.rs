//! Whole-scan work on in-memory clouds, with the rules `halflow flow` and
//! `halflow odometry` apply to files: non-finite rows, frames, the region
//! options and their defaults, NaN for rows outside the region, and a pose
//! chain fed scan by scan. For callers that hold arrays instead of files
//! (the Python binding, applications); the results equal the CLI's.
//!
//! ```no_run
//! use halflow::scan_pipeline::{scan_flow, ScanFlowOptions};
//! # fn main() -> halflow::Result<()> {
//! let engine = halflow::Engine::new(&halflow::default_weights(), &Default::default())?;
//! let pc1 = halflow::io::read_cloud("data/kitti-00/000000.bin".as_ref())?.points;
//! let pc2 = halflow::io::read_cloud("data/kitti-00/000001.bin".as_ref())?.points;
//! // Velodyne frame in and out, one flow row per PC1 row (NaN outside the region).
//! let flow = scan_flow(&engine, &pc1, &pc2, &ScanFlowOptions::default())?.flow;
//! assert_eq!(flow.len(), pc1.len());
//! # Ok(()) }
//! ```

use crate::io::Frame;
use crate::odometry::{Rigid, Solver};
use crate::refine::{refine, Label, RefineOptions, Refined};
use crate::scan_flow::ground::{ground_height, threshold_for};
use crate::scan_flow::{dense_flow, net_to_velodyne, pair_increments, refined_pair_increments, Region, GROUND_Y, MAX_DEPTH};
use crate::{Engine, Error, Result};

pub mod drive;

/// The region options of `halflow flow`, with its names and defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionRules {
    /// Keep points with depth (net z) below this (metres).
    pub max_depth: f32,
    /// Keep points behind the sensor too (default: only depth > 0, as the paper).
    pub keep_behind: bool,
    /// Drop points lower than this (net y, metres); applied to Velodyne-frame input only.
    pub ground_height: GroundHeight,
    /// Keep ground points.
    pub keep_ground: bool,
    /// Keep points within this horizontal radius (metres).
    pub max_radius: Option<f32>,
    /// Use every point (`--no-region`): the other fields are ignored.
    pub everything: bool,
}

impl Default for RegionRules {
    fn default() -> Self {
        Self {
            max_depth: MAX_DEPTH as f32,
            keep_behind: false,
            ground_height: GroundHeight::At(GROUND_Y as f32),
            keep_ground: false,
            max_radius: None,
            everything: false,
        }
    }
}

/// Where [`RegionRules`] drops the ground (network y, metres): a fixed
/// height, or `Auto` (`--ground-height auto`): 0.38 m above the ground found
/// in PC1 ([`ground_height`], [`threshold_for`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroundHeight {
    /// Drop points below this network-frame height (metres).
    At(f32),
    /// 0.38 m above the ground found in PC1.
    Auto,
}

/// Why an automatic ground height failed (the CLI and the binding say the same).
pub const NO_GROUND: &str = "the automatic ground height found no ground (no 5 cm band of heights 0.2-4 m below \
                             the sensor holds 5 % of the points 3-25 m away): give the height";

impl RegionRules {
    /// Every point, as `--no-region`.
    pub const EVERYTHING: RegionRules = RegionRules {
        max_depth: MAX_DEPTH as f32,
        keep_behind: false,
        ground_height: GroundHeight::At(GROUND_Y as f32),
        keep_ground: false,
        max_radius: None,
        everything: true,
    };

    /// Whether the region drops ground for input given in `frame`: the paper
    /// removes it on LiDAR (Velodyne-frame) input only, as `halflow flow` does.
    pub fn removes_ground(&self, frame: Frame) -> bool {
        !self.everything && !self.keep_ground && frame == Frame::Velodyne
    }

    /// The network-frame region for input given in `frame`, with PC1
    /// (`pc1_net`, network frame) deciding an automatic ground height; the
    /// error is [`NO_GROUND`].
    pub fn region(&self, frame: Frame, pc1_net: &[[f32; 3]]) -> std::result::Result<Region, String> {
        let ground_y = match (self.removes_ground(frame), self.ground_height) {
            (false, _) => None,
            (true, GroundHeight::At(h)) => Some(h),
            (true, GroundHeight::Auto) => Some(threshold_for(ground_height(pc1_net).ok_or_else(|| NO_GROUND.to_string())?)),
        };
        Ok(self.region_with(ground_y))
    }

    /// The region with a fixed ground height: `None` for an automatic one
    /// (it needs a scan: [`region`](Self::region)).
    pub fn fixed_region(&self, frame: Frame) -> Option<Region> {
        match (self.removes_ground(frame), self.ground_height) {
            (false, _) => Some(self.region_with(None)),
            (true, GroundHeight::At(h)) => Some(self.region_with(Some(h))),
            (true, GroundHeight::Auto) => None,
        }
    }

    /// The region with ground below `ground_y` removed (`None`: kept).
    fn region_with(&self, ground_y: Option<f32>) -> Region {
        if self.everything {
            return Region::ALL;
        }
        Region {
            min_depth: (!self.keep_behind).then_some(0.0),
            max_depth: Some(self.max_depth),
            ground_y,
            max_radius: self.max_radius,
        }
    }
}

/// How [`scan_flow`] reads its inputs; the defaults are `halflow flow`'s for `.bin` scans.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanFlowOptions {
    /// Frame of both inputs and of the returned flow.
    pub frame: Frame,
    /// Which points the network sees.
    pub region: RegionRules,
    /// Network passes over disjoint random samples.
    pub passes: usize,
    /// Seed of the network's random sampling.
    pub seed: u64,
    /// The geometric refinement of the network's flow (`--refine on`, the
    /// default); `None` gives the network's flow alone (`--refine off`).
    pub refine: Option<RefineOptions>,
}

impl Default for ScanFlowOptions {
    fn default() -> Self {
        Self {
            frame: Frame::Velodyne,
            region: RegionRules::default(),
            passes: 1,
            seed: 0,
            refine: Some(RefineOptions::default()),
        }
    }
}

impl ScanFlowOptions {
    /// The network's flow alone, as `--refine off`.
    pub fn network_only(self) -> Self {
        Self { refine: None, ..self }
    }
}

/// Flow for every row of PC1, as `halflow flow -o x.npy` writes it.
#[derive(Clone, Debug)]
pub struct ScanFlow {
    /// One row per PC1 row, in the input frame: network flow, interpolated
    /// flow, or NaN (outside the region, or a non-finite input row).
    pub flow: Vec<[f32; 3]>,
    /// Finite PC1 rows inside the region.
    pub kept: usize,
    /// Kept rows with the network's own flow.
    pub from_network: usize,
    /// Kept rows with 3-NN interpolated flow.
    pub interpolated: usize,
    /// PC1 and PC2 rows dropped for a non-finite coordinate.
    pub non_finite: [usize; 2],
    /// PC1 and PC2 points inside the region (below the network's N, the sample repeats points).
    pub in_region: [usize; 2],
    /// With refinement: one label per PC1 row (non-finite rows are unknown).
    pub labels: Option<Vec<Label>>,
    /// With refinement: the ego-motion, objects and notes, in the input frame
    /// (its `flow` is `flow` above for the finite rows; its object rows index those rows).
    pub refined: Option<Refined>,
}

/// A cloud's finite points in the network frame.
#[derive(Debug, PartialEq)]
struct Prepared {
    net: Vec<[f32; 3]>,
    /// The input row of each point, when some rows were dropped.
    rows: Option<Vec<usize>>,
}

fn prepared(name: &str, points: &[[f32; 3]], frame: Frame) -> Result<Prepared> {
    if points.is_empty() {
        return Err(Error::invalid(format!("{name} has no points")));
    }
    let rows = crate::io::finite_rows(points);
    let mut net: Vec<[f32; 3]> = match &rows {
        None => points.to_vec(),
        Some(rows) if rows.is_empty() => {
            return Err(Error::invalid(format!(
                "{name}: all {} points have non-finite (NaN or infinite) coordinates",
                points.len()
            )))
        }
        Some(rows) => rows.iter().map(|&i| points[i]).collect(),
    };
    frame.convert_all(Frame::Net, &mut net);
    Ok(Prepared { net, rows })
}

/// Scene flow for every row of `pc1` towards `pc2` (both in `opts.frame`),
/// as `halflow flow PC1 PC2 -o x.npy` computes it: non-finite rows dropped
/// (and given NaN), the region, `opts.passes` network passes, 3-NN
/// interpolation for the other kept rows, NaN outside the region.
pub fn scan_flow(engine: &Engine, pc1: &[[f32; 3]], pc2: &[[f32; 3]], opts: &ScanFlowOptions) -> Result<ScanFlow> {
    let Prepared { net: net1, rows: rows1 } = prepared("PC1", pc1, opts.frame)?;
    let net2 = prepared("PC2", pc2, opts.frame)?.net;
    let region = opts.region.region(opts.frame, &net1).map_err(|why| Error::invalid(format!("PC1: {why}")))?;
    for (name, net) in [("PC1", &net1), ("PC2", &net2)] {
        if let Some(why) = region.shortfall(net, opts.frame) {
            return Err(Error::invalid(format!("{name}: {why}")));
        }
    }
    let dense = dense_flow(engine, &net1, &net2, region, opts.passes, opts.seed)?;
    let refined = opts.refine.map(|r| refine(&net1, &net2, &dense.flow, None, &r).in_frame(opts.frame));
    let mut flow = match &refined {
        Some(r) => r.flow.clone(),
        None => {
            let mut flow = dense.flow;
            Frame::Net.convert_all(opts.frame, &mut flow);
            flow
        }
    };
    let mut labels = refined.as_ref().map(|r| r.labels.clone());
    let non_finite = [pc1.len() - net1.len(), pc2.len() - net2.len()];
    if let Some(rows) = rows1 {
        // Rows dropped as non-finite get NaN, so row i is still the input's row i.
        flow = expand_rows(&rows, &flow, pc1.len(), [f32::NAN; 3]);
        labels = labels.map(|l| expand_rows(&rows, &l, pc1.len(), Label::Unknown));
    }
    let in_region = [dense.kept, net2.iter().filter(|p| region.keeps(**p)).count()];
    Ok(ScanFlow {
        flow,
        kept: dense.kept,
        from_network: dense.from_network,
        interpolated: dense.interpolated,
        non_finite,
        in_region,
        labels,
        refined,
    })
}

/// Values of the kept `rows` spread back over `len` rows, `fill` elsewhere.
pub fn expand_rows<T: Copy>(rows: &[usize], values: &[T], len: usize, fill: T) -> Vec<T> {
    let mut full = vec![fill; len];
    for (&row, v) in rows.iter().zip(values) {
        full[row] = *v;
    }
    full
}

/// A rigid-fit solver by its `halflow odometry --solver` name (`plain`, `cauchy`).
pub fn solver_by_name(name: &str) -> Result<Solver> {
    match name {
        "plain" => Ok(Solver::Plain),
        "cauchy" => Ok(Solver::cauchy_default()),
        _ => Err(Error::invalid(format!("solver {name:?}: expected plain or cauchy"))),
    }
}

/// How [`ScanOdometry`] fits and reports poses; the defaults are `halflow odometry`'s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryOptions {
    /// The rigid fit of each pair's flow.
    pub solver: Solver,
    /// Network-frame region of both scans of a pair (`--no-region`: [`Region::ALL`]).
    pub region: Region,
    /// Sampling seed of every pair.
    pub seed: u64,
    /// Velodyne → camera-0 calibration (`--calib`): poses in the camera-0 frame.
    pub calib_tr: Option<Rigid>,
    /// Refine each rigid fit by registering the whole scans (`--refine on`,
    /// the default); `None`: the fit alone (`--refine off`).
    pub refine: Option<crate::refine::EgoOptions>,
}

impl Default for OdometryOptions {
    fn default() -> Self {
        Self {
            solver: Solver::cauchy_default(),
            region: Region::LIDAR,
            seed: 0,
            calib_tr: None,
            refine: Some(crate::refine::EgoOptions::default()),
        }
    }
}

/// `halflow odometry` fed one Velodyne-frame scan at a time: pose k is
/// the one line k of its pose file holds.
#[derive(Clone, Debug)]
pub struct ScanOdometry {
    opts: OdometryOptions,
    /// The last scan (network frame, non-finite points dropped).
    previous: Option<Vec<[f32; 3]>>,
    /// Pose of every scan so far in the output frame (the CLI's pose file).
    poses: Vec<Rigid>,
    /// The last increment (network frame): the next registration's constant-velocity start.
    last_increment: Option<Rigid>,
    /// Fallback notes of the last pair.
    notes: Vec<String>,
}

impl ScanOdometry {
    /// An odometry with no scan yet.
    pub fn new(opts: OdometryOptions) -> Self {
        Self { opts, previous: None, poses: Vec::new(), last_increment: None, notes: Vec::new() }
    }

    /// The options it runs with.
    pub fn options(&self) -> &OdometryOptions {
        &self.opts
    }

    /// Scans taken so far.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether no scan was taken yet.
    pub fn is_empty(&self) -> bool {
        self.previous.is_none()
    }

    /// Takes the next scan (KITTI Velodyne frame, any number of points) and
    /// returns its pose; the first scan's pose is the identity. A failed
    /// pair leaves the state as it was.
    pub fn push(&mut self, engine: &Engine, scan: &[[f32; 3]]) -> Result<Rigid> {
        if scan.is_empty() {
            return Err(Error::invalid("scan has no points"));
        }
        let mut points: Vec<[f32; 3]> = scan.iter().copied().filter(|p| p.iter().all(|v| v.is_finite())).collect();
        Frame::Velodyne.convert_all(Frame::Net, &mut points);
        if let Some(why) = self.opts.region.shortfall(&points, Frame::Velodyne) {
            return Err(Error::invalid(format!("scan {}: {why}", self.poses.len())));
        }
        let Some(previous) = &self.previous else {
            self.previous = Some(points);
            self.poses.push(Rigid::identity());
            return Ok(Rigid::identity());
        };
        let (region, solvers, seed) = (self.opts.region, [self.opts.solver], self.opts.seed);
        let mut notes = Vec::new();
        let inc = match &self.opts.refine {
            Some(ego) => {
                let prior = self.last_increment.as_ref();
                refined_pair_increments(engine, previous, &points, region, &solvers, seed, prior, ego, &mut notes)?[0].0
            }
            None => pair_increments(engine, previous, &points, region, &solvers, seed)?[0],
        };
        self.last_increment = Some(inc);
        self.notes = notes;
        let last = self.poses[self.poses.len() - 1];
        let pose = crate::odometry::next_output_pose(&last, &net_to_velodyne(&inc), self.opts.calib_tr.as_ref());
        self.poses.push(pose);
        self.previous = Some(points);
        Ok(pose)
    }

    /// The fallback notes of the last pair (empty when the registration was trusted).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Every pose so far, in the output frame (what the CLI's pose file holds).
    pub fn poses(&self) -> Vec<Rigid> {
        self.poses.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_rules_follow_the_cli() {
        let r = RegionRules::default();
        let fixed = |r: &RegionRules, frame| r.region(frame, &[]).unwrap();
        assert_eq!(fixed(&r, Frame::Velodyne), Region::LIDAR);
        assert_eq!(fixed(&r, Frame::Net).ground_y, None, "network-frame input keeps its ground");
        assert_eq!(fixed(&RegionRules::EVERYTHING, Frame::Velodyne), Region::ALL);
        let wide = RegionRules { keep_behind: true, max_radius: Some(20.0), ..Default::default() };
        assert_eq!(fixed(&wide, Frame::Velodyne).min_depth, None);
        assert_eq!(fixed(&wide, Frame::Velodyne).max_radius, Some(20.0));
        assert_eq!(wide.fixed_region(Frame::Velodyne), Some(fixed(&wide, Frame::Velodyne)));
    }

    #[test]
    fn an_automatic_ground_is_pc1s() {
        // A flat ground 0.55 m below the sensor, 3-25 m away.
        let pc1: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32 - 10.0, -0.55, 4.0 + (i / 20) as f32]).collect();
        let auto = RegionRules { ground_height: GroundHeight::Auto, ..Default::default() };
        let got = auto.region(Frame::Velodyne, &pc1).unwrap().ground_y.unwrap();
        assert!((got - threshold_for(-0.55)).abs() < 0.03, "{got}");
        assert_eq!(auto.region(Frame::Velodyne, &[]).unwrap_err(), NO_GROUND);
        assert_eq!(auto.fixed_region(Frame::Velodyne), None, "it needs a scan");
        // Nothing to find where the ground stays (keep_ground, network-frame input).
        let kept = RegionRules { keep_ground: true, ..auto };
        assert_eq!(kept.region(Frame::Velodyne, &[]).unwrap().ground_y, None);
        assert_eq!(auto.region(Frame::Net, &[]).unwrap().ground_y, None);
    }

    #[test]
    fn non_finite_rows_are_found_and_all_non_finite_is_refused() {
        assert_eq!(crate::io::finite_rows(&[[0.0; 3], [1.0; 3]]), None);
        assert_eq!(
            crate::io::finite_rows(&[[0.0; 3], [f32::NAN, 0.0, 0.0], [1.0, f32::INFINITY, 0.0], [2.0; 3]]),
            Some(vec![0, 3])
        );
        let err = prepared("PC1", &[[f32::NAN; 3]], Frame::Net).unwrap_err().to_string();
        assert_eq!(err, "PC1: all 1 points have non-finite (NaN or infinite) coordinates");
        assert_eq!(prepared("PC2", &[], Frame::Net).unwrap_err().to_string(), "PC2 has no points");
        let p = prepared("PC1", &[[1.0, 2.0, 3.0], [f32::NAN; 3]], Frame::Velodyne).unwrap();
        assert_eq!(p, Prepared { net: vec![[2.0, 3.0, 1.0]], rows: Some(vec![0]) });
    }

    #[test]
    fn solvers_by_cli_name() {
        assert_eq!(solver_by_name("plain").unwrap(), Solver::Plain);
        assert_eq!(solver_by_name("cauchy").unwrap(), Solver::cauchy_default());
        assert!(solver_by_name("icp").unwrap_err().to_string().contains("plain or cauchy"));
    }

    #[test]
    fn odometry_starts_at_the_identity() {
        let odo = ScanOdometry::new(OdometryOptions::default());
        assert!(odo.is_empty() && odo.poses().is_empty());
    }
}
