//! Analytic ray-primitive intersection. Every primitive lives in its own
//! local frame (a rigid transform), so one slab test, one quadratic, ... serve
//! any pose. Rays are unit-length; rigid transforms keep them unit-length, so
//! local and world ray parameters t are the same distance in metres.

use glam::{DAffine3, DVec3};

/// Hits closer than this are ignored (self-intersection guard).
pub const T_EPS: f64 = 1e-6;

/// Surface classes, with SemanticKITTI ids for labelling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// Asphalt.
    Road,
    /// Painted lines (bright).
    LaneMarking,
    /// Raised kerbside pavement.
    Sidewalk,
    /// Grass and soil beside the street.
    Terrain,
    /// Facades.
    Building,
    /// Fences and walls.
    Fence,
    /// Poles, signs, lamp posts.
    Pole,
    /// Tree trunks.
    Trunk,
    /// Porous: hits get an extra exponential range offset.
    Vegetation,
    /// Parked and moving cars.
    Car,
    /// Pedestrians.
    Person,
    /// Flying-objects mode.
    Object,
}

impl Material {
    /// SemanticKITTI class id (moving classes get 252/254 at labelling time).
    pub fn semantic_id(self) -> u16 {
        match self {
            Material::Road => 40,
            Material::LaneMarking => 60,
            Material::Sidewalk => 48,
            Material::Terrain => 72,
            Material::Building => 50,
            Material::Fence => 51,
            Material::Pole => 80,
            Material::Trunk => 71,
            Material::Vegetation => 70,
            Material::Car => 10,
            Material::Person => 30,
            Material::Object => 99,
        }
    }
}

/// Shapes in their local frame.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    /// Axis-aligned box centred at the origin.
    Cuboid {
        /// Half the size along local x, y, z (metres).
        half: DVec3,
    },
    /// Cylinder along local z, centred at the origin, with caps.
    Cylinder {
        /// Radius (metres).
        radius: f64,
        /// Half the length along z (metres).
        half_height: f64,
    },
    /// Ellipsoid centred at the origin (a sphere when all radii agree).
    Ellipsoid {
        /// Semi-axes along local x, y, z (metres).
        radii: DVec3,
    },
    /// Torus around local z: ring radius `major`, tube radius `minor`.
    /// Intersected by sphere tracing its exact signed distance (not the quartic).
    Torus {
        /// Ring radius (metres).
        major: f64,
        /// Tube radius (metres).
        minor: f64,
    },
}

impl Shape {
    /// Half extents of the local bounding box.
    pub fn local_half_extents(&self) -> DVec3 {
        match *self {
            Shape::Cuboid { half } => half,
            Shape::Cylinder { radius, half_height } => DVec3::new(radius, radius, half_height),
            Shape::Ellipsoid { radii } => radii,
            Shape::Torus { major, minor } => DVec3::new(major + minor, major + minor, minor),
        }
    }

    /// Nearest hit in (T_EPS, t_max) of a local ray: (t, local normal, not normalised).
    pub fn intersect(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<(f64, DVec3)> {
        match *self {
            Shape::Cuboid { half } => ray_box(o, d, half, t_max),
            Shape::Cylinder { radius, half_height } => ray_cylinder(o, d, radius, half_height, t_max),
            Shape::Ellipsoid { radii } => ray_ellipsoid(o, d, radii, t_max),
            Shape::Torus { major, minor } => ray_torus(o, d, major, minor, t_max),
        }
    }
}

/// A shape placed in a parent frame (world, or a moving object's frame).
#[derive(Clone, Debug)]
pub struct Primitive {
    /// The shape in its local frame.
    pub shape: Shape,
    /// parent -> local.
    pub to_local: DAffine3,
    /// Surface class (label and reflectivity model).
    pub material: Material,
    /// Material reflectivity in [0, 1].
    pub rho: f32,
}

impl Primitive {
    /// `pose` maps local coordinates to the parent frame (must be rigid).
    pub fn new(shape: Shape, pose: DAffine3, material: Material, rho: f32) -> Self {
        Self { shape, to_local: pose.inverse(), material, rho }
    }

    /// The pose (local -> parent).
    pub fn pose(&self) -> DAffine3 {
        self.to_local.inverse()
    }

