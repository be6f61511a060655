//! The static street furniture, laid out by lateral offset from the
//! centreline on both sides (SIMULATION.md's table). Every object is checked
//! against all road corridors (main road and cross streets), so nothing
//! stands in a junction or pokes into the road on the inside of a turn.

use glam::{DAffine3, DMat3, DVec2, DVec3};

use super::geom::{Material, Primitive, Shape};
use super::ground::Ground;
use super::models;
use super::random::Rng;
use super::road::{Road, S_MIN};

/// Pose on the road surface at (s, offset): x along the road turned by
/// `yaw`, z along the smoothed ground normal (or world up if `upright`),
/// origin `lift` metres above the ground.
pub fn road_pose(road: &Road, ground: &Ground, s: f64, offset: f64, yaw: f64, lift: f64, upright: bool) -> DAffine3 {
    let p = road.point(s, offset);
    let (_, t) = road.frame(s);
    let up = if upright { DVec3::Z } else { ground.smooth_normal(p.x, p.y, 1.5) };
    let (sy, cy) = yaw.sin_cos();
    let h = DVec3::new(t.x * cy - t.y * sy, t.x * sy + t.y * cy, 0.0);
    let forward = (h - up * h.dot(up)).normalize();
    let left = up.cross(forward);
    let origin = DVec3::new(p.x, p.y, ground.height(p.x, p.y)) + up * lift;
    DAffine3::from_mat3_translation(DMat3::from_cols(forward, left, up), origin)
}

/// True when every footprint point is at least `min_dist` from any road centreline.
fn clear(ground: &Ground, pose: &DAffine3, half_x: f64, half_y: f64, min_dist: f64) -> bool {
    let pts = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0), (0.0, -1.0), (0.0, 1.0), (0.0, 0.0)];
    pts.iter().all(|(a, b)| {
        let p = pose.transform_point3(DVec3::new(a * half_x, b * half_y, 0.0));
        ground.distance_to_road(p.x, p.y) >= min_dist
    })
}

fn cuboid(half: DVec3, pose: DAffine3, lift_centre: f64, material: Material, rho: f32) -> Primitive {
    let pose = pose * DAffine3::from_translation(DVec3::new(0.0, 0.0, lift_centre));
    Primitive::new(Shape::Cuboid { half }, pose, material, rho)
}

/// All static primitives along both sides of the main road.
pub fn street_furniture(road: &Road, ground: &Ground, rng: &mut Rng) -> Vec<Primitive> {
    let mut out = Vec::new();
    let s_end = road.s_max() - 5.0;
    for side in [1.0, -1.0] {
        parked_cars(road, ground, rng, side, s_end, &mut out);
        sidewalks(road, ground, side, s_end, &mut out);
        poles_and_trees(road, ground, rng, side, s_end, &mut out);
        walls(road, ground, rng, side, s_end, &mut out);
        buildings(road, ground, rng, side, s_end, &mut out);
    }
    out
}

fn parked_cars(road: &Road, ground: &Ground, rng: &mut Rng, side: f64, s_end: f64, out: &mut Vec<Primitive>) {
    let mut s = S_MIN + rng.range(0.0, 8.0);
    while s < s_end {
        s += rng.range(5.5, 12.0);
        if !rng.chance(0.5) {
            continue;
        }
        let offset = side * rng.range(4.4, 4.7);
        // Cars on the left side face the other way (right-hand traffic).
        let yaw = if side > 0.0 { std::f64::consts::PI } else { 0.0 } + rng.normal(0.05);
        let (parts, _) = models::car(rng);
        let pose = road_pose(road, ground, s, offset, yaw, 0.0, false);
        if clear(ground, &pose, 2.5, 1.0, 3.3) {
            out.extend(models::place(&parts, pose));
        }
    }
}

/// Curb + sidewalk: box segments from 5.5 to 8 m, top 0.12 m above the
/// ground, tilted with it. Segments are lengthened on curves so the outer
/// edge has no gaps.
fn sidewalks(road: &Road, ground: &Ground, side: f64, s_end: f64, out: &mut Vec<Primitive>) {
    let mut s = S_MIN;
    while s < s_end {
        let length = 2.0 * (1.0 + road.curvature(s + 1.0).abs() * 8.0) + 0.1;
        let pose = road_pose(road, ground, s + 1.0, side * 6.75, 0.0, 0.0, false);
        if clear(ground, &pose, length / 2.0, 1.25, 5.3) {
            out.push(cuboid(DVec3::new(length / 2.0, 1.25, 0.2), pose, -0.08, Material::Sidewalk, 0.25));
        }
        s += 2.0;
    }
}

