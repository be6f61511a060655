//! The network's building blocks as graph fragments: set conv, cost volume,
//! set upconv, 3-NN interpolation, MLPs. Each splits its first layer over the
//! concatenated input (`W [a ⊕ b] = W_a a + W_b b`) so that per-point parts
//! are computed once per point and combined per neighbour by `pair_linear`.

use super::{Conv, ConvSource};
use crate::graph::{DType, Graph, Op, TensorId as T};
use crate::kernels::attention::Attention;
use crate::kernels::elementwise::{Add, Concat};
use crate::kernels::fps::Fps;
use crate::kernels::gather::{Gather, GatherShape};
use crate::kernels::interp3::Interp3;
use crate::kernels::knn::Knn;
use crate::kernels::matmul::Matmul;
use crate::kernels::pair_linear::{PairLinear, PairLinearShape};
use crate::kernels::slice::Slice;
use crate::{Error, Result};

pub(crate) struct Net<'w> {
    pub g: Graph,
    w: &'w dyn ConvSource,
    last_fps: Option<T>,
    /// Register every named intermediate as a readable output (tests,
    /// debugging); outputs stay alive to the end, so this costs memory.
    debug: bool,
}

/// Rows `r` of a `[cin][cout]` matrix, as a new `[r.len()][cout]` matrix.
fn rows(c: &Conv, r: std::ops::Range<usize>) -> Vec<f32> {
    c.w[r.start * c.cout..r.end * c.cout].to_vec()
}

fn combine(a: &[f32], b: &[f32], sign: f32) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x + sign * y).collect()
}

fn stack(parts: &[Vec<f32>]) -> Vec<f32> {
    parts.concat()
}

// Positional shapes until the IR carries them (issue 14: shaped tensors).
#[allow(clippy::too_many_arguments)]
impl<'w> Net<'w> {
    pub fn new(w: &'w dyn ConvSource, debug: bool) -> Self {
        Net { g: Graph::default(), w, last_fps: None, debug }
    }

    /// Makes `t` readable as `name`: always for flows, coordinates and FPS
    /// lists (small), for features only in debug builds.
    pub fn output(&mut self, name: impl Into<String>, t: T) {
        let name = name.into();
        let small = name.starts_with("flow_") || name.starts_with("xyz.") || name.starts_with("fps.");
        if small || self.debug {
            self.g.output(name, t);
        }
    }

    /// Appends `op`, labelled for profiles with the scope of its first output
    /// (`sa1.layer0.p` → `sa1.layer0`, `flow_embedding_2.e` → `flow_embedding_2`).
    fn push(&mut self, op: impl Op) {
        let name = &self.g.tensors[op.outputs()[0].0].name;
        let mut parts = name.split('.');
        let stage = match (parts.next(), parts.next()) {
            (Some("sa1"), Some(l)) => format!("sa1.{l}"),
            (Some(a), _) => a.to_string(),
            _ => name.to_string(),
        };
        self.g.push(stage, op);
    }

    fn f32(&mut self, name: &str, len: usize) -> T {
        self.g.temp(name, len, DType::F32)
    }

    fn conv(&self, scope: &str, cin: usize) -> Result<Conv> {
        let c = self.w.conv(scope)?;
        if c.cin != cin {
            return Err(Error::Weights(format!("{scope}: {} input channels, the graph feeds {cin}", c.cin)));
        }
        Ok(c)
    }

    /// `out = src[0..len]`: the PC1 part of a batch-2 tensor.
    pub fn first(&mut self, src: T, len: usize, name: &str) -> T {
        let out = self.f32(name, len);
        self.push(Slice { src, out, start: 0, len });
        self.output(name, out);
        out
    }

    /// `out = src[len..2 len]`: the PC2 part of a batch-2 tensor.
    pub fn second(&mut self, src: T, len: usize, name: &str) -> T {
        let out = self.f32(name, len);
        self.push(Slice { src, out, start: len, len });
        self.output(name, out);
        out
    }

    /// Names the index list of the most recent FPS.
    pub fn name_fps(&mut self, name: &str) {
        if let Some(t) = self.last_fps {
            self.output(name, t);
        }
    }

