//! Input preparation of the released evaluation (NETWORK.md "Input
//! preparation"): seeded sampling to N points and centring on PC1's centroid.

use crate::rng::SplitMix64;

/// `n` row indices of a cloud with `len` points, in random order.
///
/// The pool is every row once, plus (the shortfall rule, when `len < n`)
/// `n - len` uniformly random repeats; then a partial Fisher-Yates shuffle
/// takes the first `n` of the pool (`j = i + below(pool - i)`, swap). Same
/// steps as `python/halflow_ref` `prepare`, so both sample identically.
pub fn sample_indices(len: usize, n: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut pool: Vec<usize> = (0..len).collect();
    while pool.len() < n {
        pool.push(rng.below(len as u64) as usize);
    }
    for i in 0..n {
        let j = i + rng.below((pool.len() - i) as u64) as usize;
        pool.swap(i, j);
    }
    pool.truncate(n);
    pool
}

/// PC1's centroid as the released graph computes it: a sequential f32 sum
/// divided by the count (bit-identical to its `center` output).
pub fn centroid(points: &[[f32; 3]]) -> [f32; 3] {
    let mut s = [0f32; 3];
    for p in points {
        for d in 0..3 {
            s[d] += p[d];
        }
    }
    let n = points.len().max(1) as f32;
    [s[0] / n, s[1] / n, s[2] / n]
}

/// `points - c`, flattened to `[n][3]`.
pub fn centred(points: &[[f32; 3]], c: [f32; 3]) -> Vec<f32> {
    points.iter().flat_map(|p| [p[0] - c[0], p[1] - c[1], p[2] - c[2]]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_without_replacement_is_distinct_and_deterministic() {
        let a = sample_indices(100, 40, &mut SplitMix64::new(7));
        let b = sample_indices(100, 40, &mut SplitMix64::new(7));
        assert_eq!(a, b);
        let mut s = a.clone();
        s.sort();
        s.dedup();
        assert_eq!(s.len(), 40);
        assert_ne!(a, sample_indices(100, 40, &mut SplitMix64::new(8)));
    }

    #[test]
    fn shortfall_takes_every_point_plus_repeats() {
        let a = sample_indices(10, 25, &mut SplitMix64::new(1));
        assert_eq!(a.len(), 25);
        let mut s = a.clone();
        s.sort();
        s.dedup();
        assert_eq!(s, (0..10).collect::<Vec<_>>(), "every point at least once");
    }

    #[test]
    fn centroid_is_sequential_f32() {
        let pts = [[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]];
        assert_eq!(centroid(&pts), [2.0, 3.0, 4.0]);
        assert_eq!(centred(&pts, [2.0, 3.0, 4.0]), vec![-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]);
    }
}
