//! Matmul and the other MLP-side kernels on the default adapter (lavapipe
//! here), against a rayon CPU matmul on the same shapes; matmul also with
//! its operands in storage buffers (textures off) and with the portable kernel.
//! `cargo bench --bench kernels_mlp`; plain std::time: one warm-up, then the
//! median of several runs, each a full submit + wait.

use std::time::Instant;

use halflow::gpu::{Action, Gpu, GpuOptions, Step};
use halflow::kernels::{attention, elementwise, matmul, maxpool, pair_linear, pair_mlp_pool};
use halflow::rng::SplitMix64;
use rayon::prelude::*;

const RUNS: usize = 5;

fn random(seed: u64, n: usize) -> Vec<f32> {
    let mut r = SplitMix64::new(seed);
    (0..n).map(|_| r.next_f64() as f32 * 2.0 - 1.0).collect()
}

fn median_secs(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..RUNS)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[RUNS / 2]
}

fn gpu_secs(gpu: &Gpu, step: &Step) -> f64 {
    median_secs(|| gpu.run(&[step]).unwrap())
}

fn actions_secs(gpu: &Gpu, actions: &[Action]) -> f64 {
    median_secs(|| gpu.run_actions(actions).unwrap())
}

/// Rayon over blocks of rows, each block through the CPU reference loop.
fn cpu_matmul(x: &[f32], w: &[f32], b: &[f32], rows: usize, cin: usize, cout: usize) -> Vec<f32> {
    const BLOCK: usize = 64;
    let mut y = vec![0f32; rows * cout];
    y.par_chunks_mut(BLOCK * cout).zip(x.par_chunks(BLOCK * cin)).for_each(|(yb, xb)| {
        let r = xb.len() / cin;
        yb.copy_from_slice(&matmul::matmul_cpu(xb, w, Some(b), r, cin, cout, true));
    });
    y
}

/// Median seconds of `matmul` on `g` (its own copies of the operands).
fn matmul_secs(g: &Gpu, s: matmul::MatmulShape, x: &[f32], w: &[f32], b: &[f32]) -> f64 {
    let (cin, cout) = (s.cin as usize, s.cout as usize);
    let (bx, bw, bb) = (g.upload("x", x), g.upload("w", &matmul::pack_weights(w, cin, cout)), g.upload("b", b));
    let by = g.storage("y", s.rows as u64 * s.cout as u64 * 4);
    actions_secs(g, &matmul::matmul(g, s, &bx, matmul::Weights::Buffer(&bw), Some(&bb), &by).unwrap())
}

/// `ms GFLOP/s` of an optional variant, dashes without one.
fn column(t: Option<f64>, flop: f64) -> String {
    t.map_or("           -        -".to_string(), |t| format!("{:>12.2} {:>8.2}", t * 1e3, flop / t * 1e-9))
}

fn bench_matmul(gpu: &Gpu, buffers: Option<&Gpu>, portable: Option<&Gpu>) {
    // The network's largest matmuls (kitti; ft3d's are the same or smaller).
    // The narrow sa1 layers run in `pair_mlp_pool` (its own group below).
    let shapes = [
        (8192, 256, 256),
        (8192, 256, 128),
        (8192, 128, 128),
        (8192, 64, 64),
        (6144, 128, 128),
        (4096, 256, 256),
        (4096, 160, 256),
        (4096, 256, 128),
        (1536, 256, 256),
        (1024, 384, 256),
        (256, 768, 512),
    ];
    println!(
        "matmul (relu, bias)        GPU ms  GFLOP/s |  buffers ms GFLOP/s | portable ms GFLOP/s | CPU rayon ms  GFLOP/s ({} threads)",
        rayon::current_num_threads()
    );
    for (i, &(rows, cin, cout)) in shapes.iter().enumerate() {
        let x = random(i as u64, rows * cin);
        let w = random(100 + i as u64, cin * cout);
        let b = random(200 + i as u64, cout);
        let s = matmul::MatmulShape { rows: rows as u32, cin: cin as u32, cout: cout as u32, relu: true };
        let t_gpu = matmul_secs(gpu, s, &x, &w, &b);
        // The subgroup kernel on storage buffers and the portable kernel, on the same adapter.
        let t_buffers = buffers.map(|g| matmul_secs(g, s, &x, &w, &b));
        let t_portable = portable.map(|g| matmul_secs(g, s, &x, &w, &b));
        let t_cpu = median_secs(|| {
            std::hint::black_box(cpu_matmul(&x, &w, &b, rows, cin, cout));
        });
        let flop = 2.0 * (rows * cin * cout) as f64;
        println!(
            "{rows:>6} x {cin:>4} -> {cout:>4}    {:>8.2} {:>8.2} |{} |{} | {:>12.2} {:>8.2}",
            t_gpu * 1e3,
            flop / t_gpu * 1e-9,
            column(t_buffers, flop),
            column(t_portable, flop),
            t_cpu * 1e3,
            flop / t_cpu * 1e-9
        );
    }
}

