//! Timings of the geometry kernels (fps, knn, interp3) at the graph's sizes on
//! the default adapter (`HALFLOW_ADAPTER` picks another). Plain harness: one
//! warm-up run (pipeline compilation), then the median wall time of several
//! runs of submit + wait. `cargo bench --bench kernels_geo`.

use std::time::{Duration, Instant};

use halflow::gpu::{Gpu, GpuOptions, Step};
use halflow::kernels::fps::{fps, FpsShape};
use halflow::kernels::interp3::{interp3, Interp3Shape};
use halflow::kernels::knn::{knn, knn_scan, knn_splits, KnnShape};
use halflow::rng::SplitMix64;

fn random(seed: u64, n: usize, scale: f32) -> Vec<f32> {
    let mut r = SplitMix64::new(seed);
    (0..n).map(|_| scale * (2.0 * r.next_f64() as f32 - 1.0)).collect()
}

/// Median wall time of `runs` timed runs after one warm-up.
fn time(gpu: &Gpu, steps: &[Step], runs: usize) -> Duration {
    let steps: Vec<&Step> = steps.iter().collect();
    gpu.run(&steps).expect("warm-up run");
    let mut times: Vec<Duration> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            gpu.run(&steps).expect("timed run");
            start.elapsed()
        })
        .collect();
    times.sort();
    times[runs / 2]
}

fn report(name: &str, shape: &str, t: Duration, work: f64, unit: &str) {
    let ms = t.as_secs_f64() * 1e3;
    println!("{name:<8} {shape:<34} {ms:>9.2} ms  {:>9.1} M{unit}/s", work / t.as_secs_f64() / 1e6);
}

fn bench_fps(gpu: &Gpu, batch: u32, n: u32, m: u32, runs: usize) {
    let s = FpsShape { batch, n, m };
    let xyz = gpu.upload("xyz", &random(1, (batch * n * 3) as usize, 20.0));
    let idx = gpu.storage("idx", (batch * m) as u64 * 4);
    let steps = fps(gpu, s, &xyz, &idx).unwrap();
    let t = time(gpu, &steps, runs);
    report("fps", &format!("b={batch} {n}->{m}"), t, (batch * n) as f64, "points");
}

fn bench_knn(gpu: &Gpu, batch: u32, nq: u32, ns: u32, k: u32, runs: usize) {
    let s = KnnShape { batch, nq, ns, k };
    let q = gpu.upload("query", &random(2, (batch * nq * 3) as usize, 10.0));
    let src = gpu.upload("source", &random(3, (batch * ns * 3) as usize, 10.0));
    let idx = gpu.storage("idx", (batch * nq * k) as u64 * 4);
    let d2 = gpu.storage("dist2", (batch * nq * k) as u64 * 4);
    let pairs = batch as f64 * nq as f64 * ns as f64;
    let steps = knn(gpu, s, &q, &src, &idx, &d2).unwrap();
    let kind = if steps.len() > 1 { "grid" } else { "scan" };
    report("knn", &format!("b={batch} {nq}x{ns} K={k} ({kind})"), time(gpu, &steps, runs), pairs, "pairs");
    if steps.len() > 1 {
        let build = &steps[..steps.len() - 1];
        report("knn", &format!("b={batch} {nq}x{ns} K={k} (grid build)"), time(gpu, build, runs), pairs, "pairs");
        let scan = [knn_scan(gpu, s, &q, &src, &idx, &d2).unwrap()];
        let shape = format!("b={batch} {nq}x{ns} K={k} (scan, S={})", knn_splits(ns, k).unwrap());
        report("knn", &shape, time(gpu, &scan, runs), pairs, "pairs");
    }
}

/// Points of a real KITTI scan (frame 0 of `data/kitti-00`, the paper's
/// region: the front 35 m without the ground; net frame), shuffled, as
/// `halflow flow` gives the network: kNN's cost depends on the layout.
fn kitti_points(n: usize) -> Option<Vec<f32>> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/data/kitti-00/000000.bin")).ok()?;
    let raw: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let mut pts: Vec<[f32; 3]> =
        raw.chunks_exact(4).filter(|p| p[0] > 0.0 && p[0] < 35.0 && p[2] > -1.35).map(|p| [p[1], p[2], p[0]]).collect();
    let mut r = SplitMix64::new(7);
    for i in (1..pts.len()).rev() {
        pts.swap(i, r.below(i as u64 + 1) as usize);
    }
    (pts.len() >= n).then(|| pts[..n].iter().flatten().copied().collect())
}

