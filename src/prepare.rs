//! Input preparation of the released evaluation (NETWORK.md "Input
//! preparation"): seeded sampling to N points and centring on PC1's centroid.

use crate::rng::SplitMix64;

/// `n` row indices of a cloud with `len` points, in random order.
///
/// With `len >= n`: a partial Fisher-Yates shuffle (distinct rows). With
/// `len < n` (the shortfall rule): every row once, shuffled, then uniformly
/// random repeats until `n`. Deterministic for a given generator state.
pub fn sample_indices(len: usize, n: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut perm: Vec<usize> = (0..len).collect();
    let take = n.min(len);
    for i in 0..take {
        let j = i + rng.below((len - i) as u64) as usize;
        perm.swap(i, j);
    }
    perm.truncate(take);
    while perm.len() < n {
        perm.push(rng.below(len as u64) as usize);
    }
    perm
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
    fn shortfall_takes_every_point_then_repeats() {
        let a = sample_indices(10, 25, &mut SplitMix64::new(1));
        assert_eq!(a.len(), 25);
        let mut first: Vec<usize> = a[..10].to_vec();
        first.sort();
        assert_eq!(first, (0..10).collect::<Vec<_>>());
        assert!(a[10..].iter().all(|&i| i < 10));
    }

    #[test]
    fn centroid_is_sequential_f32() {
        let pts = [[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]];
        assert_eq!(centroid(&pts), [2.0, 3.0, 4.0]);
        assert_eq!(centred(&pts, [2.0, 3.0, 4.0]), vec![-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]);
    }
}
