//! Sparse voxel grids: downsampling and fixed-radius nearest neighbours.
//!
//! Registration only ever asks for the nearest point within a bounded
//! distance, so a hash of cubic cells at least that large answers from the
//! 27 cells around the query (KISS-ICP's voxel map does the same). Against a
//! k-d tree this needs no build beyond one sort, and a query is a handful of
//! hash lookups; results do not depend on the number of threads.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A multiplicative hash for packed cell keys (the keys are already well
/// spread; SipHash would cost more than the lookups it protects).
#[derive(Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9) ^ (v >> 32);
    }
}

/// A hash map keyed by packed cell coordinates.
pub type CellMap<V> = HashMap<u64, V, BuildHasherDefault<CellHasher>>;

/// Integer cell of `p` for cubes of side `cell`.
pub fn cell_of(p: [f32; 3], cell: f32) -> [i32; 3] {
    p.map(|v| (v / cell).floor().clamp(-1e6, 1e6) as i32)
}

/// Packs a cell into one key (21 bits an axis: ±1e6 cells).
pub fn key(c: [i32; 3]) -> u64 {
    let m = |v: i32| ((v + (1 << 20)) as u64) & 0x1f_ffff;
    m(c[0]) | (m(c[1]) << 21) | (m(c[2]) << 42)
}

/// One point per occupied cube of side `cell`: the centroid of the points
/// in it, in the order the cubes are first met (deterministic).
pub fn downsample(points: &[[f32; 3]], cell: f32) -> Vec<[f32; 3]> {
    let mut slot: CellMap<usize> = CellMap::default();
    let mut sums: Vec<([f64; 3], u32)> = Vec::new();
    for p in points {
        let next = sums.len();
        let s = *slot.entry(key(cell_of(*p, cell))).or_insert(next);
        if s == next {
            sums.push(([0.0; 3], 0));
        }
        let (sum, n) = &mut sums[s];
        for k in 0..3 {
            sum[k] += p[k] as f64;
        }
        *n += 1;
    }
    sums.iter().map(|(s, n)| s.map(|v| (v / *n as f64) as f32)).collect()
}

/// Points binned into cubes of side `cell`, for neighbours within `cell`.
pub struct PointGrid {
    cell: f32,
    /// Points sorted by cell; cell `k` holds `points[range.0..range.1]`.
    pub points: Vec<[f32; 3]>,
    /// The input index of each sorted point.
    pub index: Vec<u32>,
    cells: CellMap<(u32, u32)>,
}

impl PointGrid {
    /// Bins `points` (any order; ties keep input order within a cell).
    pub fn new(points: &[[f32; 3]], cell: f32) -> Self {
        let mut keyed: Vec<(u64, u32)> = points.iter().enumerate().map(|(i, p)| (key(cell_of(*p, cell)), i as u32)).collect();
        keyed.sort_unstable();
        let mut cells: CellMap<(u32, u32)> = CellMap::default();
        cells.reserve(keyed.len() / 2);
        let mut start = 0;
        while start < keyed.len() {
            let mut end = start + 1;
            while end < keyed.len() && keyed[end].0 == keyed[start].0 {
                end += 1;
            }
            cells.insert(keyed[start].0, (start as u32, end as u32));
            start = end;
        }
        let index: Vec<u32> = keyed.iter().map(|k| k.1).collect();
        let sorted = index.iter().map(|&i| points[i as usize]).collect();
        Self { cell, points: sorted, index, cells }
    }

    /// Side of the cells: the largest radius a query may ask for.
    pub fn cell(&self) -> f32 {
        self.cell
    }

    /// Points in the grid.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the grid holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Calls `visit(sorted index, squared distance)` for every point within
    /// `radius` (≤ the cell side) of `q`.
    pub fn for_each_within(&self, q: [f32; 3], radius: f32, mut visit: impl FnMut(usize, f32)) {
        debug_assert!(radius <= self.cell * 1.0001);
        let r2 = radius * radius;
        let c = cell_of(q, self.cell);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(&(a, b)) = self.cells.get(&key([c[0] + dx, c[1] + dy, c[2] + dz])) else { continue };
                    for j in a as usize..b as usize {
                        let d2 = dist2(q, self.points[j]);
                        if d2 <= r2 {
                            visit(j, d2);
                        }
                    }
                }
            }
        }
    }

    /// The nearest point within `radius` of `q`: (sorted index, squared distance).
    pub fn nearest_within(&self, q: [f32; 3], radius: f32) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f32)> = None;
        self.for_each_within(q, radius, |j, d2| {
            if best.is_none_or(|(bj, bd)| d2 < bd || (d2 == bd && j < bj)) {
                best = Some((j, d2));
            }
        });
        best
    }
}

/// Squared distance.
pub fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsampling_keeps_one_centroid_per_cube() {
        let pts = [[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [1.2, 0.0, 0.0], [-0.1, 0.0, 0.0]];
        let d = downsample(&pts, 0.5);
        assert_eq!(d.len(), 3);
        assert!((d[0][0] - 0.2).abs() < 1e-6);
        assert_eq!(d[1], [1.2, 0.0, 0.0]);
        assert_eq!(d[2], [-0.1, 0.0, 0.0]);
    }

    #[test]
    fn nearest_within_equals_brute_force() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let mut u = |a: f32, b: f32| a + (b - a) * rng.next_f64() as f32;
        let pts: Vec<[f32; 3]> = (0..3000).map(|_| [u(-20.0, 20.0), u(-2.0, 2.0), u(0.0, 30.0)]).collect();
        let grid = PointGrid::new(&pts, 1.0);
        for _ in 0..2000 {
            let q = [u(-21.0, 21.0), u(-3.0, 3.0), u(-1.0, 31.0)];
            let brute = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, dist2(q, *p)))
                .filter(|(_, d)| *d <= 1.0)
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            let got = grid.nearest_within(q, 1.0).map(|(j, d)| (grid.index[j] as usize, d));
            assert_eq!(got.map(|g| g.1), brute.map(|b| b.1), "{q:?}");
        }
    }
}
