//! Exact 3-nearest-neighbour interpolation of flow from fixed sources: the
//! brute-force reference and a uniform grid that gives the same bits.

/// Inverse-squared-distance average of the 3 nearest sources' flows (the
/// network's own interpolation rule: weights `1 / max(d², 1e-10)`). Brute
/// force over all sources: the reference for [`Nearest3`], which gives the
/// same result (ties go to the lower source index in both).
pub fn interpolate3(sources: &[([f32; 3], [f32; 3])], q: [f32; 3]) -> [f32; 3] {
    let mut best = [(f32::INFINITY, 0usize); 3];
    for (j, (p, _)) in sources.iter().enumerate() {
        insert_best(&mut best, crate::kernels::dist2(&q, p), j);
    }
    weighted_flow(sources, &best)
}

/// Keeps `best` the 3 smallest `(d², index)` seen so far, in order.
/// Indices arrive in increasing order in the brute force, in any order from
/// the grid: comparing the pair makes both pick the same 3 on ties.
#[inline]
fn insert_best(best: &mut [(f32, usize); 3], d: f32, j: usize) {
    let less = |a: (f32, usize), b: (f32, usize)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    if less((d, j), best[2]) {
        best[2] = (d, j);
        if less(best[2], best[1]) {
            best.swap(1, 2);
        }
        if less(best[1], best[0]) {
            best.swap(0, 1);
        }
    }
}

fn weighted_flow(sources: &[([f32; 3], [f32; 3])], best: &[(f32, usize); 3]) -> [f32; 3] {
    let mut out = [0f32; 3];
    let mut wsum = 0f32;
    for &(d, j) in best.iter().filter(|b| b.0.is_finite()) {
        let w = 1.0 / d.max(1e-10);
        wsum += w;
        for (o, s) in out.iter_mut().zip(sources[j].1) {
            *o += w * s;
        }
    }
    out.map(|v| v / wsum)
}

/// Exact 3-nearest-neighbour search over fixed sources on a uniform grid
/// (brute force over 10 M query rows and 8k sources takes minutes; this
/// takes a second). Results equal [`interpolate3`]'s.
pub struct Nearest3<'a> {
    sources: &'a [([f32; 3], [f32; 3])],
    min: [f32; 3],
    cell: f32,
    dims: [usize; 3],
    /// Cell `c` holds `order[start[c]..start[c + 1]]` (source indices, ascending).
    start: Vec<u32>,
    order: Vec<u32>,
}

