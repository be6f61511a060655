//! A drive's flow for Foxglove: every consecutive pair of a scan sequence (a
//! folder of scans, a recording's topic, two messages of one, or arrays)
//! through [`scan_flow`], the ego-motions chained into the
//! sensor's poses, each pair published by a [`FlowPublisher`] (an MCAP file,
//! a live WebSocket server). `halflow flow ... -o flow.mcap` and the Python
//! binding's `write_mcap` are this.
//!
//! ```no_run
//! use halflow::recording::foxglove::FlowPublisher;
//! use halflow::scan_pipeline::drive::{drive_flow, Drive};
//! use halflow::scan_pipeline::ScanFlowOptions;
//! # fn main() -> halflow::Result<()> {
//! let engine = halflow::Engine::new(&halflow::default_weights(), &Default::default())?;
//! let drive = Drive::folder("data/kitti-00".as_ref())?;
//! let opts = ScanFlowOptions { frame: drive.frame(), ..Default::default() };
//! let mut out = FlowPublisher::new(Some("flow.mcap".as_ref()), None)?;
//! drive_flow(&engine, drive, &opts, &mut out, &mut |_| {})?;
//! out.finish()?;
//! # Ok(()) }
//! ```

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use super::{scan_flow, ScanFlow, ScanFlowOptions};
use crate::io::Frame;
use crate::odometry::Rigid;
use crate::recording::foxglove::{FlowPublisher, ObjectArrow, PairMessage, Published};
use crate::recording::{CloudStream, Recording, Stamp};
use crate::refine::Label;
use crate::{Engine, Error, Result};

/// The frame id of scans read from files or given as arrays (KITTI's sensor),
/// and of recorded clouds whose header has none.
pub const DEFAULT_FRAME_ID: &str = "velodyne";

/// Scan period where no times are given (10 Hz, a spinning LiDAR's).
pub const DEFAULT_PERIOD_NS: u64 = 100_000_000;

/// One scan of a drive: its rows as read (non-finite ones kept), its time,
/// its frame id, and its name for messages.
#[derive(Clone, Debug)]
pub struct DriveScan {
    /// Every row as read, in the drive's frame.
    pub points: Vec<[f32; 3]>,
    /// Its time: the header stamp, the times file's line, or 10 Hz.
    pub stamp: Stamp,
    /// The frame it is in, as Foxglove names it (its header's, else [`DEFAULT_FRAME_ID`]).
    pub frame_id: String,
    /// The file, `recording[topic #k]`, or `scan k`.
    pub name: PathBuf,
}

enum Source {
    Files(Vec<PathBuf>),
    Recording { rec: Recording, topic: String },
    Memory(Vec<DriveScan>),
}

/// A sequence of scans; its pairs are the consecutive ones.
pub struct Drive {
    source: Source,
    stamps: Vec<Stamp>,
    frame: Frame,
}

fn stamp_of_ns(ns: u64) -> Stamp {
    Stamp { sec: (ns / 1_000_000_000) as i64, nanosec: (ns % 1_000_000_000) as u32 }
}

/// `k` scans 0.1 s apart from time 0.
fn default_stamps(k: usize) -> Vec<Stamp> {
    (0..k as u64).map(|i| stamp_of_ns(i * DEFAULT_PERIOD_NS)).collect()
}

/// Seconds as a stamp: finite, from 0 to 2^32 s (Foxglove's range), to the
/// nanosecond of the shortest decimal that reads back as `t` (Rust writes no
/// exponent): 1700000000.35 is 1700000000 s and 350000000 ns, not the
/// binary value's 349999904 ns.
fn stamp_of_seconds(t: f64) -> Option<Stamp> {
    if !(0.0..4_294_967_296.0).contains(&t) {
        return None;
    }
    let text = t.to_string();
    let (int, frac) = text.split_once('.').unwrap_or((&text, ""));
    let sec: u64 = int.parse().ok()?;
    let digits: String = frac.chars().chain(std::iter::repeat('0')).take(9).collect();
    let round_up = frac.as_bytes().get(9).is_some_and(|d| *d >= b'5');
    let ns: u64 = digits.parse::<u64>().ok()? + round_up as u64;
    Some(stamp_of_ns(sec * 1_000_000_000 + ns))
}