    fn knn(&mut self, query: T, source: T, batch: usize, nq: usize, ns: usize, k: usize, name: &str) -> (T, T) {
        let idx = self.g.temp(format!("{name}.knn"), batch * nq * k, DType::U32);
        let dist2 = self.f32(&format!("{name}.knn_d2"), batch * nq * k);
        self.push(Knn { query, source, idx, dist2, batch, nq, ns, k });
        (idx, dist2)
    }

    fn matmul(
        &mut self,
        x: T,
        rows: usize,
        w: Vec<f32>,
        b: Option<Vec<f32>>,
        cin: usize,
        cout: usize,
        relu: bool,
        name: &str,
    ) -> T {
        debug_assert_eq!(w.len(), cin * cout);
        let wt = self.g.const_f32(format!("{name}.w"), w);
        let bt = b.map(|b| self.g.const_f32(format!("{name}.b"), b));
        let out = self.f32(name, rows * cout);
        self.push(Matmul { x, w: wt, bias: bt, out, rows, cin, cout, relu, pool_k: None });
        out
    }

    fn concat(&mut self, parts: &[(T, usize)], rows: usize, name: &str) -> (T, usize) {
        if parts.len() == 1 {
            return parts[0];
        }
        let c: usize = parts.iter().map(|p| p.1).sum();
        let out = self.f32(name, rows * c);
        self.push(Concat { parts: parts.to_vec(), out, rows });
        (out, c)
    }

    /// Layers `layers` (conv + BN + ReLU each), the last one fused with a max
    /// over each group of `k` rows (the set conv / upconv pooling), so the
    /// widest per-neighbour tensor is never written.
    fn chain_pool(
        &mut self,
        x: T,
        c: usize,
        rows: usize,
        k: usize,
        scope: &str,
        layers: &[String],
        name: &str,
    ) -> Result<(T, usize)> {
        let (last, rest) = layers.split_last().expect("at least one layer");
        let (x, c) = self.chain(x, c, rows, scope, rest)?;
        let conv = self.conv(&format!("{scope}.{last}"), c)?;
        let wt = self.g.const_f32(format!("{scope}.{last}.w"), conv.w);
        let bt = self.g.const_f32(format!("{scope}.{last}.b"), conv.b);
        let out = self.f32(name, rows / k * conv.cout);
        self.push(Matmul { x, w: wt, bias: Some(bt), out, rows, cin: c, cout: conv.cout, relu: true, pool_k: Some(k) });
        Ok((out, conv.cout))
    }

    /// Layers `scopes` (conv + BN + ReLU each) after an already computed first layer.
    fn chain(&mut self, mut x: T, mut c: usize, rows: usize, scope: &str, layers: &[String]) -> Result<(T, usize)> {
        for l in layers {
            let conv = self.conv(&format!("{scope}.{l}"), c)?;
            x = self.matmul(x, rows, conv.w, Some(conv.b), c, conv.cout, true, &format!("{scope}.{l}"));
            c = conv.cout;
        }
        Ok((x, c))
    }

    /// `relu(a[q] + p[idx[q][j]] (+ |x_s - x_q| w_n))` for every pair.
    #[allow(clippy::too_many_arguments)]
    fn pairs(
        &mut self,
        a: T,
        p: T,
        idx: T,
        norm: Option<(T, T, Vec<f32>)>,
        batch: usize,
        nq: usize,
        ns: usize,
        k: usize,
        c: usize,
        name: &str,
    ) -> T {
        let norm = norm.map(|(xq, xs, wn)| (xq, xs, self.g.const_f32(format!("{name}.wn"), wn)));
        let shape = PairLinearShape {
            batch: batch as u32,
            nq: nq as u32,
            ns: ns as u32,
            k: k as u32,
            c: c as u32,
            relu: true,
            with_norm: norm.is_some(),
        };
        let out = self.f32(name, batch * nq * k * c);
        self.push(PairLinear { a, p, idx, norm, out, shape });
        out
    }

    fn gather_rows(&mut self, src: T, idx: T, batch: usize, ns: usize, nq: usize, k: usize, c: usize, name: &str) -> T {
        let shape = GatherShape { batch: batch as u32, ns: ns as u32, nq: nq as u32, k: k as u32, c: c as u32 };
        let out = self.f32(name, batch * nq * k * c);
        self.push(Gather { src, idx, out, shape });
        out
    }

