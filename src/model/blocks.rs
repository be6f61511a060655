//! The network's building blocks as graph fragments: set conv, cost volume,
//! set upconv, 3-NN interpolation, MLPs. Each splits its first layer over the
//! concatenated input (`W [a ⊕ b] = W_a a + W_b b`) so that per-point parts
//! are computed once per point and combined per neighbour by `pair_linear`.
//!
//! Blocks take tensor handles and read batch, rows and channels from the
//! graph's `[batch, rows, channels]` shapes; layer widths come from the
//! weights (checked against the channels the graph feeds).

use super::{Conv, ConvSource};
use crate::graph::{DType, Graph, Op, Shape, TensorId as T};
use crate::kernels::attention::Attention;
use crate::kernels::elementwise::{Add, Concat};
use crate::kernels::fps::Fps;
use crate::kernels::gather::{Gather, GatherShape};
use crate::kernels::interp3::Interp3;
use crate::kernels::knn::Knn;
use crate::kernels::matmul::Matmul;
use crate::kernels::pair_linear::{PairLinear, PairLinearShape};
use crate::kernels::pair_mlp_pool::{self, PairMlpPool};
use crate::kernels::slice::{Slice, Stack};
use crate::{Error, Result};

/// Set conv layers whose per-neighbour tensors of both clouds together
/// exceed this are built one cloud at a time (same values, half the peak memory).
const SPLIT_PAIR_BYTES: usize = 16 << 20;

