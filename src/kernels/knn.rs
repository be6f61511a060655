//! `knn`: the K nearest source points of each query, batched over clouds.
//!
//! `query [b][nq][3]`, `source [b][ns][3]` → `idx [b][nq][k]` (local to batch
//! b) and `dist2 [b][nq][k]`, nearest first, ties to the lower index.
//! `k <= ns` is required (fewer sources than K is an error, not padding).

use crate::{Error, Result};

/// CPU reference.
pub fn knn_cpu(query: &[f32], source: &[f32], batch: usize, nq: usize, ns: usize, k: usize) -> Result<(Vec<u32>, Vec<f32>)> {
    if k == 0 || k > ns {
        return Err(Error::invalid(format!("knn: K = {k} needs at least K source points, got {ns}")));
    }
    let mut idx = Vec::with_capacity(batch * nq * k);
    let mut d2 = Vec::with_capacity(batch * nq * k);
    for b in 0..batch {
        let src = &source[b * ns * 3..(b + 1) * ns * 3];
        for q in 0..nq {
            let qp = &query[(b * nq + q) * 3..(b * nq + q) * 3 + 3];
            let mut all: Vec<(f32, u32)> = (0..ns).map(|j| (super::dist2(qp, &src[j * 3..j * 3 + 3]), j as u32)).collect();
            all.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            for &(d, j) in &all[..k] {
                idx.push(j);
                d2.push(d);
            }
        }
    }
    Ok((idx, d2))
}
