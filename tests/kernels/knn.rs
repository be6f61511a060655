use halflow::kernels::dist2;
use halflow::kernels::knn::{knn, knn_cpu, knn_loop_bound, knn_splits, KnnShape};
use halflow::rng::SplitMix64;

use halflow::gpu::Gpu;

use crate::{gpu, portable_gpu, random_f32};

/// Relative gap under which a GPU with fused multiply-add may order two sources
/// differently from the CPU (exact ties must still go to the lower index).
const NEAR_TIE: f32 = 1e-5;

/// The kernel on the default device, checked bit for bit against the portable variant.
fn run_knn(s: KnnShape, query: &[f32], source: &[f32]) -> (Vec<u32>, Vec<f32>) {
    let got = run_knn_on(gpu(), s, query, source);
    let portable = run_knn_on(portable_gpu(), s, query, source);
    assert_eq!(got.0, portable.0, "{s:?}: subgroup and portable kernels pick different sources");
    let same = got.1.iter().zip(&portable.1).all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "{s:?}: subgroup and portable kernels give different distances");
    got
}

fn run_knn_on(g: &Gpu, s: KnnShape, query: &[f32], source: &[f32]) -> (Vec<u32>, Vec<f32>) {
    let (bq, bs) = (g.upload("query", query), g.upload("source", source));
    let n_out = (s.batch * s.nq * s.k) as usize;
    // Sentinel fills: a slot the kernel never wrote cannot pass.
    let bi = g.upload("idx", &vec![0xDEAD_BEEFu32; n_out]);
    let bd = g.upload("dist2", &vec![-1.0f32; n_out]);
    let steps = knn(g, s, &bq, &bs, &bi, &bd).unwrap();
    g.run(&steps.iter().collect::<Vec<_>>()).unwrap();
    (g.read(&bi, n_out).unwrap(), g.read(&bd, n_out).unwrap())
}

/// Checks one output row against the reference row of the same query.
fn check_row(s: KnnShape, row: usize, query: &[f32], source: &[f32], got: (&[u32], &[f32]), want: (&[u32], &[f32])) {
    let b = row / s.nq as usize;
    let q = &query[row * 3..row * 3 + 3];
    let src = |i: u32| &source[(b * s.ns as usize + i as usize) * 3..][..3];
    for r in 0..s.k as usize {
        let (gi, gd) = (got.0[r], got.1[r]);
        assert!(gi < s.ns, "{s:?} row {row} rank {r}: index {gi:#x} out of range");
        let exact = dist2(q, src(gi));
        assert!((gd - exact).abs() <= NEAR_TIE * exact, "{s:?} row {row} rank {r}: dist2 {gd} but source {gi} is at {exact}");
        if gi != want.0[r] {
            let (wd, gap) = (want.1[r], (exact - want.1[r]).abs());
            assert!(
                gap > 0.0 && gap <= NEAR_TIE * wd,
                "{s:?} row {row} rank {r}: got source {gi} at {exact}, want {} at {wd} (exact ties go to the lower index)",
                want.0[r]
            );
        }
    }
    for r in 1..s.k as usize {
        assert!(got.1[r - 1] <= got.1[r], "{s:?} row {row}: not sorted at rank {r}");
        assert_ne!(got.0[r - 1], got.0[r], "{s:?} row {row}: repeated index");
    }
}

/// GPU against the CPU reference on every row, or on `sample` rows when the
/// reference would be slow (then every row is still checked for order and distances).
fn check(s: KnnShape, query: &[f32], source: &[f32], sample: Option<&[usize]>) {
    let (gi, gd) = run_knn(s, query, source);
    let k = s.k as usize;
    let (ns, nq) = (s.ns as usize, s.nq as usize);
    let rows: Vec<usize> = match sample {
        Some(r) => r.to_vec(),
        None => (0..(s.batch as usize * nq)).collect(),
    };
    for &row in &rows {
        let b = row / nq;
        let (wi, wd) = knn_cpu(&query[row * 3..row * 3 + 3], &source[b * ns * 3..(b + 1) * ns * 3], 1, 1, ns, k).unwrap();
        check_row(s, row, query, source, (&gi[row * k..][..k], &gd[row * k..][..k]), (&wi, &wd));
    }
    if sample.is_some() {
        for row in 0..s.batch as usize * nq {
            let (i, d) = (&gi[row * k..][..k], &gd[row * k..][..k]);
            check_row(s, row, query, source, (i, d), (i, d));
        }
    }
}