pub(crate) struct Net<'w> {
    pub g: Graph,
    w: &'w dyn ConvSource,
    last_fps: Option<T>,
    /// Register every named intermediate as a readable output (tests,
    /// debugging); outputs stay alive to the end, so this costs memory.
    debug: bool,
}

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

    fn f32(&mut self, name: &str, shape: Shape) -> T {
        self.g.temp(name, shape, DType::F32)
    }

    /// `[batch, rows, channels]` of `t`.
    fn shape(&self, t: T) -> Shape {
        self.g.shape(t)
    }

    /// Channels of `t`.
    fn ch(&self, t: T) -> usize {
        self.g.shape(t)[2]
    }

    /// Points (rows) per cloud of `t`.
    fn points(&self, t: T) -> usize {
        self.g.shape(t)[1]
    }

    fn conv(&self, scope: &str, cin: usize) -> Result<Conv> {
        let c = self.w.conv(scope)?;
        if c.cin != cin {
            return Err(Error::Weights(format!("{scope}: {} input channels, the graph feeds {cin}", c.cin)));
        }
        Ok(c)
    }

    /// Cloud `i` of a batch-2 tensor, as a batch-1 tensor named `name`.
    fn cloud(&mut self, src: T, i: usize, name: &str) -> T {
        let out = self.slice_cloud(src, i, name);
        self.output(name, out);
        out
    }

    /// [`cloud`](Self::cloud) without making it readable.
    fn slice_cloud(&mut self, src: T, i: usize, name: &str) -> T {
        let [batch, rows, c] = self.shape(src);
        debug_assert_eq!(batch, 2, "{name}: slicing a batch of {batch}");
        let dtype = self.g.tensors[src].dtype;
        let out = self.g.temp(name, [1, rows, c], dtype);
        let len = rows * c;
        self.push(Slice { src, out, start: i * len, len });
        out
    }

    /// Batch-1 tensors of one shape as one batch tensor `[parts, rows, c]`.
    fn stack(&mut self, parts: &[T], name: &str) -> T {
        let [_, rows, c] = self.shape(parts[0]);
        let dtype = self.g.tensors[parts[0]].dtype;
        let out = self.g.temp(name, [parts.len(), rows, c], dtype);
        self.push(Stack { parts: parts.to_vec(), lens: vec![rows * c; parts.len()], out });
        out
    }

    /// The PC1 part of a batch-2 tensor.
    pub fn first(&mut self, src: T, name: &str) -> T {
        self.cloud(src, 0, name)
    }

    /// The PC2 part of a batch-2 tensor.
    pub fn second(&mut self, src: T, name: &str) -> T {
        self.cloud(src, 1, name)
    }

    /// Names the index list of the most recent FPS.
    pub fn name_fps(&mut self, name: &str) {
        if let Some(t) = self.last_fps {
            self.output(name, t);
        }
    }

    /// The `k` nearest points of `source` for every point of `query`: `idx`, `dist2 [b, nq, k]`.
    fn knn(&mut self, query: T, source: T, k: usize, name: &str) -> (T, T) {
        let ([batch, nq, _], ns) = (self.shape(query), self.points(source));
        let idx = self.g.temp(format!("{name}.knn"), [batch, nq, k], DType::U32);
        let dist2 = self.f32(&format!("{name}.knn_d2"), [batch, nq, k]);
        self.push(Knn { query, source, idx, dist2, batch, nq, ns, k });
        (idx, dist2)
    }

    /// `x W + b` (`relu`: then ReLU) over every row of `x [b, r, cin]`, with `W [cin][cout]`.
    fn matmul(&mut self, x: T, w: Vec<f32>, b: Option<Vec<f32>>, cout: usize, relu: bool, name: &str) -> T {
        let [batch, r, cin] = self.shape(x);
        debug_assert_eq!(w.len(), cin * cout, "{name}");
        let wt = self.g.const_shaped(format!("{name}.w"), [1, cin, cout], w);
        let bt = b.map(|b| self.g.const_f32(format!("{name}.b"), b));
        let out = self.f32(name, [batch, r, cout]);
        self.push(Matmul { x, w: wt, bias: bt, out, rows: batch * r, cin, cout, relu, pool_k: None });
        out
    }

    /// Channel concatenation of tensors with the same batch and rows.
    fn concat(&mut self, parts: &[T], name: &str) -> T {
        if parts.len() == 1 {
            return parts[0];
        }
        let [batch, r, _] = self.shape(parts[0]);
        debug_assert!(parts.iter().all(|&p| self.shape(p)[..2] == [batch, r]), "{name}: parts differ in batch or rows");
        let parts: Vec<(T, usize)> = parts.iter().map(|&p| (p, self.ch(p))).collect();
        let c = parts.iter().map(|p| p.1).sum();
        let out = self.f32(name, [batch, r, c]);
        self.push(Concat { parts, out, rows: batch * r });
        out
    }

    /// Layers `layers` (conv + BN + ReLU each) over `x [b, q * k, c]`, the
    /// last one fused with a max over each group of `k` rows (the set conv /
    /// upconv pooling) into `[b, q, cout]`, so the widest per-neighbour
    /// tensor is never written.
    fn chain_pool(&mut self, x: T, k: usize, scope: &str, layers: &[&str], name: &str) -> Result<T> {
        let (last, rest) = layers.split_last().expect("at least one layer");
        let x = self.chain(x, scope, rest)?;
        let [batch, r, c] = self.shape(x);
        let conv = self.conv(&format!("{scope}.{last}"), c)?;
        let wt = self.g.const_shaped(format!("{scope}.{last}.w"), [1, c, conv.cout], conv.w);
        let bt = self.g.const_f32(format!("{scope}.{last}.b"), conv.b);
        let out = self.f32(name, [batch, r / k, conv.cout]);
        let rows = batch * r;
        self.push(Matmul { x, w: wt, bias: Some(bt), out, rows, cin: c, cout: conv.cout, relu: true, pool_k: Some(k) });
        Ok(out)
    }

    /// Layers `layers` (conv + BN + ReLU each) after an already computed first layer.
    fn chain(&mut self, mut x: T, scope: &str, layers: &[&str]) -> Result<T> {
        for l in layers {
            let conv = self.conv(&format!("{scope}.{l}"), self.ch(x))?;
            x = self.matmul(x, conv.w, Some(conv.b), conv.cout, true, &format!("{scope}.{l}"));
        }
        Ok(x)
    }

    /// `relu(a[q] + p[idx[q][j]] (+ |x_s - x_q| w_n))` for every pair: `a [b, nq, c]`,
    /// `p [b, ns, c]`, `idx [b, nq, k]` → `[b, nq * k, c]`.
    fn pairs(&mut self, a: T, p: T, idx: T, norm: Option<(T, T, Vec<f32>)>, name: &str) -> T {
        let ([batch, nq, c], ns, k) = (self.shape(a), self.points(p), self.ch(idx));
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
        let out = self.f32(name, [batch, nq * k, c]);
        self.push(PairLinear { a, p, idx, norm, out, shape });
        out
    }

    /// Rows of `src [b, ns, c]` picked by `idx [b, nq, k]`: `[b, nq * k, c]`.
    fn gather_rows(&mut self, src: T, idx: T, name: &str) -> T {
        let ([batch, ns, c], [_, nq, k]) = (self.shape(src), self.shape(idx));
        let shape = GatherShape { batch: batch as u32, ns: ns as u32, nq: nq as u32, k: k as u32, c: c as u32 };
        let out = self.f32(name, [batch, nq * k, c]);
        self.push(Gather { src, idx, out, shape });
        out
    }

    /// Set conv layer: for each centre its K nearest source points,
    /// `MLP((x_k - x_c) ⊕ f_k)`, max-pooled over K. `feat = None`: zero features.
    /// Narrow MLPs run as one `pair_mlp_pool`, others as `pair_linear` and
    /// matmuls, the last fused with the pooling.
    pub fn set_conv(&mut self, scope: &str, xyz: T, feat: Option<T>, centres: T, k: usize, name: &str) -> Result<T> {
        let fc = feat.map_or(3, |f| self.ch(f));
        let c0 = self.conv(&format!("{scope}.conv0"), 3 + fc)?;
        let (idx, _) = self.knn(centres, xyz, k, scope);
        // Per source point: [x_k ⊕ f_k] W + b; per centre: -x_c W_x.
        let p = match feat {
            Some(f) => {
                let src = self.concat(&[xyz, f], &format!("{scope}.src"));
                self.matmul(src, c0.w.clone(), Some(c0.b.clone()), c0.cout, false, &format!("{scope}.p"))
            }
            None => self.matmul(xyz, rows(&c0, 0..3), Some(c0.b.clone()), c0.cout, false, &format!("{scope}.p")),
        };
        let neg_wx: Vec<f32> = rows(&c0, 0..3).iter().map(|v| -v).collect();
        let a = self.matmul(centres, neg_wx, None, c0.cout, false, &format!("{scope}.a"));
        let [batch, nq, _] = self.shape(centres);
        let c1 = self.conv(&format!("{scope}.conv1"), c0.cout)?;
        let c2 = self.conv(&format!("{scope}.conv2"), c1.cout)?;
        if pair_mlp_pool::fits(c0.cout, c1.cout, c2.cout) {
            // Narrow layers (sa1 layers 0 and 1): the whole MLP and the pooling
            // in one kernel, no per-neighbour tensor (same values).
            let out = self.f32(name, [batch, nq, c2.cout]);
            let ns = self.points(xyz);
            let weights = pair_mlp_pool::pack(&c1.w, &c1.b, &c2.w, &c2.b);
            let widths = [c0.cout, c1.cout, c2.cout];
            // Profiled as the layer (its output is named for the next level).
            self.g.push(scope.to_string(), PairMlpPool { a, p, idx, out, batch, nq, ns, k, widths, weights });
            return Ok(out);
        }
        let pair_bytes = batch * nq * k * c0.cout * 4;
        if batch == 2 && pair_bytes > SPLIT_PAIR_BYTES && !self.debug {
            // One cloud at a time: the per-neighbour tensors of the second
            // reuse the first's memory (kitti layer 0: 2 x 33.5 MB -> 2 x 16.8 MB).
            let mut pooled = Vec::new();
            for i in 0..2 {
                let tag = format!("{scope}.cloud{i}");
                let (a, p, idx) = (
                    self.slice_cloud(a, i, &format!("{tag}.a")),
                    self.slice_cloud(p, i, &format!("{tag}.p")),
                    self.slice_cloud(idx, i, &format!("{tag}.idx")),
                );
                let h = self.pairs(a, p, idx, None, &format!("{tag}.conv0"));
                pooled.push(self.chain_pool(h, k, scope, &["conv1", "conv2"], &format!("{tag}.pooled"))?);
            }
            return Ok(self.stack(&pooled, name));
        }
        let h = self.pairs(a, p, idx, None, &format!("{scope}.conv0"));
        self.chain_pool(h, k, scope, &["conv1", "conv2"], name)
    }

    /// FPS `m` of the points of `xyz`, then a set conv with those centres over
    /// all of them. Returns the sampled coordinates and the layer's features.
    pub fn fps_set_conv(&mut self, scope: &str, xyz: T, feat: T, m: usize, k: usize, level: &str) -> Result<(T, T)> {
        let [batch, n, _] = self.shape(xyz);
        let idx = self.g.temp(format!("fps.{level}"), [batch, m, 1], DType::U32);
        self.push(Fps { xyz, out: idx, batch, n, m });
        self.last_fps = Some(idx);
        if batch == 2 {
            self.first(idx, &format!("fps.pc1.{level}"));
            self.second(idx, &format!("fps.pc2.{level}"));
        }
        let sampled = self.gather_rows(xyz, idx, &format!("xyz.{level}"));
        if batch == 1 {
            self.output(format!("xyz.{level}"), sampled);
        }
        let f = self.set_conv(scope, xyz, Some(feat), sampled, k, &format!("feat.{level}"))?;
        Ok((sampled, f))
    }

    /// Attentive cost volume (NETWORK.md `cost_volume`), batch 1: PC1 points
    /// `x1` with features `f1`, PC2 points `x2` with `f2`; M and K neighbours.
    #[allow(clippy::too_many_arguments)] // the CV's own arguments, as in NETWORK.md
    pub fn cost_volume(&mut self, scope: &str, x1: T, f1: T, x2: T, f2: T, m: usize, k: usize, name: &str) -> Result<T> {
        let (n1, c1, c2) = (self.points(x1), self.ch(f1), self.ch(f2));
        // First attention, over the K nearest PC2 points of every PC1 point.
        let (idx_k, _) = self.knn(x1, x2, k, &format!("{scope}.pc2"));
        let cv0 = self.conv(&format!("{scope}.CV_0"), 10 + c1 + c2)?;
        let o = cv0.cout;
        // v = x_m ⊕ y_k ⊕ (y_k - x_m) ⊕ |y_k - x_m|, then f_m ⊕ g_k.
        let (wx, wy, wd) = (rows(&cv0, 0..3), rows(&cv0, 3..6), rows(&cv0, 6..9));
        let wn = rows(&cv0, 9..10);
        let s1 = self.concat(&[x1, f1], &format!("{scope}.src1"));
        let s2 = self.concat(&[x2, f2], &format!("{scope}.src2"));
        let w_a = stack(&[combine(&wx, &wd, -1.0), rows(&cv0, 10..10 + c1)]);
        let w_p = stack(&[combine(&wy, &wd, 1.0), rows(&cv0, 10 + c1..10 + c1 + c2)]);
        let a = self.matmul(s1, w_a, Some(cv0.b.clone()), o, false, &format!("{scope}.CV_0.a"));
        let p = self.matmul(s2, w_p, None, o, false, &format!("{scope}.CV_0.p"));
        let h0 = self.pairs(a, p, idx_k, Some((x1, x2, wn)), &format!("{scope}.CV_0"));
        let h = self.chain(h0, scope, &["CV_1", "CV_2"])?;
        let c = self.ch(h);
        // XYZ1(v): one conv 10 -> c over the same pair geometry.
        let xz = self.conv(&format!("{scope}.CV_xyz"), 10)?;
        let (vx, vy, vd, vn) = (rows(&xz, 0..3), rows(&xz, 3..6), rows(&xz, 6..9), rows(&xz, 9..10));
        let a = self.matmul(x1, combine(&vx, &vd, -1.0), Some(xz.b.clone()), xz.cout, false, &format!("{scope}.CV_xyz.a"));
        let p = self.matmul(x2, combine(&vy, &vd, 1.0), None, xz.cout, false, &format!("{scope}.CV_xyz.p"));
        let xyz1 = self.pairs(a, p, idx_k, Some((x1, x2, vn)), &format!("{scope}.CV_xyz"));
        let cat = self.concat(&[xyz1, h], &format!("{scope}.sum_CV.in"));
        let logits = self.chain(cat, scope, &["sum_CV_0", "sum_CV_1"])?;
        let lc = self.ch(logits);
        if lc != c {
            return Err(Error::Weights(format!("{scope}: mlp2 ends with {lc} channels, mlp1 with {c}")));
        }
        let e = self.f32(&format!("{scope}.e"), [1, n1, c]);
        self.push(Attention { logits, values: h, out: e, g: n1, k, c });

        // Second attention, over the M nearest PC1 points (itself included).
        let (idx_m, _) = self.knn(x1, x1, m, &format!("{scope}.pc1"));
        let xe = self.conv(&format!("{scope}.sum_xyz_encoding"), 10)?;
        let (ux, um, ud, un) = (rows(&xe, 0..3), rows(&xe, 3..6), rows(&xe, 6..9), rows(&xe, 9..10));
        let a = self.matmul(x1, combine(&ux, &ud, -1.0), Some(xe.b.clone()), xe.cout, false, &format!("{scope}.sxe.a"));
        let p = self.matmul(x1, combine(&um, &ud, 1.0), None, xe.cout, false, &format!("{scope}.sxe.p"));
        let xyz2 = self.pairs(a, p, idx_m, Some((x1, x1, un)), &format!("{scope}.sum_xyz_encoding"));
        let self_idx: Vec<u32> = (0..n1 as u32).flat_map(|i| std::iter::repeat_n(i, m)).collect();
        let self_idx = self.g.const_u32(format!("{scope}.self_idx"), [1, n1, m], self_idx);
        let fi = self.gather_rows(f1, self_idx, &format!("{scope}.f_i"));
        let em = self.gather_rows(e, idx_m, &format!("{scope}.e_m"));
        let cat = self.concat(&[xyz2, fi, em], &format!("{scope}.sum_cost_volume.in"));
        let logits = self.chain(cat, scope, &["sum_cost_volume_0", "sum_cost_volume_1"])?;
        let out = self.f32(name, [1, n1, c]);
        self.push(Attention { logits, values: em, out, g: n1, k: m, c });
        self.output(name, out);
        Ok(out)
    }

    /// Set upconv: for each dense point (`xd` with features `fd`) its K nearest
    /// sparse points (`xs` with `fs`), `MLP(g_sparse ⊕ (x_sparse - x_dense))`,
    /// max-pool, `⊕ f_dense`, MLP2.
    #[allow(clippy::too_many_arguments)] // the UP's own arguments, as in NETWORK.md
    pub fn set_upconv(&mut self, scope: &str, xd: T, fd: T, xs: T, fs: T, k: usize, name: &str) -> Result<T> {
        let cs = self.ch(fs);
        let (idx, _) = self.knn(xd, xs, k, scope);
        let c0 = self.conv(&format!("{scope}.conv0"), cs + 3)?;
        let src = self.concat(&[fs, xs], &format!("{scope}.src"));
        let p = self.matmul(src, c0.w.clone(), Some(c0.b.clone()), c0.cout, false, &format!("{scope}.p"));
        let neg_wx: Vec<f32> = rows(&c0, cs..cs + 3).iter().map(|v| -v).collect();
        let a = self.matmul(xd, neg_wx, None, c0.cout, false, &format!("{scope}.a"));
        let h = self.pairs(a, p, idx, None, &format!("{scope}.conv0"));
        let pooled = self.chain_pool(h, k, scope, &["conv1", "conv2"], &format!("{scope}.pooled"))?;
        let cat = self.concat(&[pooled, fd], &format!("{scope}.post.in"));
        let out = self.chain(cat, scope, &["post-conv0"])?;
        self.output(name, out);
        Ok(out)
    }

    /// 3-NN inverse-squared-distance interpolation of `feats` from the points `xs` onto `xq`.
    pub fn interpolate(&mut self, xq: T, xs: T, feats: T, name: &str) -> Result<T> {
        let ([batch, nq, _], ns, c) = (self.shape(xq), self.points(xs), self.ch(feats));
        let (idx, dist2) = self.knn(xq, xs, 3, name);
        let out = self.f32(name, [batch, nq, c]);
        self.push(Interp3 { idx, dist2, feats, out, batch, nq, ns, c });
        Ok(out)
    }

    /// MLP (conv + BN + ReLU per layer) over a channel concatenation of `parts`.
    pub fn mlp(&mut self, scope: &str, layers: &[&str], parts: &[T], name: &str) -> Result<T> {
        let mut x = self.concat(parts, &format!("{name}.in"));
        for l in layers {
            let s = if scope.is_empty() { l.to_string() } else { format!("{scope}.{l}") };
            let conv = self.conv(&s, self.ch(x))?;
            x = self.matmul(x, conv.w, Some(conv.b), conv.cout, true, &s);
        }
        self.output(name, x);
        Ok(x)
    }

    /// `MLP[...]` of a `*_finer` scope: `conv_predictor0..2`.
    pub fn finer(&mut self, scope: &str, parts: &[T], name: &str) -> Result<T> {
        self.mlp(scope, &["conv_predictor0", "conv_predictor1", "conv_predictor2"], parts, name)
    }

    /// A flow head: Linear (conv with bias, no BN, no ReLU) to 3 channels.
    pub fn linear(&mut self, scope: &str, x: T) -> Result<T> {
        let conv = self.conv(scope, self.ch(x))?;
        Ok(self.matmul(x, conv.w, Some(conv.b), conv.cout, false, scope))
    }

    /// `a + b`, elementwise (warping: points + flow).
    pub fn add(&mut self, a: T, b: T, name: &str) -> T {
        let shape = self.shape(a);
        debug_assert_eq!(shape, self.shape(b), "{name}");
        let out = self.f32(name, shape);
        let n = self.g.tensors[a].len;
        self.push(Add { a, b, out, n });
        out
    }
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
