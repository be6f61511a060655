//! `halflow flow ... -o flow.mcap` and `--serve`, end to end: MCAPs written
//! from a ROS 1 bag (by python/scripts/write_recording.py; skipped without
//! rosbags) and from a folder of `halflow simulate` scans, read back with the
//! mcap crate and the SDK's message types: message counts, schemas, fields,
//! stamps, frames, and each pair's flow and labels equal to `halflow flow
//! ... -o x.npy` for that pair. A Foxglove WebSocket client on loopback sees
//! the channels, subscribes and gets a cloud; the server ends with the
//! command. Bad input fails with one line naming the file and leaves no .mcap.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransform, PointCloud, SceneUpdate};
use foxglove::Decode;
use halflow::recording::foxglove::{CLOUD_TOPIC, OBJECTS_TOPIC, ODOM_FRAME, POINT_STRIDE, TF_TOPIC};

mod cli_support;
use cli_support::*;

const FRAMES: usize = 3;

fn simulate(d: &Path) -> PathBuf {
    simulate_small(d, FRAMES)
}

/// Every message of an MCAP: topic, schema name, schema encoding, log time, bytes.
struct Msg {
    topic: String,
    schema: String,
    encoding: String,
    log_time: u64,
    data: Vec<u8>,
}

fn read_mcap(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            Msg {
                topic: m.channel.topic.clone(),
                schema: schema.name.clone(),
                encoding: schema.encoding.clone(),
                log_time: m.log_time,
                data: m.data.into_owned(),
            }
        })
        .collect()
}

fn of<'a>(msgs: &'a [Msg], topic: &str) -> Vec<&'a Msg> {
    msgs.iter().filter(|m| m.topic == topic).collect()
}

/// A cloud's rows: x y z, flow, label.
fn rows(c: &PointCloud) -> Vec<([f32; 3], [f32; 3], u8)> {
    let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "flow_x", "flow_y", "flow_z", "label"]);
    let types: Vec<i32> = c.fields.iter().map(|f| f.r#type).collect();
    assert_eq!(types, [7, 7, 7, 7, 7, 7, 1], "float32 x 6, uint8");
    assert_eq!(c.point_stride, POINT_STRIDE);
    let f = |r: &[u8], k: usize| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
    c.data
        .chunks_exact(POINT_STRIDE as usize)
        .map(|r| ([f(r, 0), f(r, 1), f(r, 2)], [f(r, 3), f(r, 4), f(r, 5)], r[24]))
        .collect()
}

/// A 1-D uint8 .npy's values.
fn npy_u8(path: &Path) -> Vec<u8> {
    let b = std::fs::read(path).unwrap();
    let header = u16::from_le_bytes([b[8], b[9]]) as usize;
    b[10 + header..].to_vec()
}

/// Checks the MCAP of `pcs` (each pair's PC1 points, as the input's rows) against the
/// reference runs' flow and labels (`refs[k]`: x.npy of pair k), the stamps and the frame.
fn check_mcap(mcap: &Path, pcs: &[Vec<[f32; 3]>], refs: &[PathBuf], stamps: &[u64], frame: &str) {
    let msgs = read_mcap(mcap);
    let pairs = refs.len();
    let (clouds, tfs, scenes) = (of(&msgs, CLOUD_TOPIC), of(&msgs, TF_TOPIC), of(&msgs, OBJECTS_TOPIC));
    assert_eq!((clouds.len(), tfs.len(), scenes.len(), msgs.len()), (pairs, pairs + 1, pairs, 3 * pairs + 1));
    for (msgs, name) in [(&clouds, "foxglove.PointCloud"), (&tfs, "foxglove.FrameTransform"), (&scenes, "foxglove.SceneUpdate")] {
        assert!(msgs.iter().all(|m| m.schema == name && m.encoding == "protobuf"), "{name}");
    }
    for (k, m) in clouds.iter().enumerate() {
        let c = PointCloud::decode(&m.data[..]).unwrap();
        let t = c.timestamp.unwrap();
        assert_eq!((m.log_time, t.total_nanos(), c.frame_id.as_str()), (stamps[k], stamps[k], frame), "cloud {k}");
        let got = rows(&c);
        let flow = halflow::io::read_cloud(&refs[k]).unwrap().points;
        let labels = npy_u8(&refs[k].with_extension("labels.npy"));
        let kept: Vec<usize> = (0..pcs[k].len()).filter(|&i| pcs[k][i].iter().all(|v| v.is_finite())).collect();
        assert_eq!(got.len(), kept.len(), "cloud {k}: one point per finite row of PC1");
        for (r, &i) in got.iter().zip(&kept) {
            assert_eq!(r.0, pcs[k][i], "cloud {k} row {i}: PC1's point");
            assert!(r.1.iter().zip(&flow[i]).all(|(a, b)| a.to_bits() == b.to_bits()), "cloud {k} row {i}: flow differs");
            assert_eq!(r.2, labels[i], "cloud {k} row {i}: label");
        }
    }
    let mut last_x = -1.0;
    for (k, m) in tfs.iter().enumerate() {
        let tf = FrameTransform::decode(&m.data[..]).unwrap();
        assert_eq!((tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()), (ODOM_FRAME, frame));
        assert_eq!((m.log_time, tf.timestamp.unwrap().total_nanos()), (stamps[k], stamps[k]), "transform {k}");
        let x = tf.translation.unwrap().x;
        if k == 0 {
            assert_eq!(x, 0.0, "the first scan is the odom frame");
        }
        // The simulated sensor drives forward.
        assert!(x > last_x, "transform {k}: x {x} after {last_x}");
        last_x = x;
    }
    for (k, m) in scenes.iter().enumerate() {
        let u = SceneUpdate::decode(&m.data[..]).unwrap();
        assert_eq!(m.log_time, stamps[k]);
        assert_eq!(u.deletions.len(), 1, "each pair's update replaces the last");
        assert!(u.entities.iter().all(|e| e.frame_id == frame && e.arrows.len() == 1));
    }
}