/// Random clouds where the queries in `planted` get `per` sources placed just next to
/// them at the END of the source list (a kernel that stops early misses them).
fn planted_clouds(seed: u64, s: KnnShape, planted: &[usize], per: usize) -> (Vec<f32>, Vec<f32>) {
    let query = random_f32(seed, (s.batch * s.nq * 3) as usize, -10.0, 10.0);
    let mut source = random_f32(seed + 1, (s.batch * s.ns * 3) as usize, -10.0, 10.0);
    let mut r = SplitMix64::new(seed + 2);
    for b in 0..s.batch as usize {
        let mut slot = (b + 1) * s.ns as usize; // fill backwards from the cloud's last source
        for &q in planted {
            let row = b * s.nq as usize + q;
            for _ in 0..per {
                slot -= 1;
                for c in 0..3 {
                    source[slot * 3 + c] = query[row * 3 + c] + 1e-3 * (r.next_f64() as f32 - 0.5);
                }
            }
        }
    }
    (query, source)
}

fn sample_rows(seed: u64, total: usize, count: usize, must: &[usize]) -> Vec<usize> {
    let mut r = SplitMix64::new(seed);
    let mut rows: Vec<usize> = must.to_vec();
    rows.extend((0..count).map(|_| r.below(total as u64) as usize));
    rows
}

#[test]
fn knn_ft3d_layer_sizes() {
    // layer1 grouping (1024 centres in 2048 points, K = 24): every row against the reference.
    let s = KnnShape { batch: 2, nq: 1024, ns: 2048, k: 24 };
    let (q, src) = planted_clouds(40, s, &[0, 1023], 3);
    check(s, &q, &src, None);
    // layer0 (2048 centres in 8192 points, K = 32).
    let s = KnnShape { batch: 2, nq: 2048, ns: 8192, k: 32 };
    let planted = [0, 1, 2047];
    let (q, src) = planted_clouds(41, s, &planted, 5);
    let must: Vec<usize> = planted.iter().flat_map(|&p| [p, 2048 + p]).collect();
    check(s, &q, &src, Some(&sample_rows(42, 4096, 300, &must)));
    // Small levels: 16 of 64, 8 of 16, 3-NN interpolation.
    let s = KnnShape { batch: 2, nq: 256, ns: 64, k: 16 };
    check(s, &random_f32(43, 2 * 256 * 3, -1.0, 1.0), &random_f32(44, 2 * 64 * 3, -1.0, 1.0), None);
    let s = KnnShape { batch: 2, nq: 64, ns: 16, k: 8 };
    check(s, &random_f32(45, 2 * 64 * 3, -1.0, 1.0), &random_f32(46, 2 * 16 * 3, -1.0, 1.0), None);
    let s = KnnShape { batch: 1, nq: 2048, ns: 1024, k: 3 };
    check(s, &random_f32(47, 2048 * 3, -1.0, 1.0), &random_f32(48, 1024 * 3, -1.0, 1.0), None);
}

#[test]
fn knn_split_sources_merge() {
    // ns = 8192 with K = 64 needs 2 slices per query; the planted neighbours sit in the last one.
    let s = KnnShape { batch: 2, nq: 300, ns: 8192, k: 64 };
    assert_eq!(knn_splits(s.ns, s.k).unwrap(), 2);
    let (q, src) = planted_clouds(50, s, &[0, 299], 40);
    check(s, &q, &src, None);
}

#[test]
fn knn_kitti_largest_k64_16384() {
    let s = KnnShape { batch: 1, nq: 16384, ns: 16384, k: 64 };
    assert_eq!(knn_splits(s.ns, s.k).unwrap(), 4);
    assert!(knn_loop_bound(s.ns, s.k, 4) < 65_535);
    let planted = [0, 5000, 16383];
    let (q, src) = planted_clouds(60, s, &planted, 20);
    check(s, &q, &src, Some(&sample_rows(61, 16384, 256, &planted)));
    // The planted neighbours (the last 3 x 20 sources) are found at the end of the list.
    let (gi, _) = run_knn(KnnShape { nq: 1, ..s }, &q[16383 * 3..], &src);
    assert!(gi[..20].iter().all(|&i| i >= 16384 - 60), "planted end sources missing: {:?}", &gi[..20]);
}