/// One row of the memory-bound table: bytes read + written per run.
fn report(name: &str, secs: f64, bytes: usize) {
    println!("{name:<44} {:>8.3} ms {:>7.2} GB/s", secs * 1e3, bytes as f64 / secs * 1e-9);
}

fn bench_others(gpu: &Gpu) {
    println!("\nother kernels                                      ms    GB/s (bytes read + written)");
    // pair_linear: level-2 cost volume first layer (1024 queries x K=32, 256 ch) with norm.
    let s = pair_linear::PairLinearShape { batch: 1, nq: 1024, ns: 256, k: 32, c: 256, relu: true, with_norm: true };
    let (nq, ns, k, c) = (1024usize, 256usize, 32usize, 256usize);
    let bufs: Vec<_> = [nq * c, ns * c, nq * 3, ns * 3, c]
        .iter()
        .enumerate()
        .map(|(i, &n)| gpu.upload("in", &random(300 + i as u64, n)))
        .collect();
    let mut r = SplitMix64::new(7);
    let idx: Vec<u32> = (0..nq * k).map(|_| r.below(ns as u64) as u32).collect();
    let bidx = gpu.upload("idx", &idx);
    let out = gpu.storage("out", (nq * k * c * 4) as u64);
    let step = pair_linear::pair_linear(gpu, s, &bufs[0], &bufs[1], &bidx, Some((&bufs[2], &bufs[3], &bufs[4])), &out).unwrap();
    report("pair_linear 1024 x 32 x 256, norm", gpu_secs(gpu, &step), 4 * (nq * k * c * 3 + nq * k * 4));
    // Layer-0 sized without the norm: 2 x 2048 x 32 pairs, 16 channels.
    let s = pair_linear::PairLinearShape { batch: 2, nq: 2048, ns: 8192, k: 32, c: 16, relu: true, with_norm: false };
    let a = gpu.upload("a", &random(310, 2 * 2048 * 16));
    let p = gpu.upload("p", &random(311, 2 * 8192 * 16));
    let idx: Vec<u32> = (0..2 * 2048 * 32).map(|_| r.below(8192) as u32).collect();
    let bidx = gpu.upload("idx", &idx);
    let out = gpu.storage("out", (2 * 2048 * 32 * 16 * 4) as u64);
    let step = pair_linear::pair_linear(gpu, s, &a, &p, &bidx, None, &out).unwrap();
    report("pair_linear 2 x 2048 x 32 x 16", gpu_secs(gpu, &step), 4 * 2 * 2048 * 32 * (16 * 3 + 1));

    for &(g, k, c) in &[(4096usize, 32usize, 32usize), (2048, 24, 64), (512, 16, 128), (64, 16, 256)] {
        let x = gpu.upload("x", &random(400, g * k * c));
        let out = gpu.storage("out", (g * c * 4) as u64);
        let step = maxpool::maxpool(gpu, g as u32, k as u32, c as u32, &x, &out).unwrap();
        report(&format!("maxpool {g} x {k} x {c}"), gpu_secs(gpu, &step), 4 * (g * k * c + g * c));
    }
    for &(g, k, c) in &[(1024usize, 32usize, 128usize), (256, 4, 128), (1024, 6, 64)] {
        let l = gpu.upload("l", &random(500, g * k * c));
        let v = gpu.upload("v", &random(501, g * k * c));
        let out = gpu.storage("out", (g * c * 4) as u64);
        let step = attention::attention(gpu, g as u32, k as u32, c as u32, &l, &v, &out).unwrap();
        report(&format!("attention {g} x {k} x {c}"), gpu_secs(gpu, &step), 4 * (2 * g * k * c + g * c));
    }
    let n = 2 * 8192 * 32 * 3;
    let (a, b) = (gpu.upload("a", &random(600, n)), gpu.upload("b", &random(601, n)));
    let out = gpu.storage("out", (n * 4) as u64);
    report(&format!("add {n}"), gpu_secs(gpu, &elementwise::add(gpu, &a, &b, &out, n as u32).unwrap()), 12 * n);
    let (rows, cs, cd) = (8192usize, 128usize, 387usize);
    let src = gpu.upload("src", &random(602, rows * cs));
    let dst = gpu.storage("dst", (rows * cd * 4) as u64);
    let step = elementwise::copy_channels(gpu, &src, &dst, rows as u32, cs as u32, cd as u32, 131).unwrap();
    report(&format!("copy_channels {rows} x {cs} into {cd}"), gpu_secs(gpu, &step), 8 * rows * cs);
    let step = elementwise::copy_channels(gpu, &src, &dst, rows as u32, cs as u32, 384, 128).unwrap();
    report(&format!("copy_channels {rows} x {cs} into 384 (vec4)"), gpu_secs(gpu, &step), 8 * rows * cs);
}