/// A KITTI `times.txt`: one time in seconds per line, increasing, one per scan.
pub fn read_times(path: &Path, scans: usize) -> Result<Vec<Stamp>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut stamps: Vec<Stamp> = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let t: Option<f64> = line.trim().parse().ok();
        let stamp = t.and_then(stamp_of_seconds).ok_or_else(|| {
            Error::file(path, format!("line {}: {:?} is not a time in seconds from 0 to 2^32", i + 1, line.trim()))
        })?;
        if stamps.last().is_some_and(|last| *last >= stamp) {
            return Err(Error::file(path, format!("line {}: time {stamp} s does not come after the line before", i + 1)));
        }
        stamps.push(stamp);
    }
    if stamps.len() != scans {
        return Err(Error::file(path, format!("holds {} times for {scans} scans (one line per scan)", stamps.len())));
    }
    Ok(stamps)
}

/// Message `k` of `topic` in the recording at `path`, as messages name it: `path[topic #k]`.
fn message_name(path: &Path, topic: &str, k: usize) -> PathBuf {
    PathBuf::from(format!("{}[{topic} #{k}]", path.display()))
}

fn frame_id_or_default(frame_id: String) -> String {
    if frame_id.is_empty() {
        DEFAULT_FRAME_ID.to_string()
    } else {
        frame_id
    }
}

/// Reads every file once (in parallel) so that a bad one fails before any
/// work; the first bad one in order is the error.
fn check_files(files: &[PathBuf]) -> Result<()> {
    use rayon::prelude::*;
    let results: Vec<Result<()>> = files.par_iter().map(|f| crate::io::read_cloud(f).map(drop)).collect();
    results.into_iter().collect()
}