#[test]
fn knn_ties_go_to_the_lower_index() {
    // Every source at distance exactly 1 from the origin query.
    let axes = [[1.0f32, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]];
    let source: Vec<f32> = (0..600).flat_map(|i| axes[(i * 5) % 6]).collect();
    let s = KnnShape { batch: 1, nq: 2, ns: 600, k: 40 };
    let query = vec![0.0f32; 6];
    check(s, &query, &source, None);
    let (gi, _) = run_knn(s, &query, &source);
    assert_eq!(&gi[..40], &(0..40).collect::<Vec<u32>>()[..]);
    // Many duplicate sources and queries on a coarse integer grid (b = 2).
    let grid = |seed| -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        (0..2 * 3000 * 3).map(|_| r.below(4) as f32).collect()
    };
    let s = KnnShape { batch: 2, nq: 500, ns: 3000, k: 64 };
    let (q, src) = (grid(70), grid(71));
    check(s, &q[..2 * 500 * 3], &src, None);
    // Duplicates with 4 slices per query (merge must keep the tie rule across slices).
    let s = KnnShape { batch: 1, nq: 64, ns: 16384, k: 64 };
    let mut r = SplitMix64::new(72);
    let src: Vec<f32> = (0..16384 * 3).map(|_| r.below(3) as f32).collect();
    check(s, &src[..64 * 3], &src, None);
}

#[test]
fn knn_single_source_and_errors() {
    let s = KnnShape { batch: 2, nq: 3, ns: 1, k: 1 };
    check(s, &random_f32(80, 18, -1.0, 1.0), &random_f32(81, 6, -1.0, 1.0), None);
    let g = gpu();
    let buf = g.storage("buf", 1 << 16);
    for (s, what) in [
        (KnnShape { batch: 1, nq: 4, ns: 10, k: 11 }, "needs at least"),
        (KnnShape { batch: 1, nq: 4, ns: 10, k: 0 }, "needs at least"),
        (KnnShape { batch: 1, nq: 4, ns: 100, k: 65 }, "maximum"),
    ] {
        let err = knn(g, s, &buf, &buf, &buf, &buf).err().expect("bad K must be refused");
        assert!(err.to_string().contains(what), "{s:?}: {err}");
    }
    assert!(knn_cpu(&[0.0; 3], &[0.0; 3], 1, 1, 1, 2).is_err());
    let small = g.storage("small", 16);
    let err = knn(g, KnnShape { batch: 1, nq: 4, ns: 10, k: 2 }, &buf, &buf, &small, &buf).err().expect("short buffer");
    assert!(err.to_string().contains("knn idx"), "{err}");
}

#[test]
fn knn_histogram_bound_holds_at_extreme_scales() {
    // K >= 24 takes the histogram pass: distances below its first bin edge
    // (2^-18 m²) and above its last (2^14 m²) must still give exact lists.
    for (seed, scale) in [(41u64, 1e-4f32), (42, 300.0), (43, 1.0)] {
        let s = KnnShape { batch: 2, nq: 200, ns: 1500, k: 32 };
        let query: Vec<f32> = random_f32(seed, (s.batch * s.nq * 3) as usize, -1.0, 1.0).iter().map(|v| v * scale).collect();
        let source: Vec<f32> = random_f32(seed + 1, (s.batch * s.ns * 3) as usize, -1.0, 1.0).iter().map(|v| v * scale).collect();
        check(s, &query, &source, None);
    }
}

#[test]
fn knn_planted_at_end_of_uneven_slices() {
    // The planted nearest sources are the last few of odd-sized clouds (S = 1; then
    // S = 4 with a shorter last slice, K = 64 inserting by sweep). Queries per cloud
    // are no multiple of the workgroup size.
    for (s, per) in [
        (KnnShape { batch: 2, nq: 37, ns: 1027, k: 16 }, 3),
        (KnnShape { batch: 2, nq: 45, ns: 1025, k: 5 }, 1),
        (KnnShape { batch: 1, nq: 70, ns: 16383, k: 64 }, 2),
    ] {
        let (q, src) = planted_clouds(90 + s.ns as u64, s, &[0, s.nq as usize - 1], per);
        check(s, &q, &src, None);
    }
}

/// A LiDAR-like cloud: rings on a ground plane, dense near the sensor and
/// sparse far out, with a few vertical walls, shifted by `offset` (UTM-like
/// coordinates when large).
fn lidar_like(seed: u64, n: usize, offset: [f32; 3]) -> Vec<f32> {
    let mut r = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n * 3);
    for i in 0..n {
        let a = (r.next_f64() * std::f64::consts::TAU) as f32;
        let p = if i % 5 == 4 {
            // A wall 12 m out, 0-3 m high.
            [12.0 + 0.05 * r.next_f64() as f32, 20.0 * r.next_f64() as f32 - 10.0, 3.0 * r.next_f64() as f32]
        } else {
            let ring = 2.0 * 1.12f32.powi(r.below(40) as i32);
            [ring * a.cos(), ring * a.sin(), -1.7 + 0.02 * r.next_f64() as f32]
        };
        out.extend([p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]]);
    }
    out
}