    /// Axis-aligned bounding box in the parent frame: (min, max).
    pub fn aabb(&self) -> (DVec3, DVec3) {
        let pose = self.pose();
        let e = self.shape.local_half_extents();
        let m = pose.matrix3;
        let half = m.x_axis.abs() * e.x + m.y_axis.abs() * e.y + m.z_axis.abs() * e.z;
        (pose.translation - half, pose.translation + half)
    }

    /// Nearest hit of a parent-frame ray: (t, unit normal in the parent frame).
    #[inline]
    pub fn intersect(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<(f64, DVec3)> {
        let ol = self.to_local.transform_point3(o);
        let dl = self.to_local.transform_vector3(d);
        let (t, nl) = self.shape.intersect(ol, dl, t_max)?;
        // The inverse of a rotation is its transpose.
        let n = self.to_local.matrix3.transpose() * nl;
        Some((t, n.normalize()))
    }
}

/// Slab test: entry hit only (rays starting inside a box report nothing).
fn ray_box(o: DVec3, d: DVec3, half: DVec3, t_max: f64) -> Option<(f64, DVec3)> {
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = t_max;
    let mut axis = 0;
    for i in 0..3 {
        let (oi, di, hi) = (o[i], d[i], half[i]);
        if di.abs() < 1e-15 {
            if oi.abs() > hi {
                return None;
            }
            continue;
        }
        let inv = 1.0 / di;
        let (mut t0, mut t1) = ((-hi - oi) * inv, (hi - oi) * inv);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        if t0 > t_near {
            t_near = t0;
            axis = i;
        }
        t_far = t_far.min(t1);
        if t_near > t_far {
            return None;
        }
    }
    if t_near <= T_EPS || t_near >= t_max {
        return None;
    }
    let mut n = DVec3::ZERO;
    n[axis] = -d[axis].signum();
    Some((t_near, n))
}

fn ray_cylinder(o: DVec3, d: DVec3, r: f64, hh: f64, t_max: f64) -> Option<(f64, DVec3)> {
    let mut best: Option<(f64, DVec3)> = None;
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-15 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if t > T_EPS && t < t_max {
                let z = o.z + t * d.z;
                if z.abs() <= hh {
                    let p = o + d * t;
                    best = Some((t, DVec3::new(p.x, p.y, 0.0)));
                }
            }
        }
    }
    if d.z.abs() > 1e-15 {
        for cap in [-hh, hh] {
            let t = (cap - o.z) / d.z;
            let limit = best.map_or(t_max, |b| b.0);
            if t > T_EPS && t < limit {
                let (x, y) = (o.x + t * d.x, o.y + t * d.y);
                if x * x + y * y <= r * r {
                    best = Some((t, DVec3::new(0.0, 0.0, cap.signum())));
                }
            }
        }
    }
    best
}

fn ray_ellipsoid(o: DVec3, d: DVec3, radii: DVec3, t_max: f64) -> Option<(f64, DVec3)> {
    let os = o / radii;
    let ds = d / radii;
    let a = ds.length_squared();
    let b = os.dot(ds);
    let c = os.length_squared() - 1.0;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    if t <= T_EPS || t >= t_max {
        return None;
    }
    let p = o + d * t;
    Some((t, p / (radii * radii)))
}

fn torus_sdf(p: DVec3, major: f64, minor: f64) -> f64 {
    let q = (p.x * p.x + p.y * p.y).sqrt() - major;
    (q * q + p.z * p.z).sqrt() - minor
}

