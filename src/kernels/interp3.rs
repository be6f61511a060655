//! `interp3`: inverse-squared-distance interpolation from the 3 nearest source
//! points (found by `knn` with K = 3).
//!
//! `idx [b][nq][3]`, `dist2 [b][nq][3]`, `feats [b][ns][c]` → `[b][nq][c]`,
//! weights `1 / max(d², 1e-10)` normalised to sum 1.

/// CPU reference.
pub fn interp3_cpu(idx: &[u32], dist2: &[f32], feats: &[f32], batch: usize, nq: usize, ns: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; batch * nq * c];
    for b in 0..batch {
        for q in 0..nq {
            let base = (b * nq + q) * 3;
            let w: Vec<f32> = (0..3).map(|j| 1.0 / dist2[base + j].max(1e-10)).collect();
            let sum: f32 = w.iter().sum();
            for j in 0..3 {
                let row = (b * ns + idx[base + j] as usize) * c;
                let wj = w[j] / sum;
                for ch in 0..c {
                    out[(b * nq + q) * c + ch] += wj * feats[row + ch];
                }
            }
        }
    }
    out
}
