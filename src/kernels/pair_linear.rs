//! `pair_linear`: the first layer of a per-neighbour MLP, from per-point
//! partial products instead of a materialised concatenation.
//!
//! For an MLP whose input per (query q, neighbour j) is a concatenation of a
//! per-query part, a per-source part and the pair's distance, `W [a ⊕ s ⊕ n]
//! = W_a a + W_s s + n w_n`: the two matmuls run once per point, and this op
//! adds them up per pair (plus the distance term) and applies the activation.
//!
//! `a [b][nq][c]` (per-query part, bias included), `p [b][ns][c]` (per-source
//! part), `idx [b][nq][k]`, and when `with_norm`: `xq [b][nq][3]`,
//! `xs [b][ns][3]`, `wn [c]`:
//! `out[b][q][j][ch] = act(a[b][q][ch] + p[b][idx][ch] + |xs[b][idx] - xq[b][q]| * wn[ch])`
//! with `|d| = sqrt(dx² + dy² + dz² + 1e-20)` (the released graph's norm).

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PairLinearShape {
    pub batch: u32,
    pub nq: u32,
    pub ns: u32,
    pub k: u32,
    pub c: u32,
    pub relu: bool,
    pub with_norm: bool,
}

/// Norm used by the cost volumes: `sqrt(|d|² + 1e-20)`.
#[inline]
pub fn pair_norm(xq: &[f32], xs: &[f32]) -> f32 {
    (super::dist2(xq, xs) + 1e-20).sqrt()
}

/// CPU reference.
pub fn pair_linear_cpu(
    s: PairLinearShape,
    a: &[f32],
    p: &[f32],
    idx: &[u32],
    norm: Option<(&[f32], &[f32], &[f32])>,
) -> Vec<f32> {
    let (nq, ns, k, c) = (s.nq as usize, s.ns as usize, s.k as usize, s.c as usize);
    let mut out = Vec::with_capacity(s.batch as usize * nq * k * c);
    for b in 0..s.batch as usize {
        for q in 0..nq {
            for j in 0..k {
                let row = idx[(b * nq + q) * k + j] as usize;
                let n = norm.map(|(xq, xs, _)| {
                    pair_norm(&xq[(b * nq + q) * 3..(b * nq + q) * 3 + 3], &xs[(b * ns + row) * 3..(b * ns + row) * 3 + 3])
                });
                for ch in 0..c {
                    let mut v = a[(b * nq + q) * c + ch] + p[(b * ns + row) * c + ch];
                    if let (Some(n), Some((_, _, wn))) = (n, norm) {
                        v += n * wn[ch];
                    }
                    out.push(if s.relu { v.max(0.0) } else { v });
                }
            }
        }
    }
    out
}
