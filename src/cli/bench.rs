//! `halflow bench`: per-stage and per-pair time of the network, and device memory.

use std::time::{Duration, Instant};

use halflow::{FlowOptions, Result, Sampling};

use super::common::EngineArgs;

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow bench
  halflow bench --preset kitti --iters 5
  HALFLOW_ADAPTER=nvidia halflow bench --preset ft3d --iters 50

Input: the shipped KITTI pair (data/kitti-00, frames 0 and 1, in the paper's
region) when found, else a seeded synthetic pair. Per-pair time is end to end
(sampling, upload, all kernels, readback) after one warm-up run; stages are
timed by submitting each kernel on its own (wall time, so they add submit
overhead and sum to more than the pair time) unless the adapter has
timestamp queries: then stages are timed on the device in one submission.")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// Timed pairs after the warm-up.
    #[arg(long, default_value_t = 10)]
    iters: usize,
    /// Skip the per-stage table.
    #[arg(long)]
    no_stages: bool,
}

fn input_pair() -> (Vec<[f32; 3]>, Vec<[f32; 3]>, &'static str) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/data/kitti-00");
    let read = |f: &str| -> Option<Vec<[f32; 3]>> {
        let points = halflow::scan_flow::read_velodyne_scan(std::path::Path::new(&format!("{dir}/{f}"))).ok()?;
        Some(points.into_iter().filter(|p| halflow::scan_flow::Region::LIDAR.keeps(*p)).collect())
    };
    if let (Some(a), Some(b)) = (read("000000.bin"), read("000001.bin")) {
        return (a, b, "KITTI 00 frames 0-1");
    }
    let mut rng = halflow::rng::SplitMix64::new(5);
    let mut cloud = || -> Vec<[f32; 3]> {
        (0..30000)
            .map(|_| [rng.next_f64() as f32 * 40.0 - 20.0, rng.next_f64() as f32 * 3.0 - 1.3, rng.next_f64() as f32 * 35.0])
            .collect()
    };
    let a = cloud();
    let b = a.iter().map(|p| [p[0], p[1], p[2] - 0.9]).collect();
    (a, b, "synthetic")
}

fn print_table(title: &str, rows: &[(String, Duration)]) {
    let total: Duration = rows.iter().map(|s| s.1).sum();
    println!("\n{title:<44} time   share");
    for (label, d) in rows {
        println!("  {label:<36} {:>8.2} ms {:>5.1}%", d.as_secs_f64() * 1e3, 100.0 * d.as_secs_f64() / total.as_secs_f64());
    }
    println!("  {:<36} {:>8.2} ms", "sum", total.as_secs_f64() * 1e3);
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

pub fn run(a: Args) -> Result<()> {
    let preset = a.engine.preset()?;
    let t = Instant::now();
    let engine = a.engine.engine()?;
    let setup = t.elapsed();
    let (pc1, pc2, what) = input_pair();
    let opts = FlowOptions { sampling: Sampling::Random { seed: 0 }, all_levels: false };
    let t = Instant::now();
    engine.flow(&pc1, &pc2, &opts)?;
    let first = t.elapsed();
    let mut times = Vec::new();
    for _ in 0..a.iters.max(1) {
        let t = Instant::now();
        engine.flow(&pc1, &pc2, &opts)?;
        times.push(t.elapsed());
    }
    let exec = engine.executor();
    println!("adapter      {}", engine.gpu().describe());
    println!("preset       N = {}, n0 = {}, K0 = {}, K1 = {}", preset.n, preset.n0, preset.k0, preset.k1);
    println!("input        {what} ({} / {} points)", pc1.len(), pc2.len());
    println!("setup        {setup:.2?} (device, graph, weight upload)");
    println!("first pair   {first:.2?} (includes shader compilation)");
    let (min, max) = (times.iter().min().unwrap(), times.iter().max().unwrap());
    println!("per pair     median {:.2?} (min {min:.2?}, max {max:.2?}, {} runs)", median(times.clone()), times.len());
    println!(
        "memory       {:.1} MB intermediates (live peak {:.1} MB) + {:.1} MB inputs, beyond {:.1} MB weights",
        exec.temp_bytes() as f64 / 1e6,
        exec.peak_live_bytes() as f64 / 1e6,
        exec.input_bytes() as f64 / 1e6,
        exec.const_bytes() as f64 / 1e6
    );
    // Multiply-adds of the matmuls actually run (first layers split per point).
    let flops: f64 =
        exec.graph()
            .ops
            .iter()
            .map(|op| match op {
                halflow::graph::Op::Matmul { rows, cin, cout, .. }
                | halflow::graph::Op::MatmulMaxPool { rows, cin, cout, .. } => 2.0 * (*rows * *cin * *cout) as f64,
                _ => 0.0,
            })
            .sum();
    println!("matmul work  {:.2} GFLOP per pair", flops / 1e9);
    if !a.no_stages {
        let (xyz, centres0, _, _) = engine.prepare(&pc1, &pc2, opts.sampling)?;
        let inputs = [("xyz", &xyz[..]), ("centres0", &centres0[..])];
        let (stages, how) = match exec.profile_timestamps(engine.gpu(), &inputs)? {
            Some(s) => (s, "timestamp queries, one submission"),
            None => (exec.profile(engine.gpu(), &inputs)?, "wall time, kernels submitted one by one"),
        };
        print_table(&format!("stage ({how})"), &stages);
        let by_kind = exec.profile_by_kernel(engine.gpu(), &inputs)?;
        print_table("kernel (wall time, submitted one by one)", &by_kind);
    }
    Ok(())
}
