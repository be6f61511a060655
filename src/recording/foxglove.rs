//! Scene flow for Foxglove, through Foxglove's SDK (its protobuf `foxglove.*`
//! schemas): per pair of scans a `foxglove.PointCloud` of PC1 with its flow and
//! labels, the sensor's pose as a `foxglove.FrameTransform` from a fixed
//! [`ODOM_FRAME`], and a `foxglove.SceneUpdate` with an arrow per moving
//! object; written to an MCAP file (through a temporary file in its folder,
//! renamed when complete) and/or served live over the Foxglove WebSocket
//! protocol. No GPU: the caller computes the flow.
//!
//! The server ([`live`]) speaks the protocol under both its names; a client
//! that subscribes late gets the latest cloud and scene and every transform
//! so far at once, so it shows the last pair, in place, whenever it joins.

pub mod live;

use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::messages::{
    packed_element_field::NumericType, scene_entity_deletion, ArrowPrimitive, Color, FrameTransform, KeyValuePair,
    PackedElementField, PointCloud, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp, Vector3,
};
use foxglove::{Context, Encode, McapWriterHandle, PartialMetadata, RawChannel};
use tempfile::NamedTempFile;

use super::Stamp;
use crate::odometry::Rigid;
use crate::{Error, Result};

/// The cloud topic: PC1 with fields x y z flow_x flow_y flow_z (float32) and label (uint8).
pub const CLOUD_TOPIC: &str = "/halflow/flow";
/// The sensor's pose per scan (`odom` → the scan's frame).
pub const TF_TOPIC: &str = "/tf";
/// An arrow per moving object, per pair.
pub const OBJECTS_TOPIC: &str = "/halflow/objects";
/// The fixed frame the poses are chained in: the first scan's sensor frame.
pub const ODOM_FRAME: &str = "odom";
/// Where `--serve` listens by default: loopback only.
pub const DEFAULT_SERVE: &str = "127.0.0.1:8765";

/// Bytes per point of the cloud: six float32 and the label, padded to 4 bytes.
pub const POINT_STRIDE: u32 = 28;

/// A moving object of one pair, as its arrow shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectArrow {
    /// Centroid in PC1's frame (metres).
    pub centroid: [f32; 3],
    /// Its own motion over the pair, against the static world, in PC1's frame (metres).
    pub motion: [f64; 3],
    /// Points of PC1 on it.
    pub points: usize,
}

/// One pair as published: PC1 (its rows: non-finite ones are left out), the
/// flow and label of each row, the sensor's pose at PC1 and the moving objects.
#[derive(Clone, Debug)]
pub struct PairMessage<'a> {
    /// PC1's header time (the message's log time too).
    pub stamp: Stamp,
    /// PC2's: the arrows last until then, and give the objects' speed.
    pub next_stamp: Stamp,
    /// PC1's frame (the cloud's, and the pose's child frame).
    pub frame_id: &'a str,
    /// PC1's rows, in its frame.
    pub points: &'a [[f32; 3]],
    /// The flow of each row (PC1 to PC2 coordinates, metres; NaN where none).
    pub flow: &'a [[f32; 3]],
    /// 0 static, 1 moving, 2 unknown (the refinement's labels).
    pub labels: &'a [u8],
    /// Pose of the sensor at PC1 in [`ODOM_FRAME`].
    pub pose: Rigid,
    /// The pair's moving objects.
    pub objects: &'a [ObjectArrow],
}

/// What was published so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Published {
    /// `foxglove.PointCloud` messages.
    pub clouds: usize,
    /// `foxglove.FrameTransform` messages.
    pub transforms: usize,
    /// `foxglove.SceneUpdate` messages.
    pub scene_updates: usize,
}

/// `--serve ADDR`: `HOST:PORT` (an IP address, or `localhost`) or a bare `PORT` on loopback.
pub fn parse_serve_address(s: &str) -> std::result::Result<(String, u16), String> {
    let bad = || format!("{s:?}: expected HOST:PORT or PORT (e.g. {DEFAULT_SERVE})");
    if let Ok(port) = s.parse::<u16>() {
        return Ok(("127.0.0.1".into(), port));
    }
    if let Ok(addr) = s.parse::<SocketAddr>() {
        return Ok((addr.ip().to_string(), addr.port()));
    }
    match s.rsplit_once(':') {
        Some(("localhost", port)) => Ok(("127.0.0.1".into(), port.parse().map_err(|_| bad())?)),
        _ => Err(bad()),
    }
}

