//! Helpers for the test binaries that run the `halflow` binary or patch test files (cli.rs, recordings.rs, regressions.rs, ...).
#![allow(dead_code)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn halflow(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_halflow")).args(args).current_dir(cwd).output().expect("cannot start halflow")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn assert_ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what} failed ({:?}):\n{}", o.status, stderr(o));
}

/// `shared/fixtures/<rel>` beside the repo (main) or two levels up (worktrees).
pub fn fixture(rel: &str) -> PathBuf {
    for base in [
        concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/fixtures/"),
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/fixtures/"),
    ] {
        let p = Path::new(base).join(rel);
        if p.exists() {
            return p;
        }
    }
    panic!("fixture {rel} not found beside the repository");
}

pub fn names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()
}

/// Runs `halflow ARGS` in `dir` and checks the failure contract:
/// non-zero exit, exactly one stderr line, starting `error:`, naming
/// `names_file` and containing `cause`; the output and no temp file left.
pub fn assert_clean_failure(dir: &Path, args: &[&str], output: &str, names_file: &str, cause: &str) {
    let before = names(dir);
    let o = halflow(args, dir);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded:\n{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: expected one stderr line, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{args:?}: {err}");
    assert!(lines[0].contains(names_file), "{args:?}: does not name {names_file}: {err}");
    assert!(lines[0].to_lowercase().contains(&cause.to_lowercase()), "{args:?}: cause {cause:?} missing: {err}");
    assert!(!dir.join(output).exists(), "{args:?}: left {output} behind");
    assert_eq!(names(dir), before, "{args:?}: files appeared or vanished");
}

pub fn png_size(path: &Path) -> (u32, u32) {
    let reader = png::Decoder::new(std::fs::File::open(path).unwrap()).read_info().unwrap();
    let info = reader.info();
    (info.width, info.height)
}

/// The first occurrence of `pattern` in `bytes` (test files patched at a known field).
pub fn find(bytes: &[u8], pattern: &[u8]) -> usize {
    bytes.windows(pattern.len()).position(|w| w == pattern).expect("pattern not in the bytes")
}

/// `data` with the little-endian `value` written at `at`.
pub fn patched(data: &[u8], at: usize, value: &[u8]) -> Vec<u8> {
    let mut out = data.to_vec();
    out[at..at + value.len()].copy_from_slice(value);
    out
}

/// Whether python3 has the `rosbags` and `numpy` packages that
/// python/scripts/write_recording.py needs; prints SKIPPED when not
/// (scripts/test.sh installs rosbags, so CI runs the tests that use it).
pub fn have_rosbags() -> bool {
    let ok = Command::new("python3").args(["-c", "import rosbags, numpy"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("SKIPPED: python3 with the rosbags and numpy packages is needed (python3 -m pip install rosbags)");
    }
    ok
}

/// `python/scripts/write_recording.py ARGS` run in `d` (KIND SIM_DIR OUT [--layout ...]): a
/// recording of a `halflow simulate` folder's scans by an independent writer.
pub fn write_recording(d: &Path, args: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/scripts/write_recording.py");
    let o = Command::new("python3").arg(script).args(args).current_dir(d).output().unwrap();
    assert!(o.status.success(), "write_recording.py {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

/// A path as a string, for argument lists.
pub fn s(p: &Path) -> String {
    p.to_str().unwrap().to_owned()
}

/// A short simulated sequence in `d/sim`: `frames` small scans (500 columns,
/// seed 3; about a second a network pass on lavapipe).
pub fn simulate_small(d: &Path, frames: usize) -> PathBuf {
    let o = halflow(&["simulate", "sim", "--frames", &frames.to_string(), "--columns", "500", "--seed", "3", "-q"], d);
    assert_ok(&o, "simulate");
    d.join("sim")
}
