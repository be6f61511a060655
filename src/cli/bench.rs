//! `halflow bench`: per-stage and per-pair time of the network, and device memory.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use halflow::graph::profile;
use halflow::model::names;
use halflow::{FlowOptions, Result, Sampling};

use super::common::EngineArgs;

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow bench
  halflow bench --preset kitti --iters 5
  HALFLOW_ADAPTER=nvidia halflow bench --preset ft3d --iters 50

Input: frames 0 and 1 (000000.bin, 000001.bin, in the paper's region) of
--data, else of data/kitti-00 under the current folder or beside the
executable when found there, else a seeded synthetic pair. Per-pair time is end to end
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
    /// Folder with the KITTI scans 000000.bin and 000001.bin to time (an error if they cannot be read).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Skip the refinement's stages (timed on the whole scans of the same pair).
    #[arg(long)]
    no_refine: bool,
}

/// The refinement on the whole scans (every finite point) of the pair in
/// `dir`: median time of each of its steps over `iters` runs after a warm-up.
fn bench_refinement(engine: &halflow::Engine, dir: &Path, iters: usize) -> Result<()> {
    use halflow::refine::{refine, RefineOptions};
    use halflow::scan_flow::{dense_flow, read_velodyne_scan, Region};
    let (pc1, pc2) = (read_velodyne_scan(&dir.join("000000.bin"))?, read_velodyne_scan(&dir.join("000001.bin"))?);
    let net = dense_flow(engine, &pc1, &pc2, Region::LIDAR, 1, 0)?.flow;
    let opts = RefineOptions::default();
    refine(&pc1, &pc2, &net, None, &opts);
    let mut runs = Vec::new();
    let mut totals = Vec::new();
    for _ in 0..iters.max(1) {
        let t = Instant::now();
        let r = refine(&pc1, &pc2, &net, None, &opts);
        totals.push(t.elapsed());
        runs.push(r.timings);
    }
    let rows: Vec<(String, Duration)> = runs[0]
        .iter()
        .enumerate()
        .map(|(k, (name, _))| (name.to_string(), median(runs.iter().map(|r| r[k].1).collect())))
        .collect();
    println!(
        "\nrefinement   median {:.2?} per pair (min {:.2?}, {} runs; {} / {} points, {} threads)",
        median(totals.clone()),
        totals.iter().min().unwrap(),
        totals.len(),
        pc1.len(),
        pc2.len(),
        rayon::current_num_threads()
    );
    print_table("refinement step (median)", &rows);
    Ok(())
}

/// The shipped pair's folder, looked up at run time: `data/kitti-00` under
/// the current folder, or under the executable's folder or its ancestors
/// (`target/release/halflow` in a checkout).
fn shipped_data() -> Option<PathBuf> {
    let rel = Path::new("data").join("kitti-00");
    let exe = std::env::current_exe().ok();
    let roots = std::iter::once(PathBuf::from(".")).chain(exe.iter().flat_map(|e| e.ancestors().skip(1).map(Path::to_path_buf)));
    roots.map(|r| r.join(&rel)).find(|d| d.join("000000.bin").is_file() && d.join("000001.bin").is_file())
}

type Cloud = Vec<[f32; 3]>;

fn read_pair(dir: &Path) -> Result<(Cloud, Cloud)> {
    let read = |f: &str| -> Result<Cloud> {
        let points = halflow::scan_flow::read_velodyne_scan(&dir.join(f))?;
        Ok(points.into_iter().filter(|p| halflow::scan_flow::Region::LIDAR.keeps(*p)).collect())
    };
    Ok((read("000000.bin")?, read("000001.bin")?))
}

fn input_pair(data: Option<&Path>) -> Result<(Cloud, Cloud, String)> {
    if let Some(dir) = data {
        let (a, b) = read_pair(dir)?;
        return Ok((a, b, format!("{} frames 0-1", dir.display())));
    }
    if let Some((a, b)) = shipped_data().and_then(|d| read_pair(&d).ok()) {
        return Ok((a, b, "KITTI 00 frames 0-1".to_string()));
    }
    let mut rng = halflow::rng::SplitMix64::new(5);
    let mut cloud = || -> Vec<[f32; 3]> {
        (0..30000)
            .map(|_| [rng.next_f64() as f32 * 40.0 - 20.0, rng.next_f64() as f32 * 3.0 - 1.3, rng.next_f64() as f32 * 35.0])
            .collect()
    };
    let a = cloud();
    let b = a.iter().map(|p| [p[0], p[1], p[2] - 0.9]).collect();
    Ok((a, b, "synthetic".to_string()))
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
    let (pc1, pc2, what) = input_pair(a.data.as_deref())?;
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
        "memory       {:.1} MB intermediates (live peak {:.1} MB) + {:.1} MB inputs + {:.1} MB kernel scratch, beyond {:.1} MB weights",
        exec.temp_bytes() as f64 / 1e6,
        exec.peak_live_bytes() as f64 / 1e6,
        exec.input_bytes() as f64 / 1e6,
        engine.gpu().scratch_bytes() as f64 / 1e6,
        exec.const_bytes() as f64 / 1e6
    );
    // Multiply-adds of the matmuls actually run (first layers split per point).
    let flops: f64 = exec.graph().ops.iter().map(|op| op.flops()).sum();
    println!("matmul work  {:.2} GFLOP per pair", flops / 1e9);
    if !a.no_stages {
        let (xyz, centres0, _, _) = engine.prepare(&pc1, &pc2, opts.sampling)?;
        let inputs = [(names::XYZ, &xyz[..]), (names::CENTRES0, &centres0[..])];
        let (stages, how) = match profile::by_stage_timestamps(exec, engine.gpu(), &inputs)? {
            Some(s) => (s, "timestamp queries, one submission"),
            None => (profile::by_stage(exec, engine.gpu(), &inputs)?, "wall time, kernels submitted one by one"),
        };
        print_table(&format!("stage ({how})"), &stages);
        let by_kind = profile::by_kernel(exec, engine.gpu(), &inputs)?;
        print_table("kernel (wall time, submitted one by one)", &by_kind);
    }
    if !a.no_refine {
        match a.data.clone().or_else(shipped_data) {
            Some(dir) => bench_refinement(&engine, &dir, a.iters)?,
            None => println!("\nrefinement   not timed: no KITTI scans found (--data)"),
        }
    }
    Ok(())
}
