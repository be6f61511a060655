//! A whole street sequence: road, ground, static scene, moving objects and
//! the ego trajectory, plus ground-truth scene flow.

use glam::{DAffine3, DMat3, DVec2, DVec3};
use std::f64::consts::{PI, TAU};

use super::geom::Primitive;
use super::grid::StaticScene;
use super::ground::{Ground, HeightField};
use super::models;
use super::random::{keyed, Rng, STREAM_WORLD};
use super::road::{ego_arc_lengths, Road};
use super::statics::{road_pose, street_furniture};

/// Height of the sensor above the body origin (on the ground).
pub const SENSOR_HEIGHT: f64 = 1.73;
/// Ego lane: right lane.
pub const EGO_OFFSET: f64 = -1.75;

/// What to generate.
#[derive(Clone, Debug)]
pub struct StreetConfig {
    /// Scans (10 Hz).
    pub frames: usize,
    /// Seed of the world and the drive.
    pub seed: u64,
    /// Cars driving on the road.
    pub moving_cars: usize,
    /// People walking.
    pub pedestrians: usize,
}

/// Kinds of moving objects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MoverKind {
    /// A car in the other lane, driving towards the ego car.
    OncomingCar,
    /// A car ahead in the ego lane.
    LeadingCar,
    /// A car behind in the ego lane.
    TrailingCar,
    /// A person walking on the sidewalk or crossing.
    Pedestrian,
}

/// A rigid moving object: parts in its own frame and its world pose per frame.
pub struct MovingObject {
    /// Label id in the output (1, 2, ...; 0 is static).
    pub id: u32,
    /// What it is and how it moves.
    pub kind: MoverKind,
    /// Its shapes, in the object frame.
    pub parts: Vec<Primitive>,
    /// Bounding-sphere radius about the object origin.
    pub radius: f64,
    /// world_from_object for frames 0..=frames.
    pub poses: Vec<DAffine3>,
}

/// A generated street sequence.
pub struct Street {
    /// The main road and its cross streets.
    pub road: Road,
    /// The terrain, flattened under the roads.
    pub ground: Ground,
    /// Buildings, poles, trees, parked cars, ...
    pub scene: StaticScene,
    /// Cars and pedestrians with their poses.
    pub movers: Vec<MovingObject>,
    /// world_from_lidar for frames 0..=frames (one extra, for the last scan's flow).
    pub lidar_poses: Vec<DAffine3>,
    /// Ego arc length per frame (0..=frames).
    pub ego_s: Vec<f64>,
}

impl Street {
    /// Generates the whole sequence from the config's seed.
    pub fn generate(cfg: &StreetConfig) -> Self {
        let mut rng = keyed(cfg.seed, STREAM_WORLD, 0, 0, 0);
        let frames = cfg.frames;
        let (turns, phases) = Road::plan(&mut rng, frames as f64 * 1.3 + 700.0);
        let ego_s = ego_arc_lengths(&turns, frames, &mut rng);
        let tracks = mover_tracks(cfg, &ego_s, &turns, &mut rng);
        let s_needed = tracks.iter().flat_map(|t| t.s.iter().copied()).chain(ego_s.iter().copied()).fold(0.0, f64::max);
        let road = Road::build(turns, phases, s_needed + 140.0);
        let field = HeightField::random(&mut rng);
        let (lo, hi) = ground_bounds(&road, &ego_s);
        let ground = Ground::build(&road, &field, lo, hi);
        let prims = street_furniture(&road, &ground, &mut rng);
        let scene = StaticScene::new(prims, 5.0);

        let movers = tracks
            .into_iter()
            .enumerate()
            .map(|(i, t)| {
                let (parts, radius) = match t.kind {
                    MoverKind::Pedestrian => models::pedestrian(&mut rng),
                    _ => models::car(&mut rng),
                };
                let upright = t.kind == MoverKind::Pedestrian;
                let lift = if upright { 0.12 } else { 0.0 };
                let poses = t.s.iter().map(|&s| road_pose(&road, &ground, s, t.offset, t.yaw, lift, upright)).collect();
                MovingObject { id: i as u32 + 1, kind: t.kind, parts, radius, poses }
            })
            .collect();

        let lidar_poses = ego_poses(&road, &ground, &ego_s, &mut rng);
        Self { road, ground, scene, movers, lidar_poses, ego_s }
    }

    /// Number of scans.
    pub fn frames(&self) -> usize {
        self.lidar_poses.len() - 1
    }

    /// Pose increment of the physical point under label `label` from frame k
    /// to k+1, in world coordinates: identity for static, O(k+1) O(k)^-1 for
    /// a moving object.
    pub fn world_motion(&self, label: u32, k: usize) -> DAffine3 {
        if label == 0 {
            return DAffine3::IDENTITY;
        }
        let m = &self.movers[label as usize - 1];
        m.poses[k + 1] * m.poses[k].inverse()
    }

    /// Ground-truth flow k -> k+1 for the reported points of scan k:
    /// f = T_{k+1}^-1 M T_k p - p with M the label's world motion.
    pub fn scene_flow(&self, k: usize, points: &[[f32; 4]], labels: &[u32]) -> Vec<[f32; 3]> {
        let t_next_inv = self.lidar_poses[k + 1].inverse();
        let mut cache: Vec<Option<DAffine3>> = vec![None; self.movers.len() + 1];
        points
            .iter()
            .zip(labels)
            .map(|(p, &l)| {
                let m = *cache[l as usize].get_or_insert_with(|| t_next_inv * self.world_motion(l, k) * self.lidar_poses[k]);
                let q = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                let f = m.transform_point3(q) - q;
                [f.x as f32, f.y as f32, f.z as f32]
            })
            .collect()
    }
}