#[test]
fn a_scan_folder_gives_every_pair_with_its_times() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    let scans: Vec<PathBuf> = (0..FRAMES).map(|k| sim.join(format!("velodyne/{k:06}.bin"))).collect();
    // KITTI's layout: times.txt beside velodyne/.
    std::fs::write(sim.join("times.txt"), "1.5\n1.6035\n1.7\n").unwrap();
    assert_ok(&halflow(&["flow", &s(&sim.join("velodyne")), "-o", "flow.mcap"], d), "flow DIR -o flow.mcap");
    let mut refs = Vec::new();
    for k in 0..FRAMES - 1 {
        let out = format!("pair{k}.npy");
        assert_ok(&halflow(&["flow", &s(&scans[k]), &s(&scans[k + 1]), "-o", &out], d), "flow A B");
        refs.push(d.join(out));
    }
    let pcs: Vec<Vec<[f32; 3]>> = scans.iter().map(|p| halflow::io::read_cloud(p).unwrap().points).collect();
    check_mcap(&d.join("flow.mcap"), &pcs, &refs, &[1_500_000_000, 1_603_500_000, 1_700_000_000], "velodyne");

    // Two clouds: one pair, 10 Hz from 0.
    assert_ok(&halflow(&["flow", &s(&scans[0]), &s(&scans[1]), "-o", "one.mcap"], d), "flow A B -o one.mcap");
    check_mcap(&d.join("one.mcap"), &pcs, &refs[..1], &[0, 100_000_000], "velodyne");
    let left: Vec<String> = names(d).into_iter().filter(|n| n.starts_with(".halflow")).collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}

#[test]
fn a_ros1_bag_gives_every_pair_in_its_frame_and_one_pair_with_pair() {
    if !have_rosbags() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d);
    write_recording(d, &["ros1", "sim", "rec.bag", "--frame-id", "lidar_top"]);
    assert_ok(&halflow(&["flow", "rec.bag", "--topic", "/points", "-o", "flow.mcap"], d), "flow bag -o flow.mcap");
    let rec = halflow::recording::Recording::open(&d.join("rec.bag")).unwrap();
    let mut pcs = Vec::new();
    rec.for_each_cloud("/points", &mut |_, c| {
        pcs.push(c.points);
        Ok(std::ops::ControlFlow::Continue(()))
    })
    .unwrap();
    let mut refs = Vec::new();
    for k in 0..FRAMES - 1 {
        let out = format!("pair{k}.npy");
        let (i, j) = (k.to_string(), (k + 1).to_string());
        assert_ok(&halflow(&["flow", "rec.bag", "--topic", "/points", "--pair", &i, &j, "-o", &out], d), "flow --pair");
        refs.push(d.join(out));
    }
    let stamps: Vec<u64> = (0..FRAMES as u64).map(|k| 1_700_000_000_000_000_000 + k * 100_000_000).collect();
    check_mcap(&d.join("flow.mcap"), &pcs, &refs, &stamps, "lidar_top");

    // --pair I J to an .mcap: that pair only.
    assert_ok(&halflow(&["flow", "rec.bag", "--topic", "/points", "--pair", "1", "2", "-o", "one.mcap"], d), "--pair to .mcap");
    check_mcap(&d.join("one.mcap"), &pcs[1..], &refs[1..], &stamps[1..], "lidar_top");
}

