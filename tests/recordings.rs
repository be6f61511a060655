//! Recordings as scan sequences, end to end: `halflow simulate` scans written
//! as a ROS 1 bag, ROS 2 bags (sqlite3 and MCAP storage) and a plain MCAP by
//! an independent writer (the pure-Python `rosbags` package, through
//! python/scripts/write_recording.py), then read by `halflow odometry` and
//! `halflow flow`: the same poses and flow as from the scans' folder, byte for
//! byte; hostile recordings fail with one line naming the file.
//!
//! Skipped (with a message) where python3 or rosbags is missing;
//! scripts/test.sh installs rosbags, so CI runs them.

use std::path::{Path, PathBuf};
use std::process::Command;

mod cli_support;
use cli_support::*;

const FRAMES: usize = 3;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("python/scripts/write_recording.py")
}

fn simulate(d: &Path) -> PathBuf {
    simulate_small(d, FRAMES)
}

/// `write_recording.py KIND sim OUT --layout LAYOUT`, returns OUT.
fn write(d: &Path, kind: &str, layout: &str, out: &str) -> PathBuf {
    write_compressed(d, kind, layout, "none", out)
}

fn write_compressed(d: &Path, kind: &str, layout: &str, compression: &str, out: &str) -> PathBuf {
    let args = [kind, "sim", out, "--layout", layout, "--compression", compression];
    let o = Command::new("python3").arg(script()).args(args).current_dir(d).output().unwrap();
    assert!(o.status.success(), "write_recording.py {kind} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    d.join(out)
}

fn expected_times() -> String {
    (0..FRAMES).map(|k| format!("1700000000.{:09}\n", k * 100_000_000)).collect()
}

#[test]
fn odometry_from_each_recording_kind_equals_the_folder_run() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    assert_ok(&halflow(&["odometry", &s(&sim.join("velodyne")), "-o", "folder.txt"], d), "odometry on the folder");
    let folder = std::fs::read(d.join("folder.txt")).unwrap();
    assert_eq!(String::from_utf8_lossy(&folder).lines().count(), FRAMES);
    // Each kind with another cloud layout: float64 big-endian, padded organized clouds with a NaN cell.
    for (kind, layout, rec, input) in [
        ("ros1", "f64be", "rec.bag", "rec.bag"),
        ("ros2-db3", "padded", "db3bag", "db3bag"),
        ("ros2-mcap", "plain", "mcapbag", "mcapbag"),
        ("mcap", "padded", "plain.mcap", "plain.mcap"),
    ] {
        write(d, kind, layout, rec);
        let out = format!("{}.txt", rec.replace('.', "-"));
        let o = halflow(&["odometry", input, "--topic", "/points", "-o", &out], d);
        assert_ok(&o, &format!("odometry on {input}"));
        let poses = std::fs::read(d.join(&out)).unwrap();
        assert!(poses == folder, "{kind} {layout}: poses differ from the folder run:\n{}", String::from_utf8_lossy(&poses));
        let times = std::fs::read_to_string(d.join(out.replace(".txt", ".times.txt"))).unwrap();
        assert_eq!(times, expected_times(), "{kind}: pose times");
    }
    // An interrupted run on a recording resumes from its prefix to the same poses and times.
    let prefix: String = String::from_utf8_lossy(&folder).lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(d.join("resumed.txt"), prefix).unwrap();
    let o = halflow(&["odometry", "rec.bag", "--topic", "/points", "-o", "resumed.txt", "--resume"], d);
    assert_ok(&o, "odometry --resume on a bag");
    assert!(stderr(&o).contains("resuming after 2 poses"), "{}", stderr(&o));
    assert!(std::fs::read(d.join("resumed.txt")).unwrap() == folder, "resumed poses differ");
    assert_eq!(std::fs::read_to_string(d.join("resumed.times.txt")).unwrap(), expected_times());
}

/// x, y, z and intensity of a KITTI .bin, as bits.
fn bin_records(path: &Path) -> Vec<[u32; 4]> {
    let bytes = std::fs::read(path).unwrap();
    bytes.chunks_exact(16).map(|r| std::array::from_fn(|i| u32::from_le_bytes(r[4 * i..4 * i + 4].try_into().unwrap()))).collect()
}