impl Drive {
    /// The point cloud files of `dir` (any readable extension: .bin, .npy,
    /// .ply, ...) sorted by name; times from a `times.txt` in `dir` or, as
    /// KITTI lays out a sequence, beside it; else 10 Hz from 0. The frame is
    /// the first file's default (Velodyne for .bin). Every file is read and
    /// checked now (and again when its pair comes).
    pub fn folder(dir: &Path) -> Result<Drive> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| crate::io::format_of(p).is_some() && p.is_file())
            .collect();
        files.sort();
        if files.len() < 2 {
            let exts: Vec<String> = crate::io::FORMATS.iter().map(|f| format!(".{}", f.ext)).collect();
            return Err(Error::file(dir, format!("needs at least 2 scans ({}), found {}", exts.join(", "), files.len())));
        }
        let beside = dir.parent().map(|p| p.join("times.txt"));
        let times = std::iter::once(dir.join("times.txt")).chain(beside).find(|p| p.is_file());
        let stamps = match times {
            Some(t) => read_times(&t, files.len())?,
            None => default_stamps(files.len()),
        };
        check_files(&files)?;
        let frame = crate::io::default_frame(&files[0]);
        Ok(Drive { source: Source::Files(files), stamps, frame })
    }

    /// Clouds from files, 10 Hz from 0 (two files: `halflow flow A B -o flow.mcap`), checked now.
    pub fn files(files: Vec<PathBuf>) -> Result<Drive> {
        if files.len() < 2 {
            return Err(Error::invalid(format!("a drive needs at least 2 scans, got {}", files.len())));
        }
        check_files(&files)?;
        let frame = crate::io::default_frame(&files[0]);
        Ok(Drive { stamps: default_stamps(files.len()), source: Source::Files(files), frame })
    }

    /// Every `sensor_msgs/PointCloud2` message of `topic`, each decoded and
    /// checked now (a bad one fails before any work); header times and frame
    /// ids; the Velodyne frame (ROS: x forward, y left, z up).
    pub fn recording(path: &Path, topic: &str) -> Result<Drive> {
        let rec = Recording::open(path)?;
        let stamps = rec.clouds(topic)?;
        if stamps.len() < 2 {
            return Err(Error::file(path, format!("needs at least 2 messages on {topic}, found {}", stamps.len())));
        }
        Ok(Drive { source: Source::Recording { rec, topic: topic.to_owned() }, stamps, frame: Frame::Velodyne })
    }

    /// Messages `i` and `j` (0-based) of `topic`: one pair.
    pub fn recording_pair(path: &Path, topic: &str, i: usize, j: usize) -> Result<Drive> {
        let rec = Recording::open(path)?;
        let mut scans: [Option<DriveScan>; 2] = [None, None];
        let mut count = 0;
        rec.for_each_cloud(topic, &mut |k, c| {
            count = k + 1;
            let scan = || DriveScan {
                points: c.points.clone(),
                stamp: c.stamp,
                frame_id: frame_id_or_default(c.frame_id.clone()),
                name: message_name(path, topic, k),
            };
            if k == i {
                scans[0] = Some(scan());
            }
            if k == j {
                scans[1] = Some(scan());
            }
            Ok(if k >= i.max(j) { ControlFlow::Break(()) } else { ControlFlow::Continue(()) })
        })?;
        match scans {
            [Some(a), Some(b)] => {
                let stamps = vec![a.stamp, b.stamp];
                Ok(Drive { source: Source::Memory(vec![a, b]), stamps, frame: Frame::Velodyne })
            }
            _ => Err(Error::file(path, format!("--pair {i} {j}: {topic} has {count} messages (indices 0..{count})"))),
        }
    }

    /// Scans held in memory, in `frame`; `stamps` in seconds (default 10 Hz from 0).
    pub fn arrays(scans: Vec<Vec<[f32; 3]>>, stamps: Option<&[f64]>, frame_id: &str, frame: Frame) -> Result<Drive> {
        if scans.len() < 2 {
            return Err(Error::invalid(format!("a drive needs at least 2 scans, got {}", scans.len())));
        }
        let stamps = match stamps {
            None => default_stamps(scans.len()),
            Some(s) if s.len() != scans.len() => {
                return Err(Error::invalid(format!("{} stamps for {} scans", s.len(), scans.len())))
            }
            Some(s) => s
                .iter()
                .map(|&t| stamp_of_seconds(t).ok_or_else(|| Error::invalid(format!("stamp {t}: not seconds from 0 to 2^32"))))
                .collect::<Result<_>>()?,
        };
        let frame_id = frame_id_or_default(frame_id.to_owned());
        let scans = scans
            .into_iter()
            .zip(&stamps)
            .enumerate()
            .map(|(k, (points, &stamp))| DriveScan {
                points,
                stamp,
                frame_id: frame_id.clone(),
                name: format!("scan {k}").into(),
            })
            .collect();
        Ok(Drive { source: Source::Memory(scans), stamps, frame })
    }

    /// Scans in the drive.
    pub fn len(&self) -> usize {
        self.stamps.len()
    }

    /// Whether the drive has no scan (never, once made).
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }

    /// Each scan's time.
    pub fn stamps(&self) -> &[Stamp] {
        &self.stamps
    }

    /// The frame the scans are in unless told otherwise.
    pub fn frame(&self) -> Frame {
        self.frame
    }

    /// The scans in order, read (or decoded on a thread) as they are taken.
    fn scans(self) -> Scans {
        match self.source {
            Source::Files(files) => Scans::Files(files.into_iter().zip(self.stamps).collect::<Vec<_>>().into_iter()),
            Source::Recording { rec, topic } => {
                let stream = rec.stream(&topic, 0);
                Scans::Recording { stream, path: rec.path().to_path_buf(), topic, next: 0 }
            }
            Source::Memory(scans) => Scans::Memory(scans.into_iter()),
        }
    }
}

enum Scans {
    Files(std::vec::IntoIter<(PathBuf, Stamp)>),
    Recording { stream: CloudStream, path: PathBuf, topic: String, next: usize },
    Memory(std::vec::IntoIter<DriveScan>),
}

impl Scans {
    fn next_scan(&mut self) -> Result<DriveScan> {
        let gone = || Error::invalid("no scan left");
        match self {
            Scans::Files(files) => {
                let (path, stamp) = files.next().ok_or_else(gone)?;
                let points = crate::io::read_cloud(&path)?.points;
                Ok(DriveScan { points, stamp, frame_id: DEFAULT_FRAME_ID.into(), name: path })
            }
            Scans::Recording { stream, path, topic, next } => {
                let name = message_name(path, topic, *next);
                *next += 1;
                let c = stream.next().ok_or_else(|| Error::file(&name, "fewer messages than the first pass counted"))??;
                Ok(DriveScan { points: c.points, stamp: c.stamp, frame_id: frame_id_or_default(c.frame_id), name })
            }
            Scans::Memory(scans) => scans.next().ok_or_else(gone),
        }
    }
}

