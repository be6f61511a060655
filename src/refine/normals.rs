//! Surface normals of a cloud from its neighbourhoods (PCA), for
//! point-to-plane registration and for the static test.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use super::voxel::PointGrid;

/// A target cloud ready for point-to-plane matching: points with a unit
/// normal each (zero where the neighbourhood is no surface).
pub struct Surface {
    /// The points, binned for matches.
    pub grid: PointGrid,
    /// One normal per `grid.points` entry; `[0; 3]` where there is none.
    pub normals: Vec<[f32; 3]>,
}

/// Fewest neighbours for a plane.
const MIN_NEIGHBOURS: usize = 5;

impl Surface {
    /// Normals from the neighbours within `radius` of each point: the
    /// eigenvector of the smallest eigenvalue of their covariance, kept where
    /// the smallest eigenvalue is under a fifth of the middle one (a plane,
    /// not a line or a blob). Matches are then looked up within `reach`.
    pub fn new(points: &[[f32; 3]], radius: f32, reach: f32) -> Self {
        let grid = PointGrid::new(points, radius);
        let by_sorted: Vec<[f32; 3]> = (0..grid.len())
            .into_par_iter()
            .with_min_len(512)
            .map(|j| {
                let mut n = 0usize;
                let mut sum = Vector3::<f64>::zeros();
                let mut outer = Matrix3::<f64>::zeros();
                grid.for_each_within(grid.points[j], radius, |i, _| {
                    let p = grid.points[i];
                    let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                    n += 1;
                    sum += v;
                    outer += v * v.transpose();
                });
                if n < MIN_NEIGHBOURS {
                    return [0.0; 3];
                }
                let mean = sum / n as f64;
                let cov = outer / n as f64 - mean * mean.transpose();
                plane_normal(&cov).map_or([0.0; 3], |v| [v[0] as f32, v[1] as f32, v[2] as f32])
            })
            .collect();
        let mut by_input = vec![[0.0f32; 3]; points.len()];
        for (j, n) in by_sorted.into_iter().enumerate() {
            by_input[grid.index[j] as usize] = n;
        }
        let grid = if reach == radius { grid } else { PointGrid::new(points, reach) };
        let normals = grid.index.iter().map(|&i| by_input[i as usize]).collect();
        Self { grid, normals }
    }
}

/// The unit normal of a covariance that describes a plane, oriented with a
/// non-negative largest component for determinism.
pub fn plane_normal(cov: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let eig = SymmetricEigen::new(*cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (small, middle) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if !(middle > 1e-8 && small < 0.2 * middle) {
        return None;
    }
    let mut v: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
    let big = (0..3).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap_or(0);
    if v[big] < 0.0 {
        v = -v;
    }
    Some(v.normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_floor_has_upward_normals_and_a_line_none() {
        let floor: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32 * 0.1, -1.5, (i / 20) as f32 * 0.1]).collect();
        let s = Surface::new(&floor, 0.3, 0.5);
        let inner = s.normals.iter().filter(|n| (n[1].abs() - 1.0).abs() < 1e-4).count();
        assert!(inner > 350, "{inner}");
        let line: Vec<[f32; 3]> = (0..50).map(|i| [i as f32 * 0.05, 0.0, 0.0]).collect();
        assert!(Surface::new(&line, 0.3, 0.3).normals.iter().all(|n| *n == [0.0; 3]));
    }
}