/// The last layer of a set conv + max over k: matmul then maxpool vs matmul_maxpool.
fn bench_fused(gpu: &Gpu) {
    println!("\nlast MLP layer + maxpool            matmul+maxpool ms   matmul_maxpool ms");
    for &(groups, k, cin, cout) in &[
        (4096usize, 32usize, 16usize, 32usize),
        (2048, 24, 32, 64),
        (512, 16, 64, 128),
        (128, 16, 128, 256),
        (1024, 8, 128, 128),
    ] {
        let rows = groups * k;
        let x = gpu.upload("x", &random(700, rows * cin));
        let w = gpu.upload("w", &matmul::pack_weights(&random(701, cin * cout), cin, cout));
        let b = gpu.upload("b", &random(702, cout));
        let full = gpu.storage("full", (rows * cout * 4) as u64);
        let pooled = gpu.storage("pooled", (groups * cout * 4) as u64);
        let s = matmul::MatmulShape { rows: rows as u32, cin: cin as u32, cout: cout as u32, relu: true };
        let mm = matmul::matmul(gpu, s, &x, matmul::Weights::Buffer(&w), Some(&b), &full).unwrap();
        let mp = maxpool::maxpool(gpu, groups as u32, k as u32, cout as u32, &full, &pooled).unwrap();
        let fused = matmul::matmul_maxpool(gpu, s, k as u32, &x, matmul::Weights::Buffer(&w), Some(&b), &pooled).unwrap();
        let mut two = mm;
        two.push(Action::Kernel(mp));
        let t_two = actions_secs(gpu, &two);
        let t_fused = actions_secs(gpu, &fused);
        println!(
            "{groups:>5} x {k:>2} x ({cin:>3} -> {cout:>3})            {:>8.2}            {:>8.2}",
            t_two * 1e3,
            t_fused * 1e3
        );
    }
}

fn main() {
    let gpu = Gpu::new(&GpuOptions::default()).expect("a GPU adapter");
    println!("adapter: {}", gpu.describe());
    let other = |opts: GpuOptions| Gpu::new(&opts).expect("a GPU adapter");
    let buffers = gpu.textures.then(|| other(GpuOptions { textures: false, ..Default::default() }));
    let portable = gpu.subgroup_size.is_some().then(|| other(GpuOptions { subgroups: false, ..Default::default() }));
    // `cargo bench --bench kernels_mlp -- WORD`: only the groups whose name holds WORD (matmul, others, fused, pair_mlp_pool).
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let run = |group: &str| filter.is_empty() || filter.iter().any(|f| group.contains(f.as_str()));
    if run("matmul") {
        bench_matmul(&gpu, buffers.as_ref(), portable.as_ref());
    }
    if run("others") {
        bench_others(&gpu);
    }
    if run("fused") {
        bench_fused(&gpu);
    }
    if run("pair_mlp_pool") {
        bench_pair_mlp_pool(&gpu);
    }
}