#[test]
fn knn_grid_agrees_on_uneven_and_degenerate_clouds() {
    // Every case has enough sources for the grid search (tests/kernels/main.rs
    // runs it on lavapipe) and is checked bit for bit against the scan.
    let s = KnnShape { batch: 2, nq: 1024, ns: 4096, k: 64 };
    let src = [lidar_like(100, 4096, [0.0; 3]), lidar_like(101, 4096, [0.0; 3])].concat();
    let queries: Vec<f32> = src.iter().step_by(1).take(2 * 1024 * 3).copied().collect();
    check(s, &queries, &src, None);
    // The same far from the origin (a UTM easting / northing): rounding of the cell assignment.
    let far =
        [lidar_like(102, 4096, [512_345.0, 5_401_234.0, 310.0]), lidar_like(103, 4096, [512_345.0, 5_401_234.0, 310.0])].concat();
    check(KnnShape { k: 32, ..s }, &far[..2 * 1024 * 3], &far, None);
    // A flat cloud (z = 0 exactly), queries above, below and beyond it.
    let mut flat = random_f32(104, 2 * 2000 * 3, -20.0, 20.0);
    flat.iter_mut().skip(2).step_by(3).for_each(|z| *z = 0.0);
    let outside = random_f32(105, 2 * 300 * 3, -60.0, 60.0);
    check(KnnShape { batch: 2, nq: 300, ns: 2000, k: 24 }, &outside, &flat, None);
    // Every source at one point (ties everywhere: lowest indices), and two clusters 1e4 m apart.
    let same = vec![3.25f32; 1000 * 3];
    check(KnnShape { batch: 1, nq: 50, ns: 1000, k: 40 }, &random_f32(106, 150, 0.0, 5.0), &same, None);
    let mut two = random_f32(107, 1500 * 3, 0.0, 1.0);
    two.iter_mut().skip(3 * 750).step_by(3).for_each(|x| *x += 1e4);
    check(KnnShape { batch: 1, nq: 400, ns: 1500, k: 16 }, &random_f32(108, 400 * 3, -1.0, 1e4 + 1.0), &two, None);
}

#[test]
fn knn_grid_counting_pass_lists_the_same_at_large_k() {
    // K >= 48 counts first and then sweeps each lane's list only as far as the
    // most any lane counted under the threshold: ties everywhere (every source
    // at one point), clumps of duplicates of uneven size (lanes with uneven
    // shares), and K at the counting pass's lower edge.
    let same = vec![3.25f32; 1000 * 3];
    check(KnnShape { batch: 1, nq: 50, ns: 1000, k: 64 }, &random_f32(120, 150, 0.0, 5.0), &same, None);
    let centres = random_f32(121, 60 * 3, -10.0, 10.0);
    let clumps: Vec<f32> = (0..3000)
        .flat_map(|i| {
            let c = (i * i + 7 * i) % 60;
            [centres[3 * c], centres[3 * c + 1], centres[3 * c + 2]]
        })
        .collect();
    check(KnnShape { batch: 1, nq: 300, ns: 3000, k: 64 }, &random_f32(122, 900, -10.0, 10.0), &clumps, None);
    check(KnnShape { batch: 1, nq: 300, ns: 3000, k: 48 }, &clumps[..900], &clumps, None);
    let lidar = lidar_like(123, 4096, [0.0; 3]);
    check(KnnShape { batch: 1, nq: 1024, ns: 4096, k: 48 }, &lidar[..1024 * 3], &lidar, None);
}

#[test]
fn knn_grid_survives_non_finite_sources() {
    // A NaN and an infinite source in a cloud big enough for the grid: the grid
    // falls back to one cell, and both kernels give the same finite lists.
    let s = KnnShape { batch: 1, nq: 200, ns: 1200, k: 16 };
    let mut src = random_f32(110, 1200 * 3, -5.0, 5.0);
    src[3 * 17] = f32::NAN;
    src[3 * 900 + 1] = f32::INFINITY;
    let (gi, gd) = run_knn(s, &random_f32(111, 200 * 3, -5.0, 5.0), &src);
    assert!(gi.iter().all(|&i| i != 17 && i != 900 && i < 1200), "a non-finite source was listed");
    assert!(gd.iter().all(|d| d.is_finite()));
}
