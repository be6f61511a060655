//! `matmul`: one shared-MLP layer, `y = act(x W + bias)` (BatchNorm folded
//! into W and bias at load time).
//!
//! `x [rows][cin]`, `w [cin][cout]` (row = input channel), `bias [cout]`
//! (optional) → `y [rows][cout]`; `relu` selects the activation.

/// CPU reference (f32 accumulation in input-channel order).
pub fn matmul_cpu(x: &[f32], w: &[f32], bias: Option<&[f32]>, rows: usize, cin: usize, cout: usize, relu: bool) -> Vec<f32> {
    let mut y = vec![0f32; rows * cout];
    for r in 0..rows {
        let out = &mut y[r * cout..(r + 1) * cout];
        if let Some(b) = bias {
            out.copy_from_slice(&b[..cout]);
        }
        for i in 0..cin {
            let xv = x[r * cin + i];
            let wrow = &w[i * cout..(i + 1) * cout];
            for (o, wv) in out.iter_mut().zip(wrow) {
                *o += xv * wv;
            }
        }
        if relu {
            for o in out.iter_mut() {
                *o = o.max(0.0);
            }
        }
    }
    y
}