/// A live WebSocket server; it stops when dropped.
pub struct LiveServer {
    server: live::Server,
}

impl LiveServer {
    /// The address it listens on (the port the OS gave for port 0).
    pub fn address(&self) -> SocketAddr {
        self.server.address()
    }

    /// Stops the server, closing its connections (as dropping it does).
    pub fn stop(self) {}
}

/// The MCAP being written: the SDK's writer over a temporary file beside the output.
struct McapOut {
    handle: McapWriterHandle<BufWriter<NamedTempFile>>,
    path: PathBuf,
}

/// One topic: the SDK's channel (to the MCAP) and its id on the server.
struct Topic {
    raw: Arc<RawChannel>,
    id: u32,
}

/// Publishes pairs to an MCAP file, a WebSocket server, or both.
pub struct FlowPublisher {
    // Kept alive with its channels.
    _context: Arc<Context>,
    cloud: Topic,
    tf: Topic,
    scene: Topic,
    mcap: Option<McapOut>,
    server: Option<LiveServer>,
    published: Published,
}

/// The topic's SDK channel, and its advertisement (protobuf, the SDK's schema).
fn topic<T: Encode>(ctx: &Arc<Context>, name: &str, id: u32, keep_all: bool) -> (Topic, live::Channel) {
    let raw = ctx.channel_builder(name).build::<T>().into_inner();
    let schema = T::get_schema().expect("the SDK's messages have schemas");
    let advertised = live::Channel {
        id,
        topic: name.to_owned(),
        encoding: T::get_message_encoding(),
        schema_name: schema.name.clone(),
        schema: schema.data.to_vec(),
        keep_all,
    };
    (Topic { raw, id }, advertised)
}

fn sdk_error(path: &Path, what: &str, e: impl std::fmt::Display) -> Error {
    Error::file(path, format!("{what}: {}", super::one_line(&e)))
}

impl FlowPublisher {
    /// Opens the outputs: an MCAP at `mcap` (a temporary file beside it until
    /// [`finish`](Self::finish)) and/or a server listening on `serve` (host, port).
    pub fn new(mcap: Option<&Path>, serve: Option<(&str, u16)>) -> Result<FlowPublisher> {
        let context = Context::new();
        // A late subscriber gets the latest cloud and scene, and every transform.
        let (cloud, c1) = topic::<PointCloud>(&context, CLOUD_TOPIC, 1, false);
        let (tf, c2) = topic::<FrameTransform>(&context, TF_TOPIC, 2, true);
        let (scene, c3) = topic::<SceneUpdate>(&context, OBJECTS_TOPIC, 3, false);
        let mcap = match mcap {
            Some(path) => {
                let dir = match path.parent() {
                    Some(d) if !d.as_os_str().is_empty() => d,
                    _ => Path::new("."),
                };
                let tmp = tempfile::Builder::new()
                    .prefix(".halflow-tmp-")
                    .tempfile_in(dir)
                    .map_err(|e| Error::file(path, format!("cannot write: {e}")))?;
                let options = foxglove::McapWriteOptions::new().library(concat!("halflow ", env!("CARGO_PKG_VERSION")));
                let handle = context
                    .mcap_writer_with_options(options)
                    .create(BufWriter::new(tmp))
                    .map_err(|e| sdk_error(path, "cannot write", e))?;
                Some(McapOut { handle, path: path.to_path_buf() })
            }
            None => None,
        };
        let server = match serve {
            Some((host, port)) => {
                let name = concat!("halflow ", env!("CARGO_PKG_VERSION"));
                let server = live::Server::start(host, port, name, vec![c1, c2, c3])
                    .map_err(|e| Error::invalid(format!("--serve {host}:{port}: {e}")))?;
                Some(LiveServer { server })
            }
            None => None,
        };
        Ok(FlowPublisher { _context: context, cloud, tf, scene, mcap, server, published: Published::default() })
    }

