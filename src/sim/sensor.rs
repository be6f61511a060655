//! HDL-64E-like spinning LiDAR: 64 beams in two blocks, `columns` azimuth
//! steps with a random phase per frame, per-laser elevation error fixed per
//! sequence, range noise, incidence/range dropouts, porous vegetation and a
//! reflectance model. Every ray's random draws are keyed by (seed, frame,
//! beam, column), so results do not depend on thread scheduling.

use glam::{DAffine3, DMat3, DVec3};
use rayon::prelude::*;

use super::geom::Material;
use super::random::{keyed, STREAM_CALIB, STREAM_FRAME, STREAM_RAY};
use super::world::Street;

/// Lasers (rings).
pub const BEAMS: usize = 64;
/// Returns closer than this are dropped (metres).
pub const MIN_RANGE: f64 = 1.0;
/// Returns beyond this are dropped (metres).
pub const MAX_RANGE: f64 = 120.0;
/// Standard deviation of the range noise (metres).
pub const RANGE_SIGMA: f64 = 0.02;
/// KITTI's known intrinsic elevation bias (degrees), applied with `kitti_bias`.
pub const KITTI_BIAS_DEG: f64 = 0.205;

/// Sensor model, fixed for a sequence.
#[derive(Clone, Debug)]
pub struct Hdl64 {
    /// Azimuth steps per revolution.
    pub columns: usize,
    /// Reported elevations (radians), ring 0 = top.
    pub elevation_nominal: [f64; BEAMS],
    /// Elevations rays are actually cast along: nominal + N(0, 0.03 deg).
    pub elevation_true: [f64; BEAMS],
    /// Report elevations with KITTI's bias ([`KITTI_BIAS_DEG`]) subtracted.
    pub kitti_bias: bool,
    /// Seed of the calibration and the per-frame, per-ray draws.
    pub seed: u64,
}

impl Hdl64 {
    /// The sensor for one sequence: nominal HDL-64E elevations, each laser's error drawn from `seed`.
    pub fn new(seed: u64, columns: usize, kitti_bias: bool) -> Self {
        let mut nominal = [0.0; BEAMS];
        for (i, e) in nominal.iter_mut().enumerate() {
            let deg = if i < 32 { 2.0 - i as f64 / 3.0 } else { -8.87 - (i - 32) as f64 * (24.8 - 8.87) / 31.0 };
            *e = deg.to_radians();
        }
        let mut rng = keyed(seed, STREAM_CALIB, 0, 0, 0);
        let mut truth = nominal;
        for e in truth.iter_mut() {
            *e += rng.normal(0.03f64.to_radians());
        }
        Self { columns, elevation_nominal: nominal, elevation_true: truth, kitti_bias, seed }
    }

    /// Random azimuth phase in [0, one column) for a frame.
    pub fn azimuth_phase(&self, frame: usize) -> f64 {
        keyed(self.seed, STREAM_FRAME, frame as u64, 0, 0).uniform() * self.column_step()
    }

    /// Azimuth between columns (radians).
    pub fn column_step(&self) -> f64 {
        std::f64::consts::TAU / self.columns as f64
    }

    /// Azimuth of a column: increasing from -180 degrees (behind the car).
    pub fn azimuth(&self, frame_phase: f64, column: usize) -> f64 {
        -std::f64::consts::PI + frame_phase + column as f64 * self.column_step()
    }

    fn reported_elevation(&self, beam: usize) -> f64 {
        let bias = if self.kitti_bias { KITTI_BIAS_DEG.to_radians() } else { 0.0 };
        self.elevation_nominal[beam] - bias
    }
}

/// Unit direction in the sensor frame (x forward, y left, z up).
pub fn beam_direction(elevation: f64, azimuth: f64) -> DVec3 {
    let (se, ce) = elevation.sin_cos();
    let (sa, ca) = azimuth.sin_cos();
    DVec3::new(ce * ca, ce * sa, se)
}

/// The surface a ray hit.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Range along the ray (metres).
    pub t: f64,
    /// Unit surface normal (world frame).
    pub normal: DVec3,
    /// The surface class.
    pub material: Material,
    /// Reflectivity in [0, 1].
    pub rho: f32,
    /// 0 = static, else moving-object id.
    pub label: u32,
}

