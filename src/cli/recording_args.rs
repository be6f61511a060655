//! Recordings as inputs of `halflow odometry` (a topic as the scan sequence)
//! and `halflow flow` (two messages of a topic): `--topic`, `--pair`, and
//! the scan source the commands iterate.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use halflow::io::{self, Cloud, Frame};
use halflow::recording::{describe_topics, PointCloud2, Recording, Stamp};
use halflow::scan_flow::Region;
use halflow::{Error, Result};
use rayon::prelude::*;

use super::common::{check_region, FrameArg};

/// What recordings look like, for the error messages.
pub(super) const KINDS: &str = "a ROS 1 .bag, a ROS 2 bag folder or its .db3/.mcap file, or an .mcap";

/// The scans of `halflow odometry`: a folder's `.bin` files or a recording's topic.
pub enum Scans {
    Folder(Vec<PathBuf>),
    Recording { rec: Recording, topic: String, stamps: Vec<Stamp> },
}

/// Opens `input` as a recording when it is one (then `topic` is needed),
/// else as a folder listed by `folder`. Every message of the topic is checked here.
pub fn scans(input: &Path, topic: Option<&str>, folder: impl Fn(&Path) -> Result<Vec<PathBuf>>) -> Result<Scans> {
    if !Recording::is_recording(input) {
        if topic.is_some() {
            return Err(Error::file(input, format!("--topic is for recordings ({KINDS}), this is not one")));
        }
        return folder(input).map(Scans::Folder);
    }
    let rec = Recording::open(input)?;
    let topic = needs_topic(&rec, topic)?;
    let stamps = rec.clouds(&topic)?;
    if stamps.len() < 2 {
        return Err(Error::file(input, format!("needs at least 2 messages on {topic}, found {}", stamps.len())));
    }
    Ok(Scans::Recording { rec, topic, stamps })
}

/// The topic, or an error listing the recording's topics (one line, exit 1).
pub(super) fn needs_topic(rec: &Recording, topic: Option<&str>) -> Result<String> {
    match topic {
        Some(t) => Ok(t.to_owned()),
        None => {
            let topics = rec.topics()?;
            Err(Error::file(rec.path(), format!("a recording needs --topic; its topics: {}", describe_topics(&topics))))
        }
    }
}

/// A cloud as the folder reader gives it: coordinates and intensity.
fn cloud_of(c: PointCloud2) -> Cloud {
    Cloud { points: c.points, intensity: c.intensity }
}

/// Network-frame points of a scan, exactly as `scan_flow::read_velodyne_scan`
/// makes them from a `.bin`: non-finite points dropped, Velodyne (REP 103) to net.
fn velodyne_scan(mut cloud: Cloud) -> Vec<[f32; 3]> {
    io::drop_non_finite(&mut cloud);
    let mut points = cloud.points;
    Frame::Velodyne.convert_all(Frame::Net, &mut points);
    points
}

impl Scans {
    pub fn len(&self) -> usize {
        match self {
            Scans::Folder(files) => files.len(),
            Scans::Recording { stamps, .. } => stamps.len(),
        }
    }

    /// Scan `i`'s name for messages: its file, or its [`message_name`].
    pub fn name(&self, i: usize) -> PathBuf {
        match self {
            Scans::Folder(files) => files[i].clone(),
            Scans::Recording { rec, topic, .. } => message_name(rec.path(), topic, i),
        }
    }

    /// Reads every scan from `start` on and checks each has at least 3 points
    /// in `region` ([`check_region`]); the first bad one (in order) is the error.
    /// (Scans are Velodyne-frame, converted to the network frame as read.)
    pub fn check_all(&self, start: usize, region: Region, hints: &str) -> Result<()> {
        let check = |i: usize, scan: Result<Vec<[f32; 3]>>| check_region(&self.name(i), &scan?, Frame::Velodyne, region, hints);
        match self {
            Scans::Folder(files) => {
                let results: Vec<Result<()>> = (start..files.len())
                    .into_par_iter()
                    .map(|i| check(i, halflow::scan_flow::read_velodyne_scan(&files[i])))
                    .collect();
                results.into_iter().collect()
            }
            Scans::Recording { .. } => {
                let mut reader = self.reader(start);
                (start..self.len()).try_for_each(|i| check(i, reader.next_scan()))
            }
        }
    }

    /// The scans from index `start` on, in order.
    pub fn reader(&self, start: usize) -> ScanReader<'_> {
        match self {
            Scans::Folder(files) => ScanReader::Folder(files[start.min(files.len())..].iter()),
            Scans::Recording { rec, topic, .. } => {
                ScanReader::Recording { stream: rec.stream(topic, start), path: rec.path(), topic, next: start }
            }
        }
    }

    /// The files (or the recording) the scans are read from: outputs must not be one of them.
    pub fn input_paths(&self) -> Vec<&Path> {
        match self {
            Scans::Folder(files) => files.iter().map(PathBuf::as_path).collect(),
            Scans::Recording { rec, .. } => vec![rec.path()],
        }
    }

    /// For a recording, the times file written beside the poses `poses`.
    pub fn times_path(&self, poses: &Path) -> Option<PathBuf> {
        matches!(self, Scans::Recording { .. }).then(|| times_path(poses))
    }

    /// For a recording: `<stem>.times.txt` beside `poses` with the header
    /// stamp of each of the first `n` scans (seconds, 9 decimals), line k for pose k.
    pub fn write_times(&self, poses: &Path, n: usize) -> Result<Option<PathBuf>> {
        let Scans::Recording { stamps, .. } = self else { return Ok(None) };
        let path = times_path(poses);
        io::atomic_write(&path, |w| stamps.iter().take(n).try_for_each(|s| writeln!(w, "{s}")))?;
        Ok(Some(path))
    }
}

