use halflow::kernels::gather::{gather, gather_cpu, GatherShape};

use crate::{gpu, random_f32, random_idx};

fn check(s: GatherShape, seed: u64) {
    let g = gpu();
    let src = random_f32(seed, (s.batch * s.ns * s.c) as usize, -5.0, 5.0);
    let idx = random_idx(seed + 1, (s.batch * s.nq * s.k) as usize, s.ns);
    let (bs, bi) = (g.upload("src", &src), g.upload("idx", &idx));
    let n_out = (s.batch * s.nq * s.k * s.c) as usize;
    let out = g.storage("out", n_out as u64 * 4);
    let step = gather(g, s, &bs, &bi, &out).unwrap();
    g.run(&[&step]).unwrap();
    let got: Vec<f32> = g.read(&out, n_out).unwrap();
    let want = gather_cpu(s, &src, &idx);
    assert_eq!(got, want, "gather {s:?}");
}

#[test]
fn gather_rows_and_groups() {
    check(GatherShape { batch: 1, ns: 10, nq: 7, k: 1, c: 3 }, 1);
    check(GatherShape { batch: 2, ns: 100, nq: 30, k: 16, c: 35 }, 2);
    check(GatherShape { batch: 1, ns: 1, nq: 1, k: 1, c: 1 }, 3);
}

#[test]
fn gather_real_size_spans_folded_dispatch() {
    // Layer-1 grouping of the ft3d preset: 2 clouds x 1024 centres x 24 neighbours x 35 channels
    // = 1.7M outputs, more than 65,535 workgroups of 256 (exercises the 2-D fold).
    check(GatherShape { batch: 2, ns: 2048, nq: 1024, k: 24, c: 35 }, 4);
    check(GatherShape { batch: 2, ns: 8192, nq: 2048, k: 32, c: 200 }, 5);
}

#[test]
fn gather_rejects_short_buffers() {
    let g = gpu();
    let small = g.storage("small", 16);
    let s = GatherShape { batch: 1, ns: 10, nq: 10, k: 2, c: 3 };
    let err = gather(g, s, &small, &small, &small).err().expect("short buffers must be refused");
    assert!(err.to_string().contains("gather src"), "{err}");
}