/// One scan: rows in ring-major order (top laser first, azimuth increasing).
#[derive(Clone, Debug, Default)]
pub struct Scan {
    /// x, y, z (sensor frame), reflectance.
    pub points: Vec<[f32; 4]>,
    /// Laser of each point (0 = top).
    pub ring: Vec<u8>,
    /// 0 = static, else moving-object id.
    pub labels: Vec<u32>,
    /// SemanticKITTI class ids (moving: 252 car, 254 person).
    pub semantic: Vec<u16>,
}

/// Moving objects posed for one frame.
pub struct FrameMovers {
    items: Vec<(DAffine3, DMat3, DVec3, f64, usize)>,
    /// The frame's sensor origin, and per item its offset from the centre
    /// and |offset|^2 - r^2: every ray of a scan starts there, so the
    /// bounding-sphere test needs one dot product per mover.
    origin: DVec3,
    spheres: Vec<(DVec3, f64)>,
}

impl FrameMovers {
    /// The street's movers at `frame`'s time, seen from its sensor origin.
    pub fn new(street: &Street, frame: usize) -> Self {
        let items = street
            .movers
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let pose = m.poses[frame];
                (pose.inverse(), pose.matrix3, pose.translation, m.radius, i)
            })
            .collect::<Vec<_>>();
        let origin = street.lidar_poses[frame].translation;
        let spheres = items
            .iter()
            .map(|(_, _, centre, radius, _)| {
                let oc = origin - *centre;
                (oc, oc.length_squared() - radius * radius)
            })
            .collect();
        Self { items, origin, spheres }
    }
}

/// Nearest hit of a world ray in the street at one frame (ground, static
/// grid, then moving objects brute force), up to MAX_RANGE + 1 m.
pub fn cast_street(street: &Street, movers: &FrameMovers, o: DVec3, d: DVec3) -> Option<Hit> {
    let t_max = MAX_RANGE + 1.0;
    // Static scene first, only as far as the ray stays above the lowest
    // ground; then the ground, only up to the static hit: each bounds the
    // other's walk, and the nearer of the two is the same as before.
    let static_limit = street.ground.below_ground_t(o, d, t_max);
    let mut best: Option<Hit> = street.scene.cast(o, d, static_limit).map(|h| {
        let prim = &street.scene.prims[h.prim as usize];
        Hit { t: h.t, normal: h.normal, material: prim.material, rho: prim.rho, label: 0 }
    });
    let limit = best.map_or(t_max, |h| h.t);
    if let Some((t, normal)) = street.ground.cast(o, d, limit) {
        let (material, rho) = ground_material(street, o + d * t);
        best = Some(Hit { t, normal, material, rho, label: 0 });
    }
    let from_origin = o == movers.origin;
    for ((to_obj, rot, centre, radius, idx), &(oc0, c0)) in movers.items.iter().zip(&movers.spheres) {
        let limit = best.map_or(t_max, |h| h.t);
        // Bounding-sphere reject first: most rays miss every mover.
        let (oc, c) = if from_origin {
            (oc0, c0)
        } else {
            let oc = o - *centre;
            (oc, oc.length_squared() - radius * radius)
        };
        let b = oc.dot(d);
        if c > 0.0 && (b > 0.0 || b * b < c) || -b - (b * b - c).max(0.0).sqrt() > limit {
            continue;
        }
        let (ol, dl) = (to_obj.transform_point3(o), to_obj.transform_vector3(d));
        let mover = &street.movers[*idx];
        for part in &mover.parts {
            let limit = best.map_or(t_max, |h| h.t);
            if let Some((t, n)) = part.intersect(ol, dl, limit) {
                best = Some(Hit { t, normal: *rot * n, material: part.material, rho: part.rho, label: mover.id });
            }
        }
    }
    best
}