fn poles_and_trees(road: &Road, ground: &Ground, rng: &mut Rng, side: f64, s_end: f64, out: &mut Vec<Primitive>) {
    let mut s = S_MIN + rng.range(0.0, 15.0);
    while s < s_end {
        let pose = road_pose(road, ground, s, side * 5.8, 0.0, 0.0, true);
        let radius = rng.range(0.08, 0.15);
        let height = rng.range(5.0, 9.0);
        if clear(ground, &pose, radius, radius, 5.5) {
            let p = pose * DAffine3::from_translation(DVec3::new(0.0, 0.0, height / 2.0 - 0.1));
            out.push(Primitive::new(Shape::Cylinder { radius, half_height: height / 2.0 }, p, Material::Pole, 0.3));
        }
        s += rng.range(15.0, 35.0);
    }
    let mut s = S_MIN + rng.range(0.0, 10.0);
    while s < s_end {
        s += rng.range(8.0, 20.0);
        if !rng.chance(0.6) {
            continue;
        }
        let pose = road_pose(road, ground, s, side * 7.3, 0.0, 0.0, true);
        let trunk_r = rng.range(0.12, 0.22);
        let trunk_h = rng.range(2.5, 4.0);
        let crown_r = rng.range(1.5, 3.0);
        let crown_v = crown_r * rng.range(0.7, 1.0);
        if !clear(ground, &pose, trunk_r, trunk_r, 6.9) {
            continue;
        }
        let trunk = pose * DAffine3::from_translation(DVec3::new(0.0, 0.0, trunk_h / 2.0 - 0.1));
        out.push(Primitive::new(Shape::Cylinder { radius: trunk_r, half_height: trunk_h / 2.0 }, trunk, Material::Trunk, 0.2));
        let crown = pose * DAffine3::from_translation(DVec3::new(0.0, 0.0, trunk_h + crown_v * 0.9));
        let radii = DVec3::new(crown_r, crown_r * rng.range(0.8, 1.0), crown_v);
        out.push(Primitive::new(Shape::Ellipsoid { radii }, crown, Material::Vegetation, 0.35));
    }
}

/// Low walls and fences at about 8.2 m, 0.25 m thick, now and then.
fn walls(road: &Road, ground: &Ground, rng: &mut Rng, side: f64, s_end: f64, out: &mut Vec<Primitive>) {
    let mut s = S_MIN + rng.range(0.0, 20.0);
    while s < s_end {
        s += rng.range(20.0, 60.0);
        if !rng.chance(0.35) {
            continue;
        }
        let length = rng.range(4.0, 15.0);
        let height = rng.range(1.2, 2.2);
        let pose = road_pose(road, ground, s + length / 2.0, side * 8.2, 0.0, 0.0, true);
        if clear(ground, &pose, length / 2.0, 0.125, 7.9) {
            out.push(cuboid(
                DVec3::new(length / 2.0, 0.125, height / 2.0 + 0.2),
                pose,
                height / 2.0 - 0.2,
                Material::Fence,
                0.25,
            ));
        }
        s += length;
    }
}

/// Rows of vertical boxes with gaps, 0-3 façade protrusions each and a
/// per-building reflectivity.
fn buildings(road: &Road, ground: &Ground, rng: &mut Rng, side: f64, s_end: f64, out: &mut Vec<Primitive>) {
    let mut s = S_MIN;
    while s < s_end {
        if rng.chance(0.2) {
            s += rng.range(5.0, 20.0);
            continue;
        }
        let mut length = rng.range(8.0, 35.0);
        let depth = rng.range(8.0, 20.0);
        let height = rng.range(5.0, 25.0);
        let setback = rng.range(8.5, 14.0);
        let rho = rng.range(0.15, 0.6) as f32;
        let n_protrusions = rng.below(4);
        // Shorter buildings fit the inside of curves; give up after two halvings.
        let mut placed = None;
        for _ in 0..3 {
            let mid = s + length / 2.0;
            let p2: DVec2 = road.point(mid, side * (setback + depth / 2.0));
            let yaw = road.heading(mid);
            let pose = DAffine3::from_mat3_translation(DMat3::from_rotation_z(yaw), DVec3::new(p2.x, p2.y, 0.0));
            if clear(ground, &pose, length / 2.0, depth / 2.0, 8.3) {
                placed = Some(pose);
                break;
            }
            length /= 2.0;
        }
        if let Some(flat) = placed {
            // Stand on the lowest ground under the footprint, sunk 0.3 m.
            let base = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0), (0.0, 0.0)]
                .iter()
                .map(|(a, b)| {
                    let p = flat.transform_point3(DVec3::new(a * length / 2.0, b * depth / 2.0, 0.0));
                    ground.height(p.x, p.y)
                })
                .fold(f64::INFINITY, f64::min)
                - 0.3;
            let pose = DAffine3::from_translation(DVec3::new(0.0, 0.0, base)) * flat;
            out.push(cuboid(DVec3::new(length / 2.0, depth / 2.0, height / 2.0), pose, height / 2.0, Material::Building, rho));
            for _ in 0..n_protrusions {
                let width = rng.range(2.0, 6.0).min(length - 1.0);
                let pdepth = rng.range(0.3, 1.2);
                let pheight = rng.range(3.0, height);
                if width < 1.0 {
                    continue;
                }
                let x = rng.range(-(length - width) / 2.0, (length - width) / 2.0);
                // The façade facing the road is at local y = -side * depth / 2.
                let y = -side * (depth / 2.0 + pdepth / 2.0);
                let ppose = pose * DAffine3::from_translation(DVec3::new(x, y, 0.0));
                if clear(ground, &ppose, width / 2.0, pdepth / 2.0, 7.3) {
                    out.push(cuboid(
                        DVec3::new(width / 2.0, pdepth / 2.0, pheight / 2.0),
                        ppose,
                        pheight / 2.0,
                        Material::Building,
                        rho,
                    ));
                }
            }
        }
        s += length + rng.range(0.0, 0.5);
    }
}