/// Sphere tracing inside the torus's bounding box: the SDF is exact, so each
/// step is safe; 1e-6 m tolerance is far below the sensor noise.
fn ray_torus(o: DVec3, d: DVec3, major: f64, minor: f64, t_max: f64) -> Option<(f64, DVec3)> {
    let half = DVec3::new(major + minor, major + minor, minor);
    // Entry/exit of the bounding box (o may be outside only).
    let mut t0 = 0.0f64;
    let mut t1 = t_max;
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            if o[i].abs() > half[i] {
                return None;
            }
            continue;
        }
        let (mut a, mut b) = ((-half[i] - o[i]) / d[i], (half[i] - o[i]) / d[i]);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 {
            return None;
        }
    }
    let mut t = t0;
    for _ in 0..256 {
        let p = o + d * t;
        let dist = torus_sdf(p, major, minor);
        if dist < 1e-6 {
            if t <= T_EPS {
                return None;
            }
            let rho = (p.x * p.x + p.y * p.y).sqrt().max(1e-12);
            let centre = DVec3::new(p.x / rho * major, p.y / rho * major, 0.0);
            return Some((t, p - centre));
        }
        t += dist;
        if t > t1 {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn box_hit_and_normal() {
        let p = Primitive::new(
            Shape::Cuboid { half: DVec3::new(1.0, 2.0, 3.0) },
            DAffine3::from_translation(DVec3::new(10.0, 0.0, 0.0)),
            Material::Building,
            0.3,
        );
        let (t, n) = p.intersect(DVec3::ZERO, DVec3::X, 100.0).unwrap();
        assert!(close(t, 9.0));
        assert!(close(n.x, -1.0));
        assert!(p.intersect(DVec3::ZERO, -DVec3::X, 100.0).is_none());
        assert!(p.intersect(DVec3::ZERO, DVec3::X, 8.0).is_none());
    }

    #[test]
    fn rotated_box_matches_geometry() {
        // A unit cube rotated 45 degrees about z: its corner points at the ray.
        let pose =
            DAffine3::from_mat3_translation(DMat3::from_rotation_z(std::f64::consts::FRAC_PI_4), DVec3::new(5.0, 0.0, 0.0));
        let p = Primitive::new(Shape::Cuboid { half: DVec3::splat(0.5) }, pose, Material::Car, 0.5);
        let (t, _) = p.intersect(DVec3::ZERO, DVec3::X, 100.0).unwrap();
        assert!(close(t, 5.0 - 0.5 * 2f64.sqrt()));
    }

    #[test]
    fn cylinder_side_and_cap() {
        let p = Primitive::new(
            Shape::Cylinder { radius: 0.5, half_height: 1.0 },
            DAffine3::from_translation(DVec3::new(3.0, 0.0, 0.0)),
            Material::Pole,
            0.3,
        );
        let (t, n) = p.intersect(DVec3::ZERO, DVec3::X, 100.0).unwrap();
        assert!(close(t, 2.5) && close(n.x, -1.0));
        let (t, n) = p.intersect(DVec3::new(3.0, 0.0, 5.0), -DVec3::Z, 100.0).unwrap();
        assert!(close(t, 4.0) && close(n.z, 1.0));
        assert!(p.intersect(DVec3::new(0.0, 0.0, 1.5), DVec3::X, 100.0).is_none());
    }

    #[test]
    fn ellipsoid_and_torus() {
        let e = Primitive::new(
            Shape::Ellipsoid { radii: DVec3::new(2.0, 1.0, 1.0) },
            DAffine3::from_translation(DVec3::new(0.0, 0.0, 10.0)),
            Material::Vegetation,
            0.3,
        );
        let (t, n) = e.intersect(DVec3::ZERO, DVec3::Z, 100.0).unwrap();
        assert!(close(t, 9.0) && close(n.z, -1.0));
        let torus = Primitive::new(
            Shape::Torus { major: 2.0, minor: 0.5 },
            DAffine3::from_translation(DVec3::new(0.0, 0.0, 10.0)),
            Material::Object,
            0.3,
        );
        // Down the axis: through the hole.
        assert!(torus.intersect(DVec3::ZERO, DVec3::Z, 100.0).is_none());
        // Straight down onto the tube at x = 2: top of the tube at z = 10.5.
        let (t, n) = torus.intersect(DVec3::new(2.0, 0.0, 20.0), -DVec3::Z, 100.0).unwrap();
        assert!((t - 9.5).abs() < 1e-5 && (n.z - 1.0).abs() < 1e-4);
        // Along x at z = 10: outer rim at x = -2.5.
        let (t, _) = torus.intersect(DVec3::new(-10.0, 0.0, 10.0), DVec3::X, 100.0).unwrap();
        assert!((t - 7.5).abs() < 1e-5);
    }

    #[test]
    fn aabb_of_rotated_cylinder() {
        let pose = DAffine3::from_mat3_translation(DMat3::from_rotation_x(std::f64::consts::FRAC_PI_2), DVec3::ZERO);
        let p = Primitive::new(Shape::Cylinder { radius: 0.3, half_height: 0.1 }, pose, Material::Car, 0.1);
        let (lo, hi) = p.aabb();
        assert!(close(hi.x, 0.3) && close(hi.y, 0.1) && close(hi.z, 0.3) && close(lo.z, -0.3));
    }
}