    /// Set conv layer: for each centre its K nearest source points,
    /// `MLP((x_k - x_c) ⊕ f_k)`, max-pooled over K. `feat = None`: zero features.
    #[allow(clippy::too_many_arguments)]
    pub fn set_conv(
        &mut self,
        scope: &str,
        xyz: T,
        feat: Option<(T, usize)>,
        centres: T,
        batch: usize,
        ns: usize,
        nq: usize,
        k: usize,
        name: &str,
    ) -> Result<T> {
        let fc = feat.map_or(3, |f| f.1);
        let c0 = self.conv(&format!("{scope}.conv0"), 3 + fc)?;
        let (idx, _) = self.knn(centres, xyz, batch, nq, ns, k, scope);
        // Per source point: [x_k ⊕ f_k] W + b; per centre: -x_c W_x.
        let p = match feat {
            Some((f, c)) => {
                let (src, cin) = self.concat(&[(xyz, 3), (f, c)], batch * ns, &format!("{scope}.src"));
                self.matmul(src, batch * ns, c0.w.clone(), Some(c0.b.clone()), cin, c0.cout, false, &format!("{scope}.p"))
            }
            None => self.matmul(xyz, batch * ns, rows(&c0, 0..3), Some(c0.b.clone()), 3, c0.cout, false, &format!("{scope}.p")),
        };
        let neg_wx: Vec<f32> = rows(&c0, 0..3).iter().map(|v| -v).collect();
        let a = self.matmul(centres, batch * nq, neg_wx, None, 3, c0.cout, false, &format!("{scope}.a"));
        let h = self.pairs(a, p, idx, None, batch, nq, ns, k, c0.cout, &format!("{scope}.conv0"));
        let (out, _) = self.chain_pool(h, c0.cout, batch * nq * k, k, scope, &["conv1".into(), "conv2".into()], name)?;
        Ok(out)
    }

    /// FPS `m` of `n` points, then a set conv with those centres over all `n`.
    /// Returns the sampled coordinates and the layer's features.
    #[allow(clippy::too_many_arguments)]
    pub fn fps_set_conv(
        &mut self,
        scope: &str,
        xyz: T,
        feat: T,
        batch: usize,
        n: usize,
        m: usize,
        k: usize,
        level: &str,
    ) -> Result<(T, T)> {
        let fc = self.w.conv(&format!("{scope}.conv0"))?.cin - 3;
        let idx = self.g.temp(format!("fps.{level}"), batch * m, DType::U32);
        self.push(Fps { xyz, out: idx, batch, n, m });
        self.last_fps = Some(idx);
        if batch == 2 {
            for (i, who) in ["pc1", "pc2"].iter().enumerate() {
                let part = self.g.temp(format!("fps.{who}.{level}"), m, DType::U32);
                self.push(Slice { src: idx, out: part, start: i * m, len: m });
                self.output(format!("fps.{who}.{level}"), part);
            }
        }
        let sampled = self.gather_rows(xyz, idx, batch, n, m, 1, 3, &format!("xyz.{level}"));
        if batch == 1 {
            self.output(format!("xyz.{level}"), sampled);
        }
        let f = self.set_conv(scope, xyz, Some((feat, fc)), sampled, batch, n, m, k, &format!("feat.{level}"))?;
        Ok((sampled, f))
    }