/// Lane markings and ground classes from the lateral offset of the nearest road.
fn ground_material(street: &Street, p: DVec3) -> (Material, f32) {
    match street.ground.road_coords(p.x, p.y) {
        Some(c) => {
            let off = c.offset.abs();
            if c.main && ((off < 0.08 && c.s.rem_euclid(6.0) < 3.0) || (off - 3.5).abs() < 0.08) {
                (Material::LaneMarking, 0.95)
            } else if off <= 5.5 || (!c.main && off <= 8.0) {
                (Material::Road, 0.12)
            } else if off <= 8.0 {
                (Material::Sidewalk, 0.25)
            } else {
                (Material::Terrain, 0.3)
            }
        }
        None => (Material::Terrain, 0.3),
    }
}

/// Turns a hit into a reported point, or None for a dropout / out of range.
/// The ray's own stream is keyed by (seed, frame, beam, column), so drawing
/// only what a ray needs keeps every other ray's draws unchanged.
fn measure(
    sensor: &Hdl64,
    frame: usize,
    beam: usize,
    column: usize,
    d_world: DVec3,
    hit: Option<Hit>,
) -> Option<(f64, f32, Hit)> {
    let hit = hit?;
    let mut rng = keyed(sensor.seed, STREAM_RAY, frame as u64, beam as u64, column as u64);
    let u_drop = rng.uniform();
    // Both Box-Muller outputs: one log and one sin/cos per ray, not two.
    let (g_range, g_refl) = rng.gaussian_pair();
    let mut r = hit.t + RANGE_SIGMA * g_range;
    if hit.material == Material::Vegetation {
        r += rng.exponential(0.3);
    }
    if r <= MIN_RANGE || r >= MAX_RANGE {
        return None;
    }
    let cos_inc = d_world.dot(hit.normal).abs();
    let p_drop = 0.01 + 0.6 * (1.0 - cos_inc / 0.08).max(0.0) + 0.5 * (r / MAX_RANGE).powi(4);
    if u_drop < p_drop {
        return None;
    }
    let refl = hit.rho as f64 * (0.25 + 0.75 * cos_inc) * (-r / 250.0).exp() + 0.02 * g_refl;
    Some((r, refl.clamp(0.0, 0.99) as f32, hit))
}

/// Casts one full scan of frame `frame` (rayon over beams).
pub fn scan_street(street: &Street, sensor: &Hdl64, frame: usize) -> Scan {
    let pose = street.lidar_poses[frame];
    let movers = FrameMovers::new(street, frame);
    let phase = sensor.azimuth_phase(frame);
    // One sin/cos per column and per beam instead of two per ray; the
    // products below are beam_direction's, term for term.
    let azimuths: Vec<(f64, f64)> = (0..sensor.columns).map(|col| sensor.azimuth(phase, col).sin_cos()).collect();
    let rings: Vec<Vec<([f32; 4], u32, u16)>> = (0..BEAMS)
        .into_par_iter()
        .map(|beam| {
            let mut out = Vec::with_capacity(sensor.columns);
            let (se_true, ce_true) = sensor.elevation_true[beam].sin_cos();
            let (se_rep, ce_rep) = sensor.reported_elevation(beam).sin_cos();
            for (col, &(sa, ca)) in azimuths.iter().enumerate() {
                let d = pose.transform_vector3(DVec3::new(ce_true * ca, ce_true * sa, se_true));
                let hit = cast_street(street, &movers, pose.translation, d);
                if let Some((r, refl, hit)) = measure(sensor, frame, beam, col, d, hit) {
                    let p = DVec3::new(ce_rep * ca, ce_rep * sa, se_rep) * r;
                    let semantic = match (hit.label, hit.material) {
                        (0, m) => m.semantic_id(),
                        (_, Material::Person) => 254,
                        _ => 252,
                    };
                    out.push(([p.x as f32, p.y as f32, p.z as f32, refl], hit.label, semantic));
                }
            }
            out
        })
        .collect();
    let n: usize = rings.iter().map(Vec::len).sum();
    let mut scan = Scan {
        points: Vec::with_capacity(n),
        ring: Vec::with_capacity(n),
        labels: Vec::with_capacity(n),
        semantic: Vec::with_capacity(n),
    };
    for (beam, ring) in rings.into_iter().enumerate() {
        for (p, l, s) in ring {
            scan.points.push(p);
            scan.ring.push(beam as u8);
            scan.labels.push(l);
            scan.semantic.push(s);
        }
    }
    scan
}