#[test]
fn bad_input_fails_with_one_line_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = simulate(d);
    let velodyne = s(&sim.join("velodyne"));
    assert_clean_failure(d, &["flow", &velodyne, "-o", "nowhere/f.mcap"], "nowhere/f.mcap", "f.mcap", "folder does not exist");
    assert_clean_failure(d, &["flow", &velodyne, "--viz", "v.png", "-o", "f.mcap"], "f.mcap", "--viz", "not for an .mcap");
    assert_clean_failure(d, &["flow", &velodyne, "--serve", "-o", "f.npy"], "f.npy", "f.npy", "give -o NAME.mcap");
    assert_clean_failure(d, &["flow", &velodyne, "--topic", "/points", "-o", "f.mcap"], "f.mcap", "velodyne", "for recordings");
    // A bad scan among good ones: refused before any work.
    let bad = d.join("bad");
    std::fs::create_dir(&bad).unwrap();
    for k in 0..FRAMES {
        std::fs::copy(sim.join(format!("velodyne/{k:06}.bin")), bad.join(format!("{k:06}.bin"))).unwrap();
    }
    std::fs::write(bad.join("000001.bin"), [0u8; 1001]).unwrap();
    assert_clean_failure(d, &["flow", "bad", "-o", "f.mcap"], "f.mcap", "000001.bin", "not a multiple of 16");
    std::fs::write(sim.join("times.txt"), "0\n0.1\n").unwrap();
    assert_clean_failure(d, &["flow", &velodyne, "-o", "f.mcap"], "f.mcap", "times.txt", "holds 2 times for 3 scans");

    // A failure mid-way (the last scan is all behind the sensor, out of the
    // region: found at its pair): no .mcap and no temporary file behind.
    std::fs::write(bad.join("000001.bin"), std::fs::read(sim.join("velodyne/000001.bin")).unwrap()).unwrap();
    let behind: Vec<u8> = [-20.0f32, 0.0, 0.0, 0.0].iter().cycle().take(400).flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(bad.join("000002.bin"), behind).unwrap();
    let before = names(d);
    let o = halflow(&["flow", "bad", "-o", "f.mcap"], d);
    assert!(!o.status.success());
    let err = stderr(&o);
    let last = err.lines().last().unwrap();
    assert!(last.starts_with("error: ") && last.contains("000002.bin") && last.contains("inside the region"), "{err}");
    assert_eq!(names(d), before, "files appeared or vanished:\n{err}");

    if !have_rosbags() {
        return;
    }
    write_recording(d, &["ros1", "sim", "rec.bag"]);
    let bag = std::fs::read(d.join("rec.bag")).unwrap();
    let not_cloud = "topic /status is std_msgs/String, not sensor_msgs/PointCloud2";
    assert_clean_failure(d, &["flow", "rec.bag", "--topic", "/status", "-o", "f.mcap"], "f.mcap", "rec.bag", not_cloud);
    assert_clean_failure(d, &["flow", "rec.bag", "-o", "f.mcap"], "f.mcap", "rec.bag", "/points (sensor_msgs/PointCloud2, 3");
    std::fs::write(d.join("cut.bag"), &bag[..bag.len() * 2 / 3]).unwrap();
    assert_clean_failure(
        d,
        &["flow", "cut.bag", "--topic", "/points", "-o", "f.mcap"],
        "f.mcap",
        "cut.bag",
        "truncated ROS 1 bag",
    );
}