    /// Attentive cost volume (NETWORK.md `cost_volume`), batch 1.
    #[allow(clippy::too_many_arguments)]
    pub fn cost_volume(
        &mut self,
        scope: &str,
        x1: T,
        f1: T,
        c1: usize,
        x2: T,
        f2: T,
        c2: usize,
        n1: usize,
        n2: usize,
        m: usize,
        k: usize,
        name: &str,
    ) -> Result<T> {
        // First attention, over the K nearest PC2 points of every PC1 point.
        let (idx_k, _) = self.knn(x1, x2, 1, n1, n2, k, &format!("{scope}.pc2"));
        let cv0 = self.conv(&format!("{scope}.CV_0"), 10 + c1 + c2)?;
        let o = cv0.cout;
        // v = x_m ⊕ y_k ⊕ (y_k - x_m) ⊕ |y_k - x_m|, then f_m ⊕ g_k.
        let (wx, wy, wd) = (rows(&cv0, 0..3), rows(&cv0, 3..6), rows(&cv0, 6..9));
        let wn = rows(&cv0, 9..10);
        let (s1, _) = self.concat(&[(x1, 3), (f1, c1)], n1, &format!("{scope}.src1"));
        let (s2, _) = self.concat(&[(x2, 3), (f2, c2)], n2, &format!("{scope}.src2"));
        let w_a = stack(&[combine(&wx, &wd, -1.0), rows(&cv0, 10..10 + c1)]);
        let w_p = stack(&[combine(&wy, &wd, 1.0), rows(&cv0, 10 + c1..10 + c1 + c2)]);
        let a = self.matmul(s1, n1, w_a, Some(cv0.b.clone()), 3 + c1, o, false, &format!("{scope}.CV_0.a"));
        let p = self.matmul(s2, n2, w_p, None, 3 + c2, o, false, &format!("{scope}.CV_0.p"));
        let h0 = self.pairs(a, p, idx_k, Some((x1, x2, wn)), 1, n1, n2, k, o, &format!("{scope}.CV_0"));
        let (h, c) = self.chain(h0, o, n1 * k, scope, &["CV_1".into(), "CV_2".into()])?;
        // XYZ1(v): one conv 10 -> c over the same pair geometry.
        let xz = self.conv(&format!("{scope}.CV_xyz"), 10)?;
        let (vx, vy, vd, vn) = (rows(&xz, 0..3), rows(&xz, 3..6), rows(&xz, 6..9), rows(&xz, 9..10));
        let a = self.matmul(x1, n1, combine(&vx, &vd, -1.0), Some(xz.b.clone()), 3, xz.cout, false, &format!("{scope}.CV_xyz.a"));
        let p = self.matmul(x2, n2, combine(&vy, &vd, 1.0), None, 3, xz.cout, false, &format!("{scope}.CV_xyz.p"));
        let xyz1 = self.pairs(a, p, idx_k, Some((x1, x2, vn)), 1, n1, n2, k, xz.cout, &format!("{scope}.CV_xyz"));
        let (cat, cc) = self.concat(&[(xyz1, xz.cout), (h, c)], n1 * k, &format!("{scope}.sum_CV.in"));
        let (logits, lc) = self.chain(cat, cc, n1 * k, scope, &["sum_CV_0".into(), "sum_CV_1".into()])?;
        if lc != c {
            return Err(Error::Weights(format!("{scope}: mlp2 ends with {lc} channels, mlp1 with {c}")));
        }
        let e = self.f32(&format!("{scope}.e"), n1 * c);
        self.push(Attention { logits, values: h, out: e, g: n1, k, c });

        // Second attention, over the M nearest PC1 points (itself included).
        let (idx_m, _) = self.knn(x1, x1, 1, n1, n1, m, &format!("{scope}.pc1"));
        let xe = self.conv(&format!("{scope}.sum_xyz_encoding"), 10)?;
        let (ux, um, ud, un) = (rows(&xe, 0..3), rows(&xe, 3..6), rows(&xe, 6..9), rows(&xe, 9..10));
        let a = self.matmul(x1, n1, combine(&ux, &ud, -1.0), Some(xe.b.clone()), 3, xe.cout, false, &format!("{scope}.sxe.a"));
        let p = self.matmul(x1, n1, combine(&um, &ud, 1.0), None, 3, xe.cout, false, &format!("{scope}.sxe.p"));
        let xyz2 = self.pairs(a, p, idx_m, Some((x1, x1, un)), 1, n1, n1, m, xe.cout, &format!("{scope}.sum_xyz_encoding"));
        let self_idx: Vec<u32> = (0..n1 as u32).flat_map(|i| std::iter::repeat_n(i, m)).collect();
        let self_idx = self.g.const_u32(format!("{scope}.self_idx"), self_idx);
        let fi = self.gather_rows(f1, self_idx, 1, n1, n1, m, c1, &format!("{scope}.f_i"));
        let em = self.gather_rows(e, idx_m, 1, n1, n1, m, c, &format!("{scope}.e_m"));
        let (cat, cc) = self.concat(&[(xyz2, xe.cout), (fi, c1), (em, c)], n1 * m, &format!("{scope}.sum_cost_volume.in"));
        let (logits, _) = self.chain(cat, cc, n1 * m, scope, &["sum_cost_volume_0".into(), "sum_cost_volume_1".into()])?;
        let out = self.f32(name, n1 * c);
        self.push(Attention { logits, values: em, out, g: n1, k: m, c });
        self.output(name, out);
        Ok(out)
    }

