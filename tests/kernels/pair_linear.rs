use halflow::kernels::pair_linear::{pair_linear, pair_linear_cpu, PairLinearShape};

use crate::{gpu, max_abs_diff, random_f32, random_idx};

fn check(s: PairLinearShape, seed: u64) {
    let g = gpu();
    let (b, nq, ns, k, c) = (s.batch as usize, s.nq as usize, s.ns as usize, s.k as usize, s.c as usize);
    let a = random_f32(seed, b * nq * c, -2.0, 2.0);
    let p = random_f32(seed + 1, b * ns * c, -2.0, 2.0);
    let idx = random_idx(seed + 2, b * nq * k, s.ns);
    let xq = random_f32(seed + 3, b * nq * 3, -3.0, 3.0);
    let xs = random_f32(seed + 4, b * ns * 3, -3.0, 3.0);
    let wn = random_f32(seed + 5, c, -1.0, 1.0);
    let bufs: Vec<_> = [&a, &p, &xq, &xs, &wn].iter().map(|v| g.upload("in", v)).collect();
    let bidx = g.upload("idx", &idx);
    let n = b * nq * k * c;
    let out = g.upload("out", &vec![f32::NAN; n + 1]);
    let norm = s.with_norm.then_some((&bufs[2], &bufs[3], &bufs[4]));
    let step = pair_linear(g, s, &bufs[0], &bufs[1], &bidx, norm, &out).unwrap();
    g.run(&[&step]).unwrap();
    let got: Vec<f32> = g.read(&out, n + 1).unwrap();
    let want = pair_linear_cpu(s, &a, &p, &idx, s.with_norm.then_some((&xq[..], &xs[..], &wn[..])));
    // Same operations in the same order; only sqrt or a fused multiply-add may differ.
    let d = max_abs_diff(&got[..n], &want);
    assert!(d <= 1e-5, "pair_linear {s:?}: max |d| {d}");
    assert!(got[n].is_nan(), "pair_linear {s:?} wrote past the end");
}

#[test]
fn pair_linear_small_and_awkward() {
    check(PairLinearShape { batch: 1, nq: 1, ns: 1, k: 1, c: 1, relu: false, with_norm: false }, 1);
    check(PairLinearShape { batch: 1, nq: 5, ns: 7, k: 3, c: 6, relu: true, with_norm: true }, 2);
    check(PairLinearShape { batch: 2, nq: 9, ns: 4, k: 6, c: 131, relu: true, with_norm: false }, 3);
    check(PairLinearShape { batch: 2, nq: 3, ns: 11, k: 5, c: 3, relu: false, with_norm: true }, 4);
}

#[test]
fn pair_linear_cost_volume_size() {
    // Level-2 cost volume, first layer: 2 x 256 x 4 queries, K = 32, 256 channels.
    check(PairLinearShape { batch: 1, nq: 1024, ns: 256, k: 32, c: 256, relu: true, with_norm: true }, 10);
    // Pairs up to 2 x 2048 x 32 with 160 channels: 81,920 workgroups (2-D fold).
    check(PairLinearShape { batch: 2, nq: 2048, ns: 2048, k: 32, c: 160, relu: false, with_norm: true }, 11);
}

#[test]
fn pair_linear_requires_norm_buffers_when_asked() {
    let g = gpu();
    let buf = g.storage("buf", 1024);
    let s = PairLinearShape { batch: 1, nq: 2, ns: 2, k: 2, c: 4, relu: false, with_norm: true };
    assert!(pair_linear(g, s, &buf, &buf, &buf, None, &buf).is_err());
    let short = g.storage("short", 8);
    let err = pair_linear(g, PairLinearShape { with_norm: false, ..s }, &buf, &buf, &buf, None, &short).err().unwrap();
    assert!(err.to_string().contains("pair_linear out"), "{err}");
}
