//! `attention`: per-channel softmax over a neighbour axis and the weighted sum.
//!
//! `logits [g][k][c]`, `values [g][k][c]` → `out[g][ch] = Σ_j softmax_j(logits[g][·][ch]) * values[g][j][ch]`
//! (softmax with the maximum subtracted first, as every stable softmax does).

/// CPU reference.
pub fn attention_cpu(logits: &[f32], values: &[f32], g: usize, k: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; g * c];
    for gi in 0..g {
        for ch in 0..c {
            let at = |j: usize| (gi * k + j) * c + ch;
            let m = (0..k).map(|j| logits[at(j)]).fold(f32::NEG_INFINITY, f32::max);
            let mut den = 0f32;
            let mut num = 0f32;
            for j in 0..k {
                let e = (logits[at(j)] - m).exp();
                den += e;
                num += e * values[at(j)];
            }
            out[gi * c + ch] = num / den;
        }
    }
    out
}