struct Track {
    kind: MoverKind,
    offset: f64,
    yaw: f64,
    s: Vec<f64>,
}

/// Arc lengths of every moving object. Same-lane cars move with the ego's own
/// increments scaled by a factor > 1 (ahead) or < 1 (behind), so none ever
/// reaches the ego car.
fn mover_tracks(cfg: &StreetConfig, ego_s: &[f64], turns: &[super::road::Turn], rng: &mut Rng) -> Vec<Track> {
    let n = ego_s.len();
    let mut tracks = Vec::new();
    let kinds = [MoverKind::OncomingCar, MoverKind::LeadingCar, MoverKind::OncomingCar, MoverKind::TrailingCar];
    for i in 0..cfg.moving_cars {
        let kind = kinds[i % kinds.len()];
        let mut s = Vec::with_capacity(n);
        match kind {
            MoverKind::OncomingCar => {
                let v = rng.range(0.6, 1.4);
                let meet = rng.range(0.0, (n - 1) as f64);
                let mut x = ego_s[meet as usize] + v * meet + rng.range(0.0, 10.0);
                for _ in 0..n {
                    s.push(x);
                    x -= v * super::road::slowdown(turns, x);
                }
                tracks.push(Track { kind, offset: -EGO_OFFSET, yaw: PI, s });
            }
            MoverKind::LeadingCar | MoverKind::TrailingCar => {
                let (gap, factor) = if kind == MoverKind::LeadingCar {
                    (rng.range(12.0, 50.0), rng.range(1.25, 1.6))
                } else {
                    (-rng.range(12.0, 40.0), rng.range(0.4, 0.8))
                };
                let mut x = ego_s[0] + gap;
                for k in 0..n {
                    s.push(x);
                    if k + 1 < n {
                        x += factor * (ego_s[k + 1] - ego_s[k]);
                    }
                }
                tracks.push(Track { kind, offset: EGO_OFFSET, yaw: 0.0, s });
            }
            MoverKind::Pedestrian => unreachable!(),
        }
    }
    let (s_lo, s_hi) = (ego_s[0] - 30.0, ego_s[n - 1] + 60.0);
    for _ in 0..cfg.pedestrians {
        let side = rng.sign();
        let offset = side * rng.range(6.35, 6.65);
        let dir = rng.sign();
        let v = rng.range(0.1, 0.16);
        let s0 = rng.range(s_lo, s_hi);
        let s = (0..n).map(|k| s0 + dir * v * k as f64).collect();
        let yaw = if dir > 0.0 { 0.0 } else { PI };
        tracks.push(Track { kind: MoverKind::Pedestrian, offset, yaw, s });
    }
    tracks
}

/// Raster extent: every sensor position +-125 m and the road +-25 m.
fn ground_bounds(road: &Road, ego_s: &[f64]) -> (DVec2, DVec2) {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for &s in ego_s.iter().step_by(5).chain(ego_s.last()) {
        let p = road.point(s, EGO_OFFSET);
        lo = lo.min(p - 125.0);
        hi = hi.max(p + 125.0);
    }
    let mut s = super::road::S_MIN;
    while s <= road.s_max() {
        let p = road.point(s, 0.0);
        lo = lo.min(p - 25.0);
        hi = hi.max(p + 25.0);
        s += 5.0;
    }
    for cs in &road.cross_streets {
        for p in [cs.start, cs.start + cs.dir * cs.length] {
            lo = lo.min(p - 25.0);
            hi = hi.max(p + 25.0);
        }
    }
    (lo, hi)
}

/// Sensor poses: body on the road (yaw from the tangent, pitch and roll from
/// the ground normal) plus suspension oscillations of 0.25 and 0.15 degrees
/// that fade out at standstill; sensor 1.73 m along the body's z axis.
fn ego_poses(road: &Road, ground: &Ground, ego_s: &[f64], rng: &mut Rng) -> Vec<DAffine3> {
    let (p1, p2) = (rng.range(8.0, 14.0), rng.range(5.0, 9.0));
    let (ph1, ph2) = (rng.range(0.0, TAU), rng.range(0.0, TAU));
    let n = ego_s.len();
    (0..n)
        .map(|k| {
            let body = road_pose(road, ground, ego_s[k], EGO_OFFSET, 0.0, 0.0, false);
            let speed = ego_s[(k + 1).min(n - 1)] - ego_s[k.saturating_sub(1)];
            let fade = (speed / 1.0).clamp(0.0, 1.0);
            let pitch = 0.25f64.to_radians() * (TAU * k as f64 / p1 + ph1).sin() * fade;
            let roll = 0.15f64.to_radians() * (TAU * k as f64 / p2 + ph2).sin() * fade;
            let rot = body.matrix3 * DMat3::from_rotation_y(pitch) * DMat3::from_rotation_x(roll);
            let origin = body.translation + body.matrix3.z_axis * SENSOR_HEIGHT;
            DAffine3::from_mat3_translation(rot, origin)
        })
        .collect()
}