impl<'a> Nearest3<'a> {
    /// Bins the sources into cubic cells, about one source per cell over the
    /// bounding box (LiDAR points lie on surfaces, so most cells stay empty).
    pub fn new(sources: &'a [([f32; 3], [f32; 3])]) -> Self {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for (p, _) in sources {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        if sources.is_empty() {
            (min, max) = ([0.0; 3], [0.0; 3]);
        }
        let extent = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
        let longest = extent.iter().fold(0f32, |a, &b| a.max(b)).max(1e-6);
        // Flat axes count as 1% of the longest so the volume never vanishes.
        let volume: f64 = extent.iter().map(|&e| e.max(longest * 0.01) as f64).product();
        let mut cell = (volume / sources.len().max(1) as f64).cbrt() as f32;
        cell = cell.max(longest / 256.0); // at most 256 cells per axis
        let dims = extent.map(|e| ((e / cell) as usize + 1).min(257));
        let mut grid = Nearest3 { sources, min, cell, dims, start: Vec::new(), order: Vec::new() };
        let cells: Vec<usize> = sources.iter().map(|(p, _)| grid.flat(grid.cell_of(*p))).collect();
        let mut start = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; sources.len()];
        for (j, &c) in cells.iter().enumerate() {
            order[fill[c] as usize] = j as u32;
            fill[c] += 1;
        }
        (grid.start, grid.order) = (start, order);
        grid
    }

    /// Cell of `p`, clamped into the grid (queries may lie outside the box).
    fn cell_of(&self, p: [f32; 3]) -> [usize; 3] {
        std::array::from_fn(|k| (((p[k] - self.min[k]) / self.cell).max(0.0) as usize).min(self.dims[k] - 1))
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The 3 smallest `(d², source index)`; entries stay `(inf, 0)` when
    /// there are fewer than 3 sources.
    pub fn nearest(&self, q: [f32; 3]) -> [(f32, usize); 3] {
        let mut best = [(f32::INFINITY, 0usize); 3];
        let c = self.cell_of(q).map(|v| v as isize);
        let max_ring = self.dims.iter().copied().max().unwrap_or(1) as isize;
        for r in 0..=max_ring {
            for z in (c[2] - r).max(0)..=(c[2] + r).min(self.dims[2] as isize - 1) {
                for y in (c[1] - r).max(0)..=(c[1] + r).min(self.dims[1] as isize - 1) {
                    let on_shell = (z - c[2]).abs() == r || (y - c[1]).abs() == r;
                    let xs: &[isize] = &[c[0] - r, c[0] + r];
                    let mut visit = |x: isize| {
                        if x < 0 || x >= self.dims[0] as isize {
                            return;
                        }
                        let cell = self.flat([x as usize, y as usize, z as usize]);
                        for &j in &self.order[self.start[cell] as usize..self.start[cell + 1] as usize] {
                            let j = j as usize;
                            insert_best(&mut best, crate::kernels::dist2(&q, &self.sources[j].0), j);
                        }
                    };
                    if on_shell {
                        (c[0] - r..=c[0] + r).for_each(&mut visit);
                    } else if r == 0 {
                        visit(c[0]);
                    } else {
                        xs.iter().copied().for_each(&mut visit);
                    }
                }
            }
            // Every source beyond ring r is at least r cells away from q
            // (less a rounding margin, so ties with an unvisited source at
            // the same distance cannot be missed).
            let reach = (r as f32 * self.cell) * (1.0 - 1e-4);
            if best[2].0 < reach * reach {
                break;
            }
        }
        best
    }

    /// [`interpolate3`] from the grid.
    pub fn interpolate(&self, q: [f32; 3]) -> [f32; 3] {
        weighted_flow(self.sources, &self.nearest(q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_weights_nearest_most() {
        let src = vec![
            ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            ([10.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ([0.0, 10.0, 0.0], [0.0, 0.0, 1.0]),
            ([50.0, 0.0, 0.0], [9.0, 9.0, 9.0]),
        ];
        let f = interpolate3(&src, [0.0, 0.0, 0.0]);
        assert!((f[0] - 1.0).abs() < 1e-6 && f[1].abs() < 1e-6, "{f:?}");
        let f = interpolate3(&src, [5.0, 0.0, 0.0]);
        assert!((f[0] - f[1]).abs() < 0.2 && f[0] > 0.3, "{f:?}");
        assert!(f[2] < f[0]);
    }
    #[test]
    fn grid_nearest3_equals_brute_force() {
        let mut rng = crate::rng::SplitMix64::new(7);
        let mut u = |a: f32, b: f32| a + (b - a) * rng.next_f64() as f32;
        // Uniform, flat (a plane: one axis has zero extent), clustered with
        // duplicates (ties), and tiny sets.
        let mut sets: Vec<Vec<[f32; 3]>> = Vec::new();
        sets.push((0..3000).map(|_| [u(-30.0, 30.0), u(-2.0, 2.0), u(0.0, 35.0)]).collect());
        sets.push((0..800).map(|_| [u(-10.0, 10.0), -1.0, u(0.0, 20.0)]).collect());
        let mut clustered: Vec<[f32; 3]> = (0..500).map(|_| [u(0.0, 0.5), u(0.0, 0.5), u(0.0, 0.5)]).collect();
        clustered.extend_from_slice(&clustered.clone()[..100]);
        clustered.extend((0..20).map(|_| [u(50.0, 60.0), u(-5.0, 5.0), u(0.0, 1.0)]));
        sets.push(clustered);
        sets.push(vec![[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]);
        sets.push(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        for (s, pts) in sets.iter().enumerate() {
            let sources: Vec<([f32; 3], [f32; 3])> =
                pts.iter().map(|&p| (p, [u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)])).collect();
            let grid = Nearest3::new(&sources);
            // Queries inside, around and far outside the sources' box, and on sources.
            let mut queries: Vec<[f32; 3]> = (0..2000).map(|_| [u(-70.0, 70.0), u(-10.0, 10.0), u(-40.0, 80.0)]).collect();
            queries.extend((0..500).map(|_| [u(-1.0, 2.0), u(-1.0, 2.0), u(-1.0, 2.0)]));
            queries.extend(pts.iter().take(200).copied());
            for q in queries {
                let a = interpolate3(&sources, q);
                let b = grid.interpolate(q);
                assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "set {s}, query {q:?}: {a:?} vs {b:?}");
            }
        }
    }
}
