//! Flying-objects pairs in the spirit of FlyingThings3D: random boxes,
//! spheres, cylinders, ellipsoids and tori under random rigid motions plus a
//! camera motion, seen by a pinhole depth camera. Points are in the network
//! frame (x left, y up, z forward) with depth below `max_depth`.

use glam::{DAffine3, DMat3, DQuat, DVec3};
use rayon::prelude::*;

use super::geom::{Material, Primitive, Shape};
use super::random::{keyed, Rng, STREAM_FLYING};

/// Flying-objects settings.
#[derive(Clone, Debug)]
pub struct FlyingConfig {
    /// Seed of the objects, motions and ray jitter.
    pub seed: u64,
    /// Image grid the rays come from (one ray per pixel, jittered).
    pub width: usize,
    /// Rows of the image grid.
    pub height: usize,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Points at or beyond this depth are dropped (HPLFlowNet uses 35 m).
    pub max_depth: f64,
}

impl Default for FlyingConfig {
    fn default() -> Self {
        Self { seed: 0, width: 320, height: 180, hfov_deg: 60.0, max_depth: 35.0 }
    }
}

/// One pair: rows of pc1 and their flow (pc2 = pc1 + flow).
pub struct FlyingPair {
    /// PC1 (network frame, metres).
    pub pc1: Vec<[f32; 3]>,
    /// Scene flow of each PC1 point (metres).
    pub flow: Vec<[f32; 3]>,
    /// Index of the object each point lies on.
    pub object: Vec<u32>,
}

struct Body {
    prim: Primitive,
    centre: DVec3,
    radius: f64,
    /// World motion between the two frames.
    motion: DAffine3,
}

fn random_rotation(rng: &mut Rng) -> DMat3 {
    // Shoemake's uniform random quaternion.
    let (u1, u2, u3) = (rng.uniform(), rng.uniform(), rng.uniform());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let t = std::f64::consts::TAU;
    DMat3::from_quat(DQuat::from_xyzw(a * (t * u2).sin(), a * (t * u2).cos(), b * (t * u3).sin(), b * (t * u3).cos()))
}

fn small_rotation(rng: &mut Rng, sigma: f64) -> DMat3 {
    let axis = DVec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).normalize_or(DVec3::Y);
    DMat3::from_axis_angle(axis, rng.normal(sigma))
}

fn random_shape(rng: &mut Rng, size: f64) -> Shape {
    let r = |rng: &mut Rng| size * rng.range(0.4, 1.0);
    match rng.below(5) {
        0 => Shape::Cuboid { half: DVec3::new(r(rng), r(rng), r(rng)) },
        1 => Shape::Ellipsoid { radii: DVec3::splat(r(rng)) },
        2 => Shape::Cylinder { radius: r(rng) * 0.6, half_height: r(rng) },
        3 => Shape::Ellipsoid { radii: DVec3::new(r(rng), r(rng), r(rng)) },
        _ => {
            let major = r(rng);
            Shape::Torus { major, minor: major * rng.range(0.2, 0.45) }
        }
    }
}

fn body(rng: &mut Rng, shape: Shape, centre: DVec3, motion_scale: f64) -> Body {
    let pose = DAffine3::from_mat3_translation(random_rotation(rng), centre);
    let prim = Primitive::new(shape, pose, Material::Object, rng.range(0.2, 0.8) as f32);
    let radius = shape.local_half_extents().length();
    let rot = small_rotation(rng, 0.08 * motion_scale);
    let shift = DVec3::new(rng.normal(0.3), rng.normal(0.3), rng.normal(0.3)) * motion_scale;
    // Rotate about the object's own centre, then translate.
    let motion = DAffine3::from_translation(centre + shift) * DAffine3::from_mat3(rot) * DAffine3::from_translation(-centre);
    Body { prim, centre, radius, motion }
}

/// Generates pair `index` (deterministic in (seed, index)).
pub fn flying_pair(cfg: &FlyingConfig, index: usize) -> FlyingPair {
    let mut rng = keyed(cfg.seed, STREAM_FLYING, index as u64, 0, 0);
    let tan_half = (cfg.hfov_deg.to_radians() / 2.0).tan();
    let aspect = cfg.height as f64 / cfg.width as f64;
    let mut bodies = Vec::new();
    for _ in 0..(12 + rng.below(14)) {
        let z = rng.range(4.0, 32.0);
        let c = DVec3::new(rng.range(-1.0, 1.0) * z * tan_half, rng.range(-1.0, 1.0) * z * tan_half * aspect, z);
        let size = rng.range(0.4, 2.5);
        let shape = random_shape(&mut rng, size);
        bodies.push(body(&mut rng, shape, c, 1.0));
    }
    // Large background slabs fill the view, as FlyingThings3D's backdrops do.
    for _ in 0..(4 + rng.below(5)) {
        let c = DVec3::new(rng.range(-25.0, 25.0), rng.range(-15.0, 15.0), rng.range(30.0, 45.0));
        let half = DVec3::new(rng.range(3.0, 10.0), rng.range(3.0, 10.0), rng.range(1.0, 4.0));
        bodies.push(body(&mut rng, Shape::Cuboid { half }, c, 0.5));
    }
    let cam2 = DAffine3::from_mat3_translation(
        small_rotation(&mut rng, 0.03),
        DVec3::new(rng.normal(0.1), rng.normal(0.05), rng.range(0.0, 0.6)),
    );
    let cam2_inv = cam2.inverse();
    let jitter_seed = rng.next_u64();
    let focal = cfg.width as f64 / 2.0 / tan_half;
    // Per image row: (PC1 point, its flow, object id) of every pixel hit.
    type Hit = ([f32; 3], [f32; 3], u32);
    let rows: Vec<Vec<Hit>> = (0..cfg.height)
        .into_par_iter()
        .map(|j| {
            let mut jr = keyed(jitter_seed, STREAM_FLYING, j as u64, 1, 0);
            let mut out = Vec::new();
            for i in 0..cfg.width {
                let u = (i as f64 + jr.uniform() - cfg.width as f64 / 2.0) / focal;
                let v = (j as f64 + jr.uniform() - cfg.height as f64 / 2.0) / focal;
                let d = DVec3::new(-u, -v, 1.0).normalize();
                let mut best: Option<(f64, usize)> = None;
                for (k, b) in bodies.iter().enumerate() {
                    let limit = best.map_or(f64::INFINITY, |h| h.0);
                    let along = b.centre.dot(d);
                    if along + b.radius < 0.0 || (b.centre - d * along).length_squared() > b.radius * b.radius {
                        continue;
                    }
                    if let Some((t, _)) = b.prim.intersect(DVec3::ZERO, d, limit) {
                        best = Some((t, k));
                    }
                }
                if let Some((t, k)) = best {
                    let p = d * t;
                    if p.z < cfg.max_depth {
                        let p32 = [p.x as f32, p.y as f32, p.z as f32];
                        let q = DVec3::new(p32[0] as f64, p32[1] as f64, p32[2] as f64);
                        let f = cam2_inv.transform_point3(bodies[k].motion.transform_point3(q)) - q;
                        out.push((p32, [f.x as f32, f.y as f32, f.z as f32], k as u32));
                    }
                }
            }
            out
        })
        .collect();
    let mut pair = FlyingPair { pc1: Vec::new(), flow: Vec::new(), object: Vec::new() };
    for (p, f, k) in rows.into_iter().flatten() {
        pair.pc1.push(p);
        pair.flow.push(f);
        pair.object.push(k);
    }
    pair
}