/// One pair done, for progress and notes.
pub struct PairReport<'a> {
    /// 0-based, of [`Drive::len`] - 1 pairs.
    pub index: usize,
    /// The pair's scans.
    pub pc1: &'a DriveScan,
    /// The scan after PC1.
    pub pc2: &'a DriveScan,
    /// The pair's flow, labels and refinement (its notes, ...), in the drive's frame.
    pub flow: &'a ScanFlow,
    /// Moving objects published.
    pub objects: usize,
}

/// What [`drive_flow`] did.
#[derive(Clone, Debug)]
pub struct DriveSummary {
    /// Pairs published.
    pub pairs: usize,
    /// The sensor's pose at each scan in `odom` (the first scan's frame).
    pub poses: Vec<Rigid>,
    /// Messages published.
    pub published: Published,
}

/// A [`scan_flow`] error about PC1 or PC2 named by the scan's name.
fn named(e: Error, pc1: &Path, pc2: &Path) -> Error {
    let Error::Invalid(msg) = &e else { return e };
    for (tag, name) in [("PC1", pc1), ("PC2", pc2)] {
        if let Some(rest) = msg.strip_prefix(tag) {
            return Error::file(name, rest.trim_start_matches(':').trim_start());
        }
    }
    e
}

/// The motion of a moving object against the static world over the pair,
/// in PC1's frame: where its transform puts its centroid, taken back by the
/// ego-motion, less where it was (a parked car: about zero).
fn object_motion(ego: &Rigid, object: &Rigid, centroid: [f32; 3]) -> [f64; 3] {
    let c = centroid.map(f64::from);
    let back = ego.inverse().apply(object.apply(c));
    [0, 1, 2].map(|k| back[k] - c[k])
}