/// The sa1 layers' whole MLP: `pair_mlp_pool` against the three kernels it
/// replaces (pair_linear, matmul, matmul_maxpool) and its CPU reference on
/// every rayon thread (blocks of centres).
fn bench_pair_mlp_pool(gpu: &Gpu) {
    println!(
        "\npair_mlp_pool (b x centres x K, widths)   fused ms  GFLOP/s | 3 kernels ms | CPU rayon ms GFLOP/s ({} threads)",
        rayon::current_num_threads()
    );
    // kitti layers 0 and 1, ft3d layers 0 and 1.
    for &(b, nq, ns, k, [c0, c1, c2]) in &[
        (2usize, 4096usize, 16384usize, 64usize, [16usize, 16, 32]),
        (2, 1024, 4096, 64, [32, 32, 64]),
        (2, 2048, 8192, 32, [16, 16, 32]),
        (2, 1024, 2048, 24, [32, 32, 64]),
    ] {
        let a = random(800, b * nq * c0);
        let p = random(801, b * ns * c0);
        let mut r = SplitMix64::new(802);
        let idx: Vec<u32> = (0..b * nq * k).map(|_| r.below(ns as u64) as u32).collect();
        let (w1, b1, w2, b2) = (random(803, c0 * c1), random(804, c1), random(805, c1 * c2), random(806, c2));
        let weights = pair_mlp_pool::pack(&w1, &b1, &w2, &b2);
        let (ba, bp, bidx) = (gpu.upload("a", &a), gpu.upload("p", &p), gpu.upload("idx", &idx));
        let out = gpu.storage("out", (b * nq * c2 * 4) as u64);
        let s = pair_mlp_pool::PairMlpPoolShape {
            batch: b as u32,
            nq: nq as u32,
            ns: ns as u32,
            k: k as u32,
            c0: c0 as u32,
            c1: c1 as u32,
            c2: c2 as u32,
        };
        let t_fused = gpu_secs(gpu, &pair_mlp_pool::pair_mlp_pool(gpu, s, &ba, &bp, &bidx, &weights, &out).unwrap());
        // The three kernels, on the same buffers.
        let rows = (b * nq * k) as u32;
        let ps = pair_linear::PairLinearShape {
            batch: b as u32,
            nq: nq as u32,
            ns: ns as u32,
            k: k as u32,
            c: c0 as u32,
            relu: true,
            with_norm: false,
        };
        let h0 = gpu.storage("h0", rows as u64 * c0 as u64 * 4);
        let h1 = gpu.storage("h1", rows as u64 * c1 as u64 * 4);
        let (bw1, bb1) = (gpu.upload("w1", &matmul::pack_weights(&w1, c0, c1)), gpu.upload("b1", &b1));
        let (bw2, bb2) = (gpu.upload("w2", &matmul::pack_weights(&w2, c1, c2)), gpu.upload("b2", &b2));
        let mut three = vec![Action::Kernel(pair_linear::pair_linear(gpu, ps, &ba, &bp, &bidx, None, &h0).unwrap())];
        let s1 = matmul::MatmulShape { rows, cin: c0 as u32, cout: c1 as u32, relu: true };
        three.extend(matmul::matmul(gpu, s1, &h0, matmul::Weights::Buffer(&bw1), Some(&bb1), &h1).unwrap());
        let s2 = matmul::MatmulShape { rows, cin: c1 as u32, cout: c2 as u32, relu: true };
        three.extend(matmul::matmul_maxpool(gpu, s2, k as u32, &h1, matmul::Weights::Buffer(&bw2), Some(&bb2), &out).unwrap());
        let t_three = actions_secs(gpu, &three);
        const BLOCK: usize = 16;
        let t_cpu = median_secs(|| {
            let blocks: Vec<Vec<f32>> = (0..b * nq)
                .into_par_iter()
                .step_by(BLOCK)
                .map(|q0| {
                    let (cloud, n) = (q0 / nq, BLOCK.min(nq - q0 % nq));
                    let sub = pair_mlp_pool::PairMlpPoolShape { batch: 1, nq: n as u32, ..s };
                    let p_cloud = &p[cloud * ns * c0..(cloud + 1) * ns * c0];
                    pair_mlp_pool::pair_mlp_pool_cpu(
                        sub,
                        &a[q0 * c0..(q0 + n) * c0],
                        p_cloud,
                        &idx[q0 * k..(q0 + n) * k],
                        &weights,
                    )
                })
                .collect();
            std::hint::black_box(blocks);
        });
        let flop = 2.0 * (b * nq * k * (c0 * c1 + c1 * c2)) as f64;
        println!(
            "{b} x {nq:>4} x {k:>2}, {c0} -> {c1} -> {c2}      {:>10.2} {:>8.2} | {:>12.2} | {:>12.2} {:>7.2}",
            t_fused * 1e3,
            flop / t_fused * 1e-9,
            t_three * 1e3,
            t_cpu * 1e3,
            flop / t_cpu * 1e-9
        );
    }
}
