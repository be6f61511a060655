//! Object models as primitive lists in the object frame (x forward, y left,
//! z up, origin on the ground under the object's centre).

use glam::{DAffine3, DMat3, DVec3};
use std::f64::consts::FRAC_PI_2;

use super::geom::{Material, Primitive, Shape};
use super::random::Rng;

/// A car: body box (z 0.3..1.0, so ground shows underneath), cabin box and
/// four wheel cylinders. Returns the parts and the bounding radius.
pub fn car(rng: &mut Rng) -> (Vec<Primitive>, f64) {
    let length = rng.range(4.0, 4.8);
    let width = rng.range(1.7, 1.9);
    let body_top = rng.range(0.95, 1.05);
    let rho = rng.range(0.3, 0.6) as f32;
    let mut parts = vec![
        Primitive::new(
            Shape::Cuboid { half: DVec3::new(length / 2.0, width / 2.0, (body_top - 0.3) / 2.0) },
            DAffine3::from_translation(DVec3::new(0.0, 0.0, (body_top + 0.3) / 2.0)),
            Material::Car,
            rho,
        ),
        Primitive::new(
            Shape::Cuboid { half: DVec3::new(0.275 * length, width / 2.0 - 0.05, 0.25) },
            DAffine3::from_translation(DVec3::new(-0.1 * length, 0.0, body_top + 0.25)),
            Material::Car,
            0.2,
        ),
    ];
    let wheel_radius = 0.33;
    // Wheel axis = object y: rotate the cylinder's local z onto y.
    let axle = DMat3::from_rotation_x(FRAC_PI_2);
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let c = DVec3::new(sx * (length / 2.0 - 0.75), sy * (width / 2.0 - 0.12), wheel_radius);
        parts.push(Primitive::new(
            Shape::Cylinder { radius: wheel_radius, half_height: 0.11 },
            DAffine3::from_mat3_translation(axle, c),
            Material::Car,
            0.05,
        ));
    }
    let radius = DVec3::new(length / 2.0, width / 2.0, body_top + 0.5).length();
    (parts, radius)
}

/// A pedestrian: two legs, torso, two arms (boxes) and a head (sphere),
/// scaled to a height of 1.55-1.95 m.
pub fn pedestrian(rng: &mut Rng) -> (Vec<Primitive>, f64) {
    let scale = rng.range(1.55, 1.95) / 1.75;
    let rho = rng.range(0.2, 0.5) as f32;
    let b = |half: DVec3, c: DVec3| {
        Primitive::new(Shape::Cuboid { half: half * scale }, DAffine3::from_translation(c * scale), Material::Person, rho)
    };
    let parts = vec![
        b(DVec3::new(0.08, 0.07, 0.42), DVec3::new(0.0, 0.1, 0.42)),
        b(DVec3::new(0.08, 0.07, 0.42), DVec3::new(0.0, -0.1, 0.42)),
        b(DVec3::new(0.12, 0.21, 0.3), DVec3::new(0.0, 0.0, 1.14)),
        b(DVec3::new(0.05, 0.05, 0.3), DVec3::new(0.0, 0.26, 1.12)),
        b(DVec3::new(0.05, 0.05, 0.3), DVec3::new(0.0, -0.26, 1.12)),
        Primitive::new(
            Shape::Ellipsoid { radii: DVec3::splat(0.11 * scale) },
            DAffine3::from_translation(DVec3::new(0.0, 0.0, 1.6) * scale),
            Material::Person,
            rho,
        ),
    ];
    (parts, 1.8 * scale)
}

/// Places object-frame parts into the world with `pose`.
pub fn place(parts: &[Primitive], pose: DAffine3) -> impl Iterator<Item = Primitive> + '_ {
    parts.iter().map(move |p| Primitive { to_local: p.to_local * pose.inverse(), ..p.clone() })
}
