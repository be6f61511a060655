//! Soak, the hostile-input audit's long runs: `#[ignore]`d measurements, run by
//! hand (`cargo test --release --test soak -- --ignored --nocapture`):
//! 1,000 pairs through one `Engine` with resident memory flat within 5 %, and
//! `halflow odometry` over a 1,000-scan simulated sequence killed part way and
//! resumed into the same bytes. A 12-scan version of the second runs in the suite.
//! `HALFLOW_SOAK_PAIRS` / `HALFLOW_SOAK_SCANS` shorten the measurements where
//! the machine is too slow for 1,000 (say so when quoting the figures).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use halflow::{Engine, EngineOptions, FlowOptions, Preset, Sampling};

mod cli_support;
use cli_support::*;

/// Resident set size of this process (kB), from /proc/self/status.
fn rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("no /proc/self/status");
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).expect("no VmRSS line");
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("bad VmRSS line")
}

/// `var` from the environment, else `default`.
fn count_from_env(var: &str, default: usize) -> usize {
    std::env::var(var).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn cloud(seed: u64, n: usize) -> Vec<[f32; 3]> {
    let mut rng = halflow::rng::SplitMix64::new(seed);
    let mut u = |a: f32, b: f32| a + (b - a) * rng.next_f64() as f32;
    (0..n).map(|_| [u(-10.0, 10.0), u(-1.0, 2.0), u(3.0, 30.0)]).collect()
}

#[test]
#[ignore = "soak: 1,000 network passes (minutes on lavapipe); run by hand"]
fn one_engine_runs_1000_pairs_in_flat_memory() {
    let preset = Preset::custom(4096).unwrap(); // the smallest preset
    let engine = Engine::new(&halflow::default_weights(), &EngineOptions { preset, ..Default::default() }).unwrap();
    let pairs = count_from_env("HALFLOW_SOAK_PAIRS", 1000).max(11) as u64;
    let (mut rss_at_10, mut last) = (0, 0);
    for pair in 1..=pairs {
        let pc1 = cloud(2 * pair, 5000);
        let pc2: Vec<[f32; 3]> = pc1.iter().map(|p| [p[0] + 0.1, p[1], p[2] + 0.4]).collect();
        let r = engine.flow(&pc1, &pc2, &FlowOptions { sampling: Sampling::Random { seed: pair }, all_levels: false }).unwrap();
        assert!(r.flow.iter().flatten().all(|v| v.is_finite()), "pair {pair}: non-finite flow");
        last = rss_kb();
        if pair == 10 {
            rss_at_10 = last;
        }
        if pair % 50 == 0 {
            eprintln!("pair {pair}: VmRSS {last} kB");
        }
    }
    let growth = (last as f64 - rss_at_10 as f64) / rss_at_10 as f64;
    eprintln!("VmRSS at pair 10: {rss_at_10} kB, at pair {pairs}: {last} kB ({:+.2} %)", 100.0 * growth);
    assert!(growth.abs() <= 0.05, "resident memory not flat: {rss_at_10} kB at pair 10, {last} kB at pair {pairs}");
}

fn simulate(out: &Path, frames: usize) {
    let o = halflow(
        &["simulate", out.to_str().unwrap(), "--frames", &frames.to_string(), "--seed", "7", "--columns", "256", "-q"],
        out.parent().unwrap(),
    );
    assert_ok(&o, "simulate");
}

fn odometry_args<'a>(seq: &'a str, out: &'a str) -> Vec<&'a str> {
    vec!["odometry", seq, "--preset", "4096", "-o", out]
}

fn poses_in(path: &Path) -> usize {
    std::fs::read_to_string(path).map(|t| t.lines().count()).unwrap_or(0)
}

/// Runs odometry over `frames` simulated scans twice: once through, once
/// SIGKILLed after `kill_after` poses are written and resumed; the two pose
/// files must be the same bytes.
fn killed_and_resumed_matches_an_uninterrupted_run(frames: usize, kill_after: usize) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(&d.join("sim"), frames);
    let seq = d.join("sim/velodyne");
    let seq = seq.to_str().unwrap();
    let o = halflow(&odometry_args(seq, "full.txt"), d);
    assert_ok(&o, "odometry");
    assert_eq!(poses_in(&d.join("full.txt")), frames);

    let mut child = Command::new(env!("CARGO_BIN_EXE_halflow"))
        .args(odometry_args(seq, "cut.txt"))
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while poses_in(&d.join("cut.txt")) < kill_after {
        assert!(child.try_wait().unwrap().is_none(), "odometry ended before {kill_after} poses");
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL: no clean-up runs
    child.wait().unwrap();
    let cut = poses_in(&d.join("cut.txt"));
    assert!(cut >= kill_after && cut < frames, "killed with {cut} of {frames} poses written");

    let mut args = odometry_args(seq, "cut.txt");
    args.push("--resume");
    let o = halflow(&args, d);
    assert_ok(&o, "odometry --resume");
    assert!(stderr(&o).contains(&format!("resuming after {cut} poses")), "{}", stderr(&o));
    let (full, resumed) = (std::fs::read(d.join("full.txt")).unwrap(), std::fs::read(d.join("cut.txt")).unwrap());
    assert!(full == resumed, "the resumed pose file differs from the uninterrupted run's");
    eprintln!("{frames} scans: killed after {cut} poses, resumed: {} bytes identical to the uninterrupted run", full.len());
}

#[test]
fn odometry_killed_and_resumed_gives_the_same_bytes() {
    killed_and_resumed_matches_an_uninterrupted_run(12, 4);
}

#[test]
#[ignore = "soak: two odometry runs over 1,000 simulated scans (tens of minutes on lavapipe); run by hand"]
fn odometry_over_1000_scans_killed_and_resumed_gives_the_same_bytes() {
    let scans = count_from_env("HALFLOW_SOAK_SCANS", 1000).max(12);
    killed_and_resumed_matches_an_uninterrupted_run(scans, scans * 2 / 5);
}