    /// Where the server listens, when there is one.
    pub fn server_address(&self) -> Option<SocketAddr> {
        self.server.as_ref().map(LiveServer::address)
    }

    /// What was published so far.
    pub fn published(&self) -> Published {
        self.published
    }

    fn log<T: Encode>(&self, topic: &Topic, msg: &T, log_time: u64) {
        let mut bytes = Vec::with_capacity(msg.encoded_len().unwrap_or(0));
        // Encoding into a Vec cannot fail (it grows).
        msg.encode(&mut bytes).expect("encoding into a Vec");
        topic.raw.log_with_meta(&bytes, PartialMetadata::with_log_time(log_time));
        if let Some(s) = &self.server {
            s.server.publish(topic.id, log_time, bytes);
        }
    }

    /// The MCAP's chunk written out: a failed write shows here, not at the end.
    fn flush(&self) -> Result<()> {
        match &self.mcap {
            Some(m) => m.handle.flush().map_err(|e| sdk_error(&m.path, "cannot write", e)),
            None => Ok(()),
        }
    }

    /// Publishes one pair: its cloud, the sensor's pose at PC1, its objects.
    pub fn publish(&mut self, pair: &PairMessage<'_>) -> Result<()> {
        let n = pair.points.len();
        assert!(pair.flow.len() == n && pair.labels.len() == n, "one flow row and label per point");
        let time = timestamp(pair.stamp)?;
        let log_time = time.total_nanos();
        let mut data = Vec::with_capacity(n * POINT_STRIDE as usize);
        for ((p, f), l) in pair.points.iter().zip(pair.flow).zip(pair.labels) {
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            for v in p.iter().chain(f) {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&[*l, 0, 0, 0]);
        }
        let field = |name: &str, offset: u32, t: NumericType| PackedElementField { name: name.into(), offset, r#type: t as i32 };
        let mut fields: Vec<PackedElementField> = ["x", "y", "z", "flow_x", "flow_y", "flow_z"]
            .iter()
            .enumerate()
            .map(|(i, name)| field(name, 4 * i as u32, NumericType::Float32))
            .collect();
        fields.push(field("label", 24, NumericType::Uint8));
        let cloud = PointCloud {
            timestamp: Some(time),
            frame_id: pair.frame_id.into(),
            pose: Some(pose(&Rigid::identity())),
            point_stride: POINT_STRIDE,
            fields,
            data: data.into(),
        };
        self.log(&self.cloud, &cloud, log_time);
        self.published.clouds += 1;
        self.publish_pose(pair.stamp, pair.frame_id, &pair.pose)?;
        let update = scene(pair, time)?;
        self.log(&self.scene, &update, log_time);
        self.published.scene_updates += 1;
        self.flush()
    }

    /// Publishes the sensor's pose at `stamp` (`odom` → `frame_id`): each pair's
    /// PC1 does it; the last scan's pose comes this way after the last pair.
    pub fn publish_pose(&mut self, stamp: Stamp, frame_id: &str, pose: &Rigid) -> Result<()> {
        let time = timestamp(stamp)?;
        let p = self::pose(pose);
        let tf = FrameTransform {
            timestamp: Some(time),
            parent_frame_id: ODOM_FRAME.into(),
            child_frame_id: frame_id.into(),
            translation: p.position,
            rotation: p.orientation,
        };
        self.log(&self.tf, &tf, time.total_nanos());
        self.published.transforms += 1;
        self.flush()
    }

    /// Closes the MCAP and renames it into place; returns the server, still
    /// serving (drop it to stop it). Dropping the publisher instead leaves no MCAP.
    pub fn finish(mut self) -> Result<Option<LiveServer>> {
        if let Some(m) = self.mcap.take() {
            let path = m.path;
            let writer = m.handle.close().map_err(|e| sdk_error(&path, "cannot write", e))?;
            let tmp = writer.into_inner().map_err(|e| Error::io(&path, e.into_error()))?;
            tmp.as_file().sync_all().map_err(|e| Error::io(&path, e))?;
            // tempfile creates 0600 files; outputs are ordinary user files.
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
            }
            tmp.persist(&path).map_err(|e| Error::io(&path, e.error))?;
        }
        Ok(self.server.take())
    }
}