/// A running `halflow`, killed if the test fails before it ends.
struct Running(std::process::Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl std::ops::Deref for Running {
    type Target = std::process::Child;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for Running {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

/// `halflow ARGS` in `d`, its stderr piped, its stdout discarded.
fn spawn(d: &Path, args: &[&str]) -> Running {
    let child = Command::new(env!("CARGO_BIN_EXE_halflow"))
        .args(args)
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    Running(child)
}

/// The running command's stderr lines, as they come.
fn stderr_lines(child: &mut std::process::Child) -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(|l| l.ok()) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The first line starting with `prefix` within a minute, less the prefix.
fn wait_for(lines: &std::sync::mpsc::Receiver<String>, prefix: &str) -> String {
    let end = Instant::now() + Duration::from_secs(60);
    while let Ok(line) = lines.recv_timeout(end.saturating_duration_since(Instant::now())) {
        if let Some(rest) = line.strip_prefix(prefix) {
            return rest.to_owned();
        }
    }
    panic!("no line starting {prefix:?}");
}

type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>;

/// A Foxglove WebSocket client: connected with the protocol's subprotocol,
/// subscribed to `topics` once advertised; returns the socket and the
/// subscription id of each topic.
fn subscribe(addr: &str, topics: &[&str]) -> (Socket, Vec<u32>) {
    use tungstenite::client::IntoClientRequest;
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request.headers_mut().insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
    let (mut ws, response) = tungstenite::connect(request).unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.websocket.v1");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    }
    let mut channels: Vec<(u64, String, String)> = Vec::new();
    while !topics.iter().all(|t| channels.iter().any(|c| c.1 == *t)) {
        if let tungstenite::Message::Text(text) = ws.read().unwrap() {
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    let schema = c["schemaName"].as_str().unwrap().to_owned();
                    channels.push((c["id"].as_u64().unwrap(), c["topic"].as_str().unwrap().to_owned(), schema));
                }
            }
        }
    }
    let names: std::collections::BTreeSet<(&str, &str)> = channels.iter().map(|c| (c.1.as_str(), c.2.as_str())).collect();
    let want =
        [(CLOUD_TOPIC, "foxglove.PointCloud"), (TF_TOPIC, "foxglove.FrameTransform"), (OBJECTS_TOPIC, "foxglove.SceneUpdate")];
    assert_eq!(names, want.into_iter().collect());
    let ids: Vec<u32> = (1..=topics.len() as u32).collect();
    let subs: Vec<serde_json::Value> = topics
        .iter()
        .zip(&ids)
        .map(|(t, id)| serde_json::json!({"id": id, "channelId": channels.iter().find(|c| c.1 == *t).unwrap().0}))
        .collect();
    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
    ws.send(tungstenite::Message::Text(msg.into())).unwrap();
    (ws, ids)
}

/// The next message data frame: subscription id, log time, payload.
fn next_message(ws: &mut Socket) -> (u32, u64, Vec<u8>) {
    loop {
        if let tungstenite::Message::Binary(b) = ws.read().unwrap() {
            if b[0] == 1 {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                return (sub, u64::from_le_bytes(b[5..13].try_into().unwrap()), b[13..].to_vec());
            }
        }
    }
}

#[test]
fn serve_publishes_live_and_ends_with_the_command() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d);
    let mut child = spawn(d, &["flow", "sim/velodyne", "-o", "live.mcap", "--serve", "127.0.0.1:0"]);
    let lines = stderr_lines(&mut child);
    let addr = wait_for(&lines, "serving Foxglove WebSocket on ws://");
    assert!(addr.starts_with("127.0.0.1:"), "{addr}");
    let (mut ws, subs) = subscribe(&addr, &[CLOUD_TOPIC]);
    let (sub, time, payload) = next_message(&mut ws);
    let cloud = PointCloud::decode(&payload[..]).unwrap();
    assert_eq!((sub, cloud.frame_id.as_str()), (subs[0], "velodyne"));
    assert_eq!(time % 100_000_000, 0, "a scan's time: {time}");
    assert!(!rows(&cloud).is_empty());
    assert!(child.wait().unwrap().success());
    assert!(std::net::TcpStream::connect(&addr).is_err(), "the server outlived the command");
    assert_eq!(of(&read_mcap(&d.join("live.mcap")), CLOUD_TOPIC).len(), FRAMES - 1);
}

#[test]
fn serve_wait_keeps_serving_the_last_pair_until_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(d);
    let mut child = spawn(d, &["flow", "sim/velodyne", "-o", "live.mcap", "--serve", "127.0.0.1:0", "--serve-wait"]);
    let lines = stderr_lines(&mut child);
    let addr = wait_for(&lines, "still serving on ws://");
    let addr = addr.split(':').take(2).collect::<Vec<_>>().join(":");
    assert!(d.join("live.mcap").is_file(), "the MCAP is complete before the wait");
    // A late client gets every transform and the last cloud at once.
    let (mut ws, subs) = subscribe(&addr, &[TF_TOPIC, CLOUD_TOPIC]);
    let mut got: Vec<(u32, u64)> = (0..FRAMES + 1).map(|_| next_message(&mut ws)).map(|(s, t, _)| (s, t)).collect();
    got.sort();
    let tf: Vec<(u32, u64)> = (0..FRAMES as u64).map(|k| (subs[0], k * 100_000_000)).collect();
    assert_eq!(got, [tf, vec![(subs[1], (FRAMES as u64 - 2) * 100_000_000)]].concat());
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let status = child.wait().unwrap();
    assert!(!status.success(), "Ctrl-C ends it");
    assert!(std::net::TcpStream::connect(&addr).is_err());
}