#[test]
fn every_kind_layout_and_compression_gives_the_scans_bit_for_bit() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    let scans: Vec<Vec<[u32; 4]>> = (0..FRAMES).map(|k| bin_records(&sim.join(format!("velodyne/{k:06}.bin")))).collect();
    // (kind, compression, output name, the storage file inside a bag folder to open instead of the folder).
    let cases = [
        ("ros1", "bz2", "r-bz2.bag", None),
        ("ros1", "lz4", "r-lz4.bag", None),
        ("ros2-db3", "none", "db", Some("db3")),
        ("ros2-db3", "message", "db-msg", None),
        ("ros2-db3", "file", "db-file", None),
        ("ros2-mcap", "storage", "mc-sto", Some("mcap")),
        ("ros2-mcap", "file", "mc-file", Some("mcap.zstd")),
        ("mcap", "none", "m.mcap", None),
    ];
    for (kind, compression, out, inner) in cases {
        for layout in ["plain", "padded", "f64be"] {
            let out = format!("{layout}-{out}");
            let written = write_compressed(d, kind, layout, compression, &out);
            let input = inner.map_or(written.clone(), |ext| written.join(format!("{out}.{ext}")));
            let what = format!("{kind} {layout} {compression}");
            let rec = halflow::recording::Recording::open(&input).unwrap_or_else(|e| panic!("{what}: {e}"));
            let mut k = 0;
            rec.for_each_cloud("/points", &mut |i, c| {
                assert_eq!(i, k);
                let (points, intensity) = (c.points, c.intensity.expect("intensity"));
                let got: Vec<[u32; 4]> = points
                    .iter()
                    .zip(&intensity)
                    .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
                    .map(|(p, i)| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits(), i.to_bits()])
                    .collect();
                assert!(got == scans[k], "{what}: scan {k} differs from its .bin");
                assert_eq!(c.stamp.to_string(), expected_times().lines().nth(k).unwrap(), "{what}");
                k += 1;
                Ok(std::ops::ControlFlow::Continue(()))
            })
            .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(k, FRAMES, "{what}");
        }
    }
}

#[test]
fn flow_on_a_recording_pair_equals_flow_on_the_scans() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    let bins = [sim.join("velodyne/000001.bin"), sim.join("velodyne/000002.bin")];
    assert_ok(&halflow(&["flow", &s(&bins[0]), &s(&bins[1]), "-o", "bins.npy"], d), "flow on .bin");
    write(d, "mcap", "plain", "plain.mcap");
    assert_ok(&halflow(&["flow", "plain.mcap", "--topic", "/points", "--pair", "1", "2", "-o", "rec.npy"], d), "flow on mcap");
    assert_eq!(std::fs::read(d.join("rec.npy")).unwrap(), std::fs::read(d.join("bins.npy")).unwrap());

    // Out of range, and a second cloud beside a recording.
    assert_clean_failure(
        d,
        &["flow", "plain.mcap", "--topic", "/points", "--pair", "1", "3", "-o", "x.npy"],
        "x.npy",
        "plain.mcap",
        "has 3 messages",
    );
    let b = s(&bins[0]);
    assert_clean_failure(
        d,
        &["flow", "plain.mcap", &b, "--topic", "/points", "-o", "x.npy"],
        "x.npy",
        "plain.mcap",
        "instead of a second cloud",
    );
    assert_clean_failure(d, &["flow", &b, &b, "--topic", "/points", "-o", "x.npy"], "x.npy", "000001.bin", "for recordings");
}

#[test]
fn missing_or_wrong_topic_lists_the_topics() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d);
    write(d, "ros1", "plain", "rec.bag");
    write(d, "ros2-db3", "plain", "db3bag");
    let n = FRAMES.to_string();
    let twice = (2 * FRAMES).to_string();
    for (rec, cloud_type, string_type) in [
        ("rec.bag", "sensor_msgs/PointCloud2", "std_msgs/String"),
        ("db3bag", "sensor_msgs/msg/PointCloud2", "std_msgs/msg/String"),
    ] {
        let points = format!("/points ({cloud_type}, {n} messages)");
        let status = format!("/status ({string_type}, {twice} messages)");
        for cause in [&points, &status] {
            assert_clean_failure(d, &["odometry", rec, "-o", "p.txt"], "p.txt", rec, cause);
        }
        assert_clean_failure(d, &["odometry", rec, "--topic", "/nope", "-o", "p.txt"], "p.txt", rec, &points);
        let not_cloud = format!("topic /status is {string_type}, not sensor_msgs/PointCloud2");
        assert_clean_failure(d, &["odometry", rec, "--topic", "/status", "-o", "p.txt"], "p.txt", rec, &not_cloud);
        assert_clean_failure(d, &["flow", rec, "--pair", "0", "1", "-o", "f.npy"], "f.npy", rec, &points);
    }
    assert_clean_failure(
        d,
        &["odometry", "sim/velodyne", "--topic", "/points", "-o", "p.txt"],
        "p.txt",
        "velodyne",
        "for recordings",
    );
}