/// A header stamp as Foxglove's time (unsigned seconds since the epoch).
fn timestamp(s: Stamp) -> Result<Timestamp> {
    u32::try_from(s.sec)
        .ok()
        .and_then(|sec| Timestamp::new_checked(sec, s.nanosec))
        .ok_or_else(|| Error::invalid(format!("time {s} s: Foxglove takes times from 0 to {} s", u32::MAX)))
}

fn quaternion(r: &nalgebra::Rotation3<f64>) -> Quaternion {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(r);
    Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

fn pose(t: &Rigid) -> Pose {
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|i, j| t.rotation[i][j]));
    let [x, y, z] = t.translation;
    Pose { position: Some(Vector3 { x, y, z }), orientation: Some(quaternion(&r)) }
}

/// The pair's scene: every earlier arrow deleted, one arrow per object from
/// its centroid along its motion, lasting until PC2's time.
fn scene(pair: &PairMessage<'_>, time: Timestamp) -> Result<SceneUpdate> {
    let dt = (timestamp(pair.next_stamp)?.total_nanos() as f64 - time.total_nanos() as f64) * 1e-9;
    let lifetime = (dt > 0.0).then(|| foxglove::messages::Duration::new((dt as i32).max(0), ((dt.fract()) * 1e9) as u32));
    let entities = pair
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let v = nalgebra::Vector3::from(o.motion);
            let length = v.norm();
            let r = nalgebra::Rotation3::rotation_between(&nalgebra::Vector3::x(), &v)
                .unwrap_or_else(|| nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), std::f64::consts::PI));
            let [x, y, z] = o.centroid.map(f64::from);
            let head = (0.3 * length).clamp(0.05, 0.5);
            let arrow = ArrowPrimitive {
                pose: Some(Pose { position: Some(Vector3 { x, y, z }), orientation: Some(quaternion(&r)) }),
                shaft_length: (length - head).max(0.0),
                shaft_diameter: 0.1,
                head_length: head,
                head_diameter: 0.3,
                color: Some(Color { r: 1.0, g: 0.0, b: 1.0, a: 1.0 }),
            };
            let kv = |key: &str, value: String| KeyValuePair { key: key.into(), value };
            let mut metadata = vec![kv("points", o.points.to_string()), kv("motion_m", format!("{length:.3}"))];
            if dt > 0.0 {
                metadata.push(kv("speed_m_per_s", format!("{:.3}", length / dt)));
            }
            SceneEntity {
                timestamp: Some(time),
                frame_id: pair.frame_id.into(),
                id: format!("object-{i}"),
                lifetime,
                frame_locked: false,
                metadata,
                arrows: vec![arrow],
                ..Default::default()
            }
        })
        .collect();
    let all = SceneEntityDeletion { timestamp: Some(time), r#type: scene_entity_deletion::Type::All as i32, id: String::new() };
    Ok(SceneUpdate { deletions: vec![all], entities })
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;

    /// Every message of the MCAP at `path`: (topic, schema name, log time, bytes).
    fn read(path: &Path) -> Vec<(String, String, u64, Vec<u8>)> {
        let bytes = std::fs::read(path).unwrap();
        ::mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                (m.channel.topic.clone(), schema, m.log_time, m.data.into_owned())
            })
            .collect()
    }

    #[test]
    fn serve_addresses() {
        assert_eq!(parse_serve_address("8765").unwrap(), ("127.0.0.1".into(), 8765));
        assert_eq!(parse_serve_address("0.0.0.0:9000").unwrap(), ("0.0.0.0".into(), 9000));
        assert_eq!(parse_serve_address("[::1]:9000").unwrap(), ("::1".into(), 9000));
        assert_eq!(parse_serve_address("localhost:1").unwrap(), ("127.0.0.1".into(), 1));
        assert!(parse_serve_address("drive.bag").unwrap_err().contains("HOST:PORT"));
        assert!(parse_serve_address("1.2.3.4:99999").is_err());
    }

    #[test]
    fn a_pair_becomes_a_cloud_a_transform_and_a_scene() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flow.mcap");
        let mut out = FlowPublisher::new(Some(&path), None).unwrap();
        let points = [[1.0, 2.0, 3.0], [f32::NAN, 0.0, 0.0], [4.0, 5.0, 6.0]];
        let flow = [[0.1, 0.2, 0.3], [f32::NAN; 3], [0.4, 0.5, 0.6]];
        let objects = [ObjectArrow { centroid: [4.0, 5.0, 6.0], motion: [0.0, 2.0, 0.0], points: 1 }];
        let stamp = Stamp { sec: 1_700_000_000, nanosec: 5 };
        let next = Stamp { sec: 1_700_000_000, nanosec: 100_000_005 };
        let pose = Rigid::translation([1.0, 0.0, 0.0]);
        let pair = PairMessage {
            stamp,
            next_stamp: next,
            frame_id: "velodyne",
            points: &points,
            flow: &flow,
            labels: &[0, 2, 1],
            pose,
            objects: &objects,
        };
        out.publish(&pair).unwrap();
        out.publish_pose(next, "velodyne", &Rigid::identity()).unwrap();
        assert_eq!(out.published(), Published { clouds: 1, transforms: 2, scene_updates: 1 });
        assert!(!path.exists(), "the MCAP appears once finished");
        assert!(out.finish().unwrap().is_none());
        let messages = read(&path);
        let names: Vec<(&str, &str)> = messages.iter().map(|(t, s, _, _)| (t.as_str(), s.as_str())).collect();
        assert_eq!(
            names,
            [
                (CLOUD_TOPIC, "foxglove.PointCloud"),
                (TF_TOPIC, "foxglove.FrameTransform"),
                (OBJECTS_TOPIC, "foxglove.SceneUpdate"),
                (TF_TOPIC, "foxglove.FrameTransform")
            ]
        );
        assert_eq!(messages[0].2, 1_700_000_000_000_000_005);
        let cloud = PointCloud::decode(&messages[0].3[..]).unwrap();
        assert_eq!((cloud.frame_id.as_str(), cloud.point_stride), ("velodyne", POINT_STRIDE));
        let names: Vec<&str> = cloud.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z", "flow_x", "flow_y", "flow_z", "label"]);
        assert_eq!(cloud.data.len(), 2 * POINT_STRIDE as usize, "the non-finite row is left out");
        let f32_at = |at: usize| f32::from_le_bytes(cloud.data[at..at + 4].try_into().unwrap());
        assert_eq!([f32_at(28), f32_at(28 + 20), cloud.data[28 + 24] as f32], [4.0, 0.6, 1.0]);
        let tf = FrameTransform::decode(&messages[1].3[..]).unwrap();
        assert_eq!((tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()), (ODOM_FRAME, "velodyne"));
        assert_eq!(tf.translation.unwrap().x, 1.0);
        assert_eq!(tf.rotation.unwrap().w, 1.0);
        let update = SceneUpdate::decode(&messages[2].3[..]).unwrap();
        assert_eq!(update.entities.len(), 1);
        let arrow = &update.entities[0].arrows[0];
        assert!((arrow.shaft_length + arrow.head_length - 2.0).abs() < 1e-9);
        // +x turned onto +y: a quarter turn about z.
        let q = arrow.pose.as_ref().unwrap().orientation.as_ref().unwrap();
        assert!((q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9 && (q.w - q.z).abs() < 1e-9, "{q:?}");
        let speed = update.entities[0].metadata.iter().find(|kv| kv.key == "speed_m_per_s").unwrap();
        assert_eq!(speed.value, "20.000");
    }

    #[test]
    fn a_dropped_publisher_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flow.mcap");
        let mut out = FlowPublisher::new(Some(&path), None).unwrap();
        out.publish_pose(Stamp::default(), "velodyne", &Rigid::identity()).unwrap();
        drop(out);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let err = FlowPublisher::new(Some(&dir.path().join("no/such/flow.mcap")), None).err().unwrap().to_string();
        assert!(err.contains("flow.mcap: cannot write"), "{err}");
        let late = timestamp(Stamp { sec: -1, nanosec: 0 }).unwrap_err().to_string();
        assert!(late.contains("Foxglove takes times"), "{late}");
    }
}
