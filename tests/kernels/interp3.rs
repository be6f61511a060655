use halflow::kernels::interp3::{interp3, interp3_cpu, Interp3Shape};
use halflow::kernels::knn::knn_cpu;

use crate::{gpu, max_abs_diff, random_f32, random_idx};

fn check(s: Interp3Shape, idx: &[u32], dist2: &[f32], feats: &[f32]) {
    let g = gpu();
    let (bi, bd, bf) = (g.upload("idx", idx), g.upload("dist2", dist2), g.upload("feats", feats));
    let n_out = (s.batch * s.nq * s.c) as usize;
    let out = g.upload("out", &vec![f32::NAN; n_out]);
    let step = interp3(g, s, &bi, &bd, &bf, &out).unwrap();
    g.run(&[&step]).unwrap();
    let got: Vec<f32> = g.read(&out, n_out).unwrap();
    let want = interp3_cpu(idx, dist2, feats, s.batch as usize, s.nq as usize, s.ns as usize, s.c as usize);
    let scale = want.iter().fold(1.0f32, |a, v| a.max(v.abs()));
    let diff = max_abs_diff(&got, &want);
    assert!(diff <= 1e-6 * scale, "{s:?}: max diff {diff} (scale {scale})");
}

/// Real 3-NN inputs: neighbours of `nq` queries among `ns` sources from the CPU kNN.
fn real(seed: u64, s: Interp3Shape) {
    let (b, nq, ns) = (s.batch as usize, s.nq as usize, s.ns as usize);
    let q = random_f32(seed, b * nq * 3, -5.0, 5.0);
    let mut src = random_f32(seed + 1, b * ns * 3, -5.0, 5.0);
    src[..3].copy_from_slice(&q[..3]); // one exact hit: d = 0, weight clamped at 1e10
    let (idx, d2) = knn_cpu(&q, &src, b, nq, ns, 3).unwrap();
    check(s, &idx, &d2, &random_f32(seed + 2, b * ns * s.c as usize, -3.0, 3.0));
}

#[test]
fn interp3_real_sizes() {
    real(90, Interp3Shape { batch: 1, nq: 256, ns: 64, c: 3 }); // coarse_l2
    real(91, Interp3Shape { batch: 1, nq: 1024, ns: 256, c: 3 }); // coarse_l1
    real(92, Interp3Shape { batch: 2, nq: 2048, ns: 1024, c: 128 }); // fa_layer4 (ft3d)
    real(93, Interp3Shape { batch: 1, nq: 4096, ns: 1024, c: 128 }); // fa_layer4 (kitti)
}

#[test]
fn interp3_edge_cases() {
    // Equal distances (plain mean), all-zero distances (clamped, still a mean), one source.
    let s = Interp3Shape { batch: 2, nq: 5, ns: 7, c: 4 };
    let idx = random_idx(94, 30, 7);
    let feats = random_f32(95, 2 * 7 * 4, -1.0, 1.0);
    check(s, &idx, &[2.0; 30], &feats);
    check(s, &idx, &[0.0; 30], &feats);
    check(s, &idx, &random_f32(96, 30, 0.0, 1e-6), &feats);
    check(Interp3Shape { batch: 1, nq: 3, ns: 1, c: 1 }, &[0; 9], &[0.5, 1.0, 2.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0], &[4.0]);
}

#[test]
fn interp3_rejects_short_buffers() {
    let g = gpu();
    let small = g.storage("small", 16);
    let big = g.storage("big", 1 << 16);
    let s = Interp3Shape { batch: 1, nq: 10, ns: 10, c: 8 };
    let err = interp3(g, s, &big, &big, &small, &big).err().expect("short buffers must be refused");
    assert!(err.to_string().contains("interp3 feats"), "{err}");
}
