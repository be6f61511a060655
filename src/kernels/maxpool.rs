//! `maxpool`: maximum over the neighbour axis. `x [g][k][c]` → `[g][c]`.

/// CPU reference.
pub fn maxpool_cpu(x: &[f32], g: usize, k: usize, c: usize) -> Vec<f32> {
    let mut out = vec![f32::NEG_INFINITY; g * c];
    for gi in 0..g {
        for j in 0..k {
            for ch in 0..c {
                let v = x[(gi * k + j) * c + ch];
                let o = &mut out[gi * c + ch];
                if v > *o {
                    *o = v;
                }
            }
        }
    }
    out
}
