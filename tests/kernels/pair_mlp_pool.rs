use halflow::kernels::pair_mlp_pool::{fits, pack, pair_mlp_pool, pair_mlp_pool_cpu, PairMlpPoolShape};

use crate::{gpu, max_abs_diff, random_f32, random_idx};

fn check(s: PairMlpPoolShape, seed: u64) {
    let g = gpu();
    let (b, nq, ns, k) = (s.batch as usize, s.nq as usize, s.ns as usize, s.k as usize);
    let (c0, c1, c2) = (s.c0 as usize, s.c1 as usize, s.c2 as usize);
    let a = random_f32(seed, b * nq * c0, -2.0, 2.0);
    let p = random_f32(seed + 1, b * ns * c0, -2.0, 2.0);
    let idx = random_idx(seed + 2, b * nq * k, s.ns);
    let weights = pack(
        &random_f32(seed + 3, c0 * c1, -0.5, 0.5),
        &random_f32(seed + 4, c1, -0.2, 0.2),
        &random_f32(seed + 5, c1 * c2, -0.5, 0.5),
        &random_f32(seed + 6, c2, -0.2, 0.2),
    );
    let (ba, bp, bidx) = (g.upload("a", &a), g.upload("p", &p), g.upload("idx", &idx));
    let n = b * nq * c2;
    let out = g.upload("out", &vec![f32::NAN; n + 1]);
    let step = pair_mlp_pool(g, s, &ba, &bp, &bidx, &weights, &out).unwrap();
    g.run(&[&step]).unwrap();
    let got: Vec<f32> = g.read(&out, n + 1).unwrap();
    let want = pair_mlp_pool_cpu(s, &a, &p, &idx, &weights);
    // The same sums in the same order as the three kernels' references.
    let d = max_abs_diff(&got[..n], &want);
    assert!(d <= 1e-5, "pair_mlp_pool {s:?}: max |d| {d}");
    assert!(got[n].is_nan(), "pair_mlp_pool {s:?} wrote past the end");
}

#[test]
fn pair_mlp_pool_matches_the_three_kernels() {
    // Odd counts: a partial workgroup, one neighbour, one source.
    check(PairMlpPoolShape { batch: 1, nq: 1, ns: 1, k: 1, c0: 4, c1: 4, c2: 4 }, 1);
    check(PairMlpPoolShape { batch: 2, nq: 67, ns: 13, k: 5, c0: 8, c1: 12, c2: 20 }, 2);
    // The sa1 layers: kitti layer 0 (one cloud) and layer 1.
    check(PairMlpPoolShape { batch: 1, nq: 4096, ns: 16384, k: 64, c0: 16, c1: 16, c2: 32 }, 3);
    check(PairMlpPoolShape { batch: 2, nq: 1024, ns: 4096, k: 64, c0: 32, c1: 32, c2: 64 }, 4);
}

#[test]
fn pair_mlp_pool_takes_only_what_fits() {
    assert!(fits(16, 16, 32) && fits(32, 32, 64));
    assert!(!fits(64, 64, 128) && !fits(16, 18, 32) && !fits(32, 32, 68) && !fits(0, 4, 4));
    let g = gpu();
    let buf = g.storage("buf", 1 << 16);
    let s = PairMlpPoolShape { batch: 1, nq: 2, ns: 2, k: 2, c0: 4, c1: 4, c2: 4 };
    let err = pair_mlp_pool(g, s, &buf, &buf, &buf, &[0.0; 3], &buf).err().unwrap();
    assert!(err.to_string().contains("3 weights"), "{err}");
    let short = g.storage("short", 8);
    let err = pair_mlp_pool(g, s, &buf, &buf, &buf, &[0.0; 40], &short).err().unwrap();
    assert!(err.to_string().contains("pair_mlp_pool out"), "{err}");
}