/// Every consecutive pair of `drive` through [`scan_flow`] with `opts` (its
/// frame is the scans'), published to `out`: PC1's cloud with the flow and
/// labels (refinement off: every label unknown), the sensor's pose at PC1
/// chained from the ego-motions (refinement off: the network flow's rigid
/// fit), an arrow per moving object; then the last scan's pose. Stops at
/// the first failed pair (drop `out` then: it leaves no file).
pub fn drive_flow(
    engine: &Engine,
    drive: Drive,
    opts: &ScanFlowOptions,
    out: &mut FlowPublisher,
    on_pair: &mut dyn FnMut(&PairReport<'_>),
) -> Result<DriveSummary> {
    let pairs = drive.len().saturating_sub(1);
    let mut scans = drive.scans();
    let mut pc1 = scans.next_scan()?;
    let mut poses = vec![Rigid::identity()];
    for index in 0..pairs {
        let pc2 = scans.next_scan()?;
        let flow = scan_flow(engine, &pc1.points, &pc2.points, opts).map_err(|e| named(e, &pc1.name, &pc2.name))?;
        let (labels, ego, objects): (Vec<u8>, Rigid, Vec<ObjectArrow>) = match &flow.refined {
            Some(r) => {
                let labels = flow.labels.as_ref().map_or(vec![], |l| l.iter().map(|l| *l as u8).collect());
                let ego = r.ego.transform;
                let objects = r
                    .objects
                    .iter()
                    .map(|o| ObjectArrow {
                        centroid: o.centroid,
                        motion: object_motion(&ego, &o.transform, o.centroid),
                        points: o.rows.len(),
                    })
                    .collect();
                (labels, ego, objects)
            }
            None => {
                let fit = crate::refine::network_fit(&pc1.points, &flow.flow).unwrap_or_else(Rigid::identity);
                (vec![Label::Unknown as u8; pc1.points.len()], fit, vec![])
            }
        };
        let pose = poses[index];
        out.publish(&PairMessage {
            stamp: pc1.stamp,
            next_stamp: pc2.stamp,
            frame_id: &pc1.frame_id,
            points: &pc1.points,
            flow: &flow.flow,
            labels: &labels,
            pose,
            objects: &objects,
        })
        .map_err(|e| match e {
            Error::Invalid(m) => Error::file(&pc1.name, m),
            e => e,
        })?;
        // Static points move by the ego-motion E (PC1 to PC2 coordinates): the sensor by E⁻¹.
        poses.push(pose.compose(&ego.inverse()));
        on_pair(&PairReport { index, pc1: &pc1, pc2: &pc2, flow: &flow, objects: objects.len() });
        pc1 = pc2;
    }
    out.publish_pose(pc1.stamp, &pc1.frame_id, &poses[pairs]).map_err(|e| match e {
        Error::Invalid(m) => Error::file(&pc1.name, m),
        e => e,
    })?;
    Ok(DriveSummary { pairs, poses, published: out.published() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("times.txt");
        std::fs::write(&path, "0.000000e+00\n1.036224e-01\n\n2.072e-01\n").unwrap();
        let got = read_times(&path, 3).unwrap();
        assert_eq!(got[1], Stamp { sec: 0, nanosec: 103_622_400 });
        let err = read_times(&path, 4).unwrap_err().to_string();
        assert!(err.ends_with("times.txt: holds 3 times for 4 scans (one line per scan)"), "{err}");
        std::fs::write(&path, "0.1\n0.1\n").unwrap();
        assert!(read_times(&path, 2).unwrap_err().to_string().contains("line 2: time 0.100000000 s does not come after"));
        std::fs::write(&path, "0\nnan\n").unwrap();
        assert!(read_times(&path, 2).unwrap_err().to_string().contains("line 2: \"nan\" is not a time"));
        assert_eq!(stamp_of_seconds(1.5), Some(Stamp { sec: 1, nanosec: 500_000_000 }));
        assert_eq!(stamp_of_seconds(1_700_000_000.35), Some(Stamp { sec: 1_700_000_000, nanosec: 350_000_000 }));
        assert_eq!(stamp_of_seconds(1.036224e-1), Some(Stamp { sec: 0, nanosec: 103_622_400 }));
        assert_eq!(stamp_of_seconds(0.9999999996), Some(Stamp { sec: 1, nanosec: 0 }));
        assert_eq!(stamp_of_seconds(2e-9), Some(Stamp { sec: 0, nanosec: 2 }));
        assert_eq!(stamp_of_seconds(-1.0), None);
    }

    #[test]
    fn folders_list_scans_by_name_with_their_times() {
        let dir = tempfile::tempdir().unwrap();
        let scans = dir.path().join("velodyne");
        std::fs::create_dir(&scans).unwrap();
        for name in ["000001.bin", "000000.bin", "README.md"] {
            std::fs::write(scans.join(name), [0u8; 16]).unwrap();
        }
        let drive = Drive::folder(&scans).unwrap();
        assert_eq!((drive.len(), drive.frame()), (2, Frame::Velodyne));
        assert_eq!(drive.stamps()[1], Stamp { sec: 0, nanosec: 100_000_000 });
        let Source::Files(files) = &drive.source else { panic!() };
        assert!(files[0].ends_with("000000.bin"));
        // KITTI: times.txt beside the velodyne folder.
        std::fs::write(dir.path().join("times.txt"), "5\n5.5\n").unwrap();
        assert_eq!(Drive::folder(&scans).unwrap().stamps()[1], Stamp { sec: 5, nanosec: 500_000_000 });
        std::fs::remove_file(scans.join("000001.bin")).unwrap();
        assert!(Drive::folder(&scans).err().unwrap().to_string().contains("needs at least 2 scans"));
    }

    #[test]
    fn errors_name_the_scan_and_objects_move_against_the_world() {
        let (a, b) = (Path::new("a.bin"), Path::new("b.bin"));
        assert_eq!(named(Error::invalid("PC2: only 1 of 2"), a, b).to_string(), "b.bin: only 1 of 2");
        assert_eq!(named(Error::invalid("PC1 has no points"), a, b).to_string(), "a.bin: has no points");
        // The sensor moves 1 m forward (static points come 1 m closer); a car ahead moves 2 m forward.
        let ego = Rigid::translation([-1.0, 0.0, 0.0]);
        let car = Rigid::translation([1.0, 0.0, 0.0]);
        assert_eq!(object_motion(&ego, &car, [10.0, 0.0, 0.0]), [2.0, 0.0, 0.0]);
        assert_eq!(object_motion(&ego, &ego, [10.0, 0.0, 0.0]), [0.0; 3], "a parked car");
    }
}