    /// Set upconv: for each dense point its K nearest sparse points,
    /// `MLP(g_sparse ⊕ (x_sparse - x_dense))`, max-pool, `⊕ f_dense`, MLP2.
    #[allow(clippy::too_many_arguments)]
    pub fn set_upconv(
        &mut self,
        scope: &str,
        xd: T,
        fd: T,
        cd: usize,
        xs: T,
        fs: T,
        cs: usize,
        nd: usize,
        ns: usize,
        k: usize,
        name: &str,
    ) -> Result<T> {
        let (idx, _) = self.knn(xd, xs, 1, nd, ns, k, scope);
        let c0 = self.conv(&format!("{scope}.conv0"), cs + 3)?;
        let (src, cin) = self.concat(&[(fs, cs), (xs, 3)], ns, &format!("{scope}.src"));
        let p = self.matmul(src, ns, c0.w.clone(), Some(c0.b.clone()), cin, c0.cout, false, &format!("{scope}.p"));
        let neg_wx: Vec<f32> = rows(&c0, cs..cs + 3).iter().map(|v| -v).collect();
        let a = self.matmul(xd, nd, neg_wx, None, 3, c0.cout, false, &format!("{scope}.a"));
        let h = self.pairs(a, p, idx, None, 1, nd, ns, k, c0.cout, &format!("{scope}.conv0"));
        let (pooled, c) =
            self.chain_pool(h, c0.cout, nd * k, k, scope, &["conv1".into(), "conv2".into()], &format!("{scope}.pooled"))?;
        let (cat, cc) = self.concat(&[(pooled, c), (fd, cd)], nd, &format!("{scope}.post.in"));
        let (out, _) = self.chain(cat, cc, nd, scope, &["post-conv0".into()])?;
        self.output(name, out);
        Ok(out)
    }

    /// 3-NN inverse-squared-distance interpolation of `feats` (`c` channels) from `xs` onto `xq`.
    pub fn interpolate(&mut self, xq: T, xs: T, feats: T, nq: usize, ns: usize, c: usize, name: &str) -> Result<T> {
        let (idx, dist2) = self.knn(xq, xs, 1, nq, ns, 3, name);
        let out = self.f32(name, nq * c);
        self.push(Interp3 { idx, dist2, feats, out, batch: 1, nq, ns, c });
        Ok(out)
    }

    /// MLP (conv + BN + ReLU per layer) over a channel concatenation of `parts`.
    pub fn mlp(&mut self, scope: &str, layers: &[&str], parts: &[(T, usize)], rows: usize, name: &str) -> Result<T> {
        let (x, c) = self.concat(parts, rows, &format!("{name}.in"));
        let scoped = |l: &str| if scope.is_empty() { l.to_string() } else { format!("{scope}.{l}") };
        let mut x = x;
        let mut c = c;
        for l in layers {
            let s = scoped(l);
            let conv = self.conv(&s, c)?;
            x = self.matmul(x, rows, conv.w, Some(conv.b), c, conv.cout, true, &s);
            c = conv.cout;
        }
        self.output(name, x);
        Ok(x)
    }

    /// `MLP[...]` of a `*_finer` scope: `conv_predictor0..2`.
    pub fn finer(&mut self, scope: &str, parts: &[(T, usize)], rows: usize, name: &str) -> Result<T> {
        self.mlp(scope, &["conv_predictor0", "conv_predictor1", "conv_predictor2"], parts, rows, name)
    }

    /// A flow head: Linear (conv with bias, no BN, no ReLU) to 3 channels.
    pub fn linear(&mut self, scope: &str, x: T, rows: usize) -> Result<T> {
        let conv = self.w.conv(scope)?;
        Ok(self.matmul(x, rows, conv.w, Some(conv.b), conv.cin, conv.cout, false, scope))
    }

    pub fn add(&mut self, a: T, b: T, n: usize, name: &str) -> T {
        let out = self.f32(name, n);
        self.push(Add { a, b, out, n });
        out
    }
}