/// kNN at the presets' layer-0 and layer-1 shapes on real LiDAR points.
fn bench_knn_kitti(gpu: &Gpu, nq: u32, ns: u32, k: u32, runs: usize) {
    let Some(points) = kitti_points(ns as usize) else { return };
    let s = KnnShape { batch: 1, nq, ns, k };
    let q = gpu.upload("query", &points[..(nq * 3) as usize]);
    let src = gpu.upload("source", &points);
    let idx = gpu.storage("idx", (nq * k) as u64 * 4);
    let d2 = gpu.storage("dist2", (nq * k) as u64 * 4);
    let steps = knn(gpu, s, &q, &src, &idx, &d2).unwrap();
    report("knn", &format!("KITTI {nq}x{ns} K={k}"), time(gpu, &steps, runs), nq as f64 * ns as f64, "pairs");
    let scan = [knn_scan(gpu, s, &q, &src, &idx, &d2).unwrap()];
    report("knn", &format!("KITTI {nq}x{ns} K={k} (scan)"), time(gpu, &scan, runs), nq as f64 * ns as f64, "pairs");
}

fn bench_interp3(gpu: &Gpu, batch: u32, nq: u32, ns: u32, c: u32, runs: usize) {
    let s = Interp3Shape { batch, nq, ns, c };
    let mut r = SplitMix64::new(4);
    let idx: Vec<u32> = (0..batch * nq * 3).map(|_| r.below(ns as u64) as u32).collect();
    let bi = gpu.upload("idx", &idx);
    let bd = gpu.upload("dist2", &random(5, (batch * nq * 3) as usize, 1.0).iter().map(|v| v.abs()).collect::<Vec<_>>());
    let bf = gpu.upload("feats", &random(6, (batch * ns * c) as usize, 1.0));
    let out = gpu.storage("out", (batch * nq * c) as u64 * 4);
    let step = interp3(gpu, s, &bi, &bd, &bf, &out).unwrap();
    let t = time(gpu, std::slice::from_ref(&step), runs);
    report("interp3", &format!("b={batch} {ns}->{nq} c={c}"), t, (batch * nq * c) as f64, "outputs");
}

fn main() {
    // `cargo bench --bench kernels_geo -- WORD`: only the groups whose name holds WORD (fps, knn, kitti, interp3).
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let run = |group: &str| filter.is_empty() || filter.iter().any(|f| group.contains(f.as_str()));
    let gpu = Gpu::new(&GpuOptions::default()).expect("a GPU adapter");
    println!("adapter: {}", gpu.describe());
    if run("fps") {
        bench_fps(&gpu, 2, 2048, 1024, 5);
        bench_fps(&gpu, 2, 4096, 1024, 5);
        bench_fps(&gpu, 2, 1024, 256, 5);
    }
    if run("knn") {
        bench_knn(&gpu, 2, 2048, 8192, 32, 5);
        bench_knn(&gpu, 2, 1024, 2048, 24, 5);
        bench_knn(&gpu, 2, 256, 1024, 16, 5);
        bench_knn(&gpu, 2, 8192, 8192, 16, 3);
        bench_knn(&gpu, 1, 16384, 16384, 64, 1);
    }
    if run("knn-kitti") {
        bench_knn_kitti(&gpu, 4096, 16384, 64, 7);
        bench_knn_kitti(&gpu, 1024, 4096, 64, 7);
        bench_knn_kitti(&gpu, 2048, 8192, 32, 7);
        bench_knn_kitti(&gpu, 1024, 2048, 24, 7);
    }
    if run("interp3") {
        bench_interp3(&gpu, 2, 2048, 1024, 128, 5);
        bench_interp3(&gpu, 1, 1024, 256, 3, 5);
    }
}
