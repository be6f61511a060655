//! Rigid transforms (rotation + translation) in f64.

use nalgebra::{Matrix3, Matrix4, Vector3};

/// A rigid transform `x ↦ R x + t` (R a proper rotation), in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    /// Row-major rotation matrix.
    pub rotation: [[f64; 3]; 3],
    /// Translation (metres).
    pub translation: [f64; 3],
}

impl Default for Rigid {
    fn default() -> Self {
        Self::identity()
    }
}

impl Rigid {
    /// No motion.
    pub fn identity() -> Self {
        Self { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation: [0.0; 3] }
    }

    /// From a row-major rotation (taken as given: not checked or re-orthogonalised) and a translation.
    pub fn new(rotation: [[f64; 3]; 3], translation: [f64; 3]) -> Self {
        Self { rotation, translation }
    }

    /// Rotation about the z axis by `angle` radians (counter-clockwise seen from +z).
    pub fn rot_z(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self::new([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], [0.0; 3])
    }

    /// Rotation about the y axis by `angle` radians.
    pub fn rot_y(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self::new([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], [0.0; 3])
    }

    /// Pure translation.
    pub fn translation(t: [f64; 3]) -> Self {
        Self { translation: t, ..Self::identity() }
    }

    /// Homogeneous 4×4 matrix, row-major.
    pub fn to_matrix(&self) -> [[f64; 4]; 4] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// From a homogeneous 4×4 row-major matrix; the last row is ignored (assumed 0 0 0 1).
    pub fn from_matrix(m: &[[f64; 4]; 4]) -> Self {
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = m[i][j];
            }
        }
        Self::new(r, [m[0][3], m[1][3], m[2][3]])
    }

    /// From a KITTI pose row: 12 numbers, the row-major top 3×4 block.
    pub fn from_kitti_row(row: &[f64; 12]) -> Self {
        Self::new([[row[0], row[1], row[2]], [row[4], row[5], row[6]], [row[8], row[9], row[10]]], [row[3], row[7], row[11]])
    }

    /// The KITTI pose row (12 numbers, row-major 3×4).
    pub fn to_kitti_row(&self) -> [f64; 12] {
        let m = self.to_matrix();
        let mut row = [0.0; 12];
        for i in 0..3 {
            row[i * 4..i * 4 + 4].copy_from_slice(&m[i]);
        }
        row
    }

    /// `self ∘ other`: apply `other` first, then `self` (matrix product self · other).
    pub fn compose(&self, other: &Rigid) -> Rigid {
        Self::from_na(&(self.to_na() * other.to_na()))
    }

    /// The inverse transform (Rᵀ, −Rᵀ t).
    pub fn inverse(&self) -> Rigid {
        let r = self.na_rotation().transpose();
        let t = -(r * Vector3::from(self.translation));
        Self::from_parts(&r, &t)
    }

    /// `frame · self · frame⁻¹`: the same motion expressed in another frame, e.g. a
    /// Velodyne-frame pose to camera 0 with `frame = Tr` (P_cam = Tr · P_velo · Tr⁻¹).
    pub fn conjugate(&self, frame: &Rigid) -> Rigid {
        frame.compose(self).compose(&frame.inverse())
    }

    /// Apply to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// Rotation angle in radians (0..π), from the trace.
    pub fn rotation_angle(&self) -> f64 {
        let r = &self.rotation;
        (0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0)).clamp(-1.0, 1.0).acos()
    }

    /// Length of the translation.
    pub fn translation_norm(&self) -> f64 {
        Vector3::from(self.translation).norm()
    }

    pub(crate) fn na_rotation(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2])
    }

    pub(crate) fn from_parts(r: &Matrix3<f64>, t: &Vector3<f64>) -> Rigid {
        let mut rot = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                rot[i][j] = r[(i, j)];
            }
        }
        Rigid::new(rot, [t[0], t[1], t[2]])
    }

    fn to_na(self) -> Matrix4<f64> {
        let m = self.to_matrix();
        Matrix4::from_fn(|i, j| m[i][j])
    }

    fn from_na(m: &Matrix4<f64>) -> Rigid {
        let mut a = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                a[i][j] = m[(i, j)];
            }
        }
        Rigid::from_matrix(&a)
    }
}