/// Message `k` of `topic` in the recording at `path`, as messages name it: `path[topic #k]`.
fn message_name(path: &Path, topic: &str, k: usize) -> PathBuf {
    PathBuf::from(format!("{}[{topic} #{k}]", path.display()))
}

/// `poses.txt` -> `poses.times.txt`.
pub fn times_path(poses: &Path) -> PathBuf {
    let stem = poses.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    poses.with_file_name(format!("{stem}.times.txt"))
}

/// Sequential network-frame scans; see [`Scans::reader`].
pub enum ScanReader<'a> {
    Folder(std::slice::Iter<'a, PathBuf>),
    Recording { stream: halflow::recording::CloudStream, path: &'a Path, topic: &'a str, next: usize },
}

impl ScanReader<'_> {
    pub fn next_scan(&mut self) -> Result<Vec<[f32; 3]>> {
        match self {
            ScanReader::Folder(files) => {
                let path = files.next().ok_or_else(|| Error::invalid("no scan left"))?;
                halflow::scan_flow::read_velodyne_scan(path)
            }
            ScanReader::Recording { stream, path, topic, next } => {
                let name = message_name(path, topic, *next);
                *next += 1;
                let cloud = stream.next().ok_or_else(|| Error::file(&name, "fewer messages than the first pass counted"))??;
                let points = velodyne_scan(cloud_of(cloud));
                if points.is_empty() {
                    return Err(Error::file(&name, "no points with finite coordinates"));
                }
                Ok(points)
            }
        }
    }
}

/// `--topic` and `--pair` of `halflow flow`.
#[derive(clap::Args, Clone, Debug)]
pub struct FlowRecordingArgs {
    /// With a recording as PC1 (ROS 1 .bag, ROS 2 bag folder or its .db3/.mcap, .mcap):
    /// the sensor_msgs/PointCloud2 topic.
    #[arg(long)]
    pub topic: Option<String>,
    /// With a recording: the flow from its message I to message J of --topic (0-based);
    /// an .mcap output without it takes every consecutive pair.
    #[arg(long, num_args = 2, value_names = ["I", "J"])]
    pub pair: Option<Vec<usize>>,
}

/// One cloud of `halflow flow`: its name in messages, its points, its default frame.
pub struct FlowInput {
    pub name: PathBuf,
    pub cloud: Cloud,
    pub default_frame: Frame,
}

/// The two clouds of `halflow flow`: two files, or messages I and J of a recording's topic
/// (Velodyne frame by default: ROS clouds are x forward, y left, z up), and the
/// float64 origin both were moved by (files far from the origin: io::read_pair_local).
pub fn flow_inputs(pc1: &Path, pc2: Option<&Path>, r: &FlowRecordingArgs) -> Result<([FlowInput; 2], [f64; 3])> {
    let files = |p1: &Path, p2: &Path| -> Result<([FlowInput; 2], [f64; 3])> {
        let pair = io::read_pair_local(p1, p2)?;
        let input = |p: &Path, cloud| FlowInput { name: p.to_path_buf(), cloud, default_frame: FrameArg::default_for(p) };
        Ok(([input(p1, pair.pc1), input(p2, pair.pc2)], pair.origin))
    };
    let is_rec = Recording::is_recording(pc1);
    let (Some(pair), true, None) = (&r.pair, is_rec, pc2) else {
        return match (pc2, is_rec) {
            (Some(pc2), false) if r.pair.is_none() && r.topic.is_none() => files(pc1, pc2),
            (_, false) if r.topic.is_some() || r.pair.is_some() => {
                Err(Error::file(pc1, format!("--topic and --pair are for recordings ({KINDS}), this is not one")))
            }
            (None, false) => Err(Error::invalid("flow needs two clouds (PC1 PC2), or a recording with --topic and --pair I J")),
            (Some(_), true) => Err(Error::file(pc1, "a recording takes --topic T --pair I J instead of a second cloud")),
            _ => Err(Error::file(pc1, "a recording needs --pair I J (the two message indices of --topic)")),
        };
    };
    let rec = Recording::open(pc1)?;
    let topic = needs_topic(&rec, r.topic.as_deref())?;
    let (i, j) = (pair[0], pair[1]);
    let mut clouds: [Option<Cloud>; 2] = [None, None];
    let mut count = 0;
    rec.for_each_cloud(&topic, &mut |k, c| {
        count = k + 1;
        match (k == i, k == j) {
            (true, true) => clouds = [Some(cloud_of(c.clone())), Some(cloud_of(c))],
            (true, false) => clouds[0] = Some(cloud_of(c)),
            (false, true) => clouds[1] = Some(cloud_of(c)),
            _ => {}
        }
        Ok(if k >= i.max(j) { ControlFlow::Break(()) } else { ControlFlow::Continue(()) })
    })?;
    let name = |k: usize| message_name(pc1, &topic, k);
    for (k, c) in [(i, &clouds[0]), (j, &clouds[1])] {
        if c.as_ref().is_some_and(|c| c.is_empty()) {
            return Err(Error::file(name(k), "no points (empty point cloud)"));
        }
    }
    match clouds {
        [Some(a), Some(b)] => Ok((
            [
                FlowInput { name: name(i), cloud: a, default_frame: Frame::Velodyne },
                FlowInput { name: name(j), cloud: b, default_frame: Frame::Velodyne },
            ],
            [0.0; 3],
        )),
        _ => Err(Error::file(pc1, format!("--pair {i} {j}: {topic} has {count} messages (indices 0..{count})"))),
    }
}
