//! `fps`: farthest point sampling, batched over clouds.
//!
//! `xyz [b][n][3]` → `idx [b][m]`: start at index 0, then repeatedly take the
//! point whose squared distance to the chosen set is largest (the lower index
//! on ties). Requires `1 <= m <= n`.

use crate::{Error, Result};

/// CPU reference.
pub fn fps_cpu(xyz: &[f32], batch: usize, n: usize, m: usize) -> Result<Vec<u32>> {
    if m == 0 || m > n {
        return Err(Error::invalid(format!("fps: cannot sample {m} of {n} points")));
    }
    let mut out = Vec::with_capacity(batch * m);
    for b in 0..batch {
        let pts = &xyz[b * n * 3..(b + 1) * n * 3];
        let mut best = vec![f32::INFINITY; n];
        let mut last = 0usize;
        out.push(0);
        for _ in 1..m {
            let mut arg = 0usize;
            let mut far = -1.0f32;
            for j in 0..n {
                let d = super::dist2(&pts[last * 3..last * 3 + 3], &pts[j * 3..j * 3 + 3]);
                if d < best[j] {
                    best[j] = d;
                }
                if best[j] > far {
                    far = best[j];
                    arg = j;
                }
            }
            last = arg;
            out.push(arg as u32);
        }
    }
    Ok(out)
}