/// The MCAP with its first message record declaring a length past the end of its chunk.
fn message_past_its_chunk(mcap: &[u8]) -> Vec<u8> {
    let u64_at = |at: usize| u64::from_le_bytes(mcap[at..at + 8].try_into().unwrap()) as usize;
    let mut at = 8; // after the magic
    while mcap[at] != 0x06 {
        at += 9 + u64_at(at + 1);
    }
    // Chunk body: start, end, uncompressed size (u64), CRC (u32), compression (u32 length + name), records length (u64).
    let compression_len = u32::from_le_bytes(mcap[at + 37..at + 41].try_into().unwrap()) as usize;
    assert_eq!(compression_len, 0, "the test patches an uncompressed chunk");
    let mut record = at + 9 + 28 + 4 + 8;
    while mcap[record] != 0x05 {
        record += 9 + u64_at(record + 1);
    }
    patched(mcap, record + 1, &(1u64 << 40).to_le_bytes())
}

#[test]
fn hostile_recordings_fail_with_one_line_naming_the_file() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    let bag = std::fs::read(write(d, "ros1", "plain", "rec.bag")).unwrap();
    let mcap = std::fs::read(write(d, "mcap", "plain", "plain.mcap")).unwrap();
    let hostile = |name: &str, bytes: &[u8], cause: &str| {
        std::fs::write(d.join(name), bytes).unwrap();
        assert_clean_failure(d, &["odometry", name, "--topic", "/points", "-o", "p.txt"], "p.txt", name, cause);
    };
    // Truncated: the bag's index (and its last chunk) cut off; the MCAP cut inside a chunk.
    hostile("cut.bag", &bag[..bag.len() * 2 / 3], "truncated ROS 1 bag");
    hostile("cut.mcap", &mcap[..mcap.len() * 2 / 3], "malformed MCAP");
    hostile("record.mcap", &message_past_its_chunk(&mcap), "malformed MCAP");

    // The first cloud of the ROS 1 bag (uncompressed chunks, packed): 1 x N points, fields x, y, z, intensity.
    let n = std::fs::metadata(sim.join("velodyne/000000.bin")).unwrap().len() as u32 / 16;
    let dims = [&1u32.to_le_bytes()[..], &n.to_le_bytes(), &4u32.to_le_bytes(), &1u32.to_le_bytes(), b"x"].concat();
    let dims_at = find(&bag, &dims);
    let tail = [&b"intensity"[..], &12u32.to_le_bytes(), &[7], &1u32.to_le_bytes(), &[0], &16u32.to_le_bytes()].concat();
    let point_step_at = find(&bag, &tail) + tail.len() - 4;
    let z = [&1u32.to_le_bytes()[..], b"z", &8u32.to_le_bytes()].concat();
    let z_offset_at = find(&bag, &z) + 5;
    hostile("step.bag", &patched(&bag, point_step_at, &20u32.to_le_bytes()), "does not fit in row_step");
    hostile(
        "field.bag",
        &patched(&bag, z_offset_at, &14u32.to_le_bytes()),
        "field z (offset 14, 4 bytes) ends past point_step 16",
    );
    let huge = patched(&patched(&bag, dims_at + 4, &u32::MAX.to_le_bytes()), dims_at, &1000u32.to_le_bytes());
    hostile("huge.bag", &huge, "more than the supported maximum");
    // The message is named too.
    let o = halflow(&["odometry", "step.bag", "--topic", "/points", "-o", "p.txt"], d);
    assert!(stderr(&o).contains("/points message 0"), "{}", stderr(&o));
    // Not a recording at all.
    hostile("text.bag", b"hello\n", "not a ROS 1 bag");
    hostile("text.mcap", b"hello\n", "malformed MCAP");
    hostile("text.db3", b"hello, this is not a database at all, just text...", "not a readable ROS 2 sqlite3 bag");
}
