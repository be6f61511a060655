//! Recordings as scan sequences: `sensor_msgs/PointCloud2` messages of one
//! topic from a ROS 1 bag (`.bag`), a ROS 2 bag (its folder, or one `.db3` or
//! `.mcap` storage file) or a plain MCAP file. Pure Rust plus the bundled
//! SQLite, no GPU. Compression: ROS 1 chunks (bz2, lz4, by the `rosbag`
//! crate), MCAP chunks (zstd, lz4, by `mcap`), ROS 2 bags' zstd per message
//! (recognised by the zstd magic) or per storage file (`.db3.zstd`, `.mcap.zstd`).
//!
//! Messages come in the order stored (ROS 1 chunks and MCAP in file order;
//! `.db3`, which has no order of its own, by receive timestamp then row, as
//! `ros2 bag play`); a ROS 2 bag folder's storage files in name order.
//! [`Recording::clouds`] checks the whole topic before it returns, so a bad
//! message fails before any work, and [`Recording::stream`] decodes them
//! again one by one on a thread while the caller works.
//!
//! [`decode_pointcloud2`] is the entry point from bytes (for fuzzing).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

pub mod foxglove;
mod mcap;
mod pointcloud2;
mod ros1_bag;
mod ros2_db3;

pub use pointcloud2::{Encoding, PointCloud2, Stamp};

/// A topic as the recording declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Topic {
    pub name: String,
    pub msg_type: String,
    /// `ros1`, `cdr`, ...: how its messages are serialized.
    pub encoding: String,
}

/// Called per message with its topic, receive/log time (ns) and bytes.
pub(crate) type Visitor<'a> = dyn FnMut(&Topic, u64, &[u8]) -> Result<ControlFlow<()>> + 'a;

/// A topic with its message count, for listings.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic, e.g. `/velodyne_points`.
    pub name: String,
    /// Its message type, e.g. `sensor_msgs/msg/PointCloud2`.
    pub msg_type: String,
    /// Messages recorded on it.
    pub count: u64,
}

/// `a (T, n messages), b (...)`: one line.
pub fn describe_topics(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "no topics".into();
    }
    let list: Vec<String> = topics.iter().map(|t| format!("{} ({}, {} messages)", t.name, t.msg_type, t.count)).collect();
    list.join(", ")
}

/// Decodes one serialized PointCloud2; errors name `name` (the file, or the file and message).
pub fn decode_pointcloud2(bytes: &[u8], encoding: Encoding, name: &Path) -> Result<PointCloud2> {
    pointcloud2::decode(bytes, encoding).map_err(|m| Error::file(name, m))
}

/// A crate's error message on one line.
pub(crate) fn one_line(e: &dyn std::fmt::Display) -> String {
    crate::error::one_line(&e.to_string())
}

#[derive(Clone, Debug)]
enum Storage {
    Ros1(PathBuf),
    Mcap(PathBuf),
    Db3(PathBuf),
    /// A ROS 2 bag's `compression_mode: file` storage files.
    McapZstd(PathBuf),
    Db3Zstd(PathBuf),
}

impl Storage {
    fn path(&self) -> &Path {
        match self {
            Storage::Ros1(p) | Storage::Mcap(p) | Storage::Db3(p) | Storage::McapZstd(p) | Storage::Db3Zstd(p) => p,
        }
    }
}

/// An opened recording: its path and its storage file(s).
#[derive(Clone, Debug)]
pub struct Recording {
    path: PathBuf,
    files: Vec<Storage>,
}

fn ext_of(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// `mcap`, `db3`, `bag`, or with a ROS 2 bag's file compression `mcap.zstd`, `db3.zstd`.
fn storage_ext(path: &Path) -> String {
    let ext = ext_of(path);
    if ext == "zstd" {
        return format!("{}.zstd", ext_of(&path.with_extension("")));
    }
    ext
}

/// `name_10.db3` after `name_9.db3`: the split index compared as a number.
fn split_key(path: &Path) -> (String, u64, String) {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (base, num) = stem.split_at(stem.len() - digits);
    (base.to_owned(), num.parse().unwrap_or(0), stem.clone())
}

impl Recording {
    /// Whether `path` looks like a recording: a `.bag`, `.mcap` or `.db3`
    /// file (or a ROS 2 bag's `.mcap.zstd`, `.db3.zstd`), or a folder with a ROS 2 bag's `metadata.yaml`.
    pub fn is_recording(path: &Path) -> bool {
        if path.is_dir() {
            return path.join("metadata.yaml").is_file();
        }
        matches!(storage_ext(path).as_str(), "bag" | "mcap" | "db3" | "mcap.zstd" | "db3.zstd")
    }

    /// Opens a `.bag`, `.mcap` or `.db3` file (or `.zstd` one) or a ROS 2 bag folder;
    /// the storage files are checked to be regular files, not read yet.
    pub fn open(path: &Path) -> Result<Recording> {
        let storage = |p: &Path| match storage_ext(p).as_str() {
            "bag" => Some(Storage::Ros1(p.to_path_buf())),
            "mcap" => Some(Storage::Mcap(p.to_path_buf())),
            "db3" => Some(Storage::Db3(p.to_path_buf())),
            "mcap.zstd" => Some(Storage::McapZstd(p.to_path_buf())),
            "db3.zstd" => Some(Storage::Db3Zstd(p.to_path_buf())),
            _ => None,
        };
        let files = if path.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| Error::io(path, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| storage(p).is_some() && ext_of(p) != "bag")
                .collect();
            found.sort_by_key(|p| split_key(p));
            let kinds: std::collections::BTreeSet<String> =
                found.iter().map(|p| storage_ext(p).trim_end_matches(".zstd").to_owned()).collect();
            if kinds.len() > 1 {
                return Err(Error::file(path, "ROS 2 bag folder holds both .db3 and .mcap files"));
            }
            if found.is_empty() {
                return Err(Error::file(path, "no .db3 or .mcap storage file in this ROS 2 bag folder"));
            }
            found.iter().filter_map(|p| storage(p)).collect()
        } else {
            let s = storage(path)
                .ok_or_else(|| Error::file(path, "not a recording (supported: .bag, .mcap, .db3, a ROS 2 bag folder)"))?;
            vec![s]
        };
        // A pipe, a device or a folder named like a storage file: refused now, named.
        for file in &files {
            crate::io::limits::open_regular(file.path(), NEEDS_A_FILE)?;
        }
        Ok(Recording { path: path.to_path_buf(), files })
    }

    /// The path it was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every message of every storage file in order (`only`: of that topic).
    fn visit(&self, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
        let mut done = false;
        for file in &self.files {
            let mut g = |t: &Topic, time: u64, data: &[u8]| {
                let flow = f(t, time, data)?;
                done = flow.is_break();
                Ok(flow)
            };
            match file {
                Storage::Ros1(p) => ros1_bag::visit(p, only, &mut g)?,
                Storage::Mcap(p) => mcap::visit(p, only, &mut g)?,
                Storage::Db3(p) => ros2_db3::visit(p, only, &mut g)?,
                Storage::McapZstd(p) => mcap::visit_bytes(p, &unzstd(p)?, only, &mut g)?,
                Storage::Db3Zstd(p) => {
                    // SQLite reads files only: decompress to a temporary one (removed when dropped).
                    let tmp = tempfile::Builder::new().prefix(".halflow-db3-").tempfile().map_err(|e| Error::io(p, e))?;
                    std::fs::write(tmp.path(), unzstd(p)?).map_err(|e| Error::io(tmp.path(), e))?;
                    ros2_db3::visit_as(tmp.path(), p, only, &mut g)?
                }
            }
            if done {
                break;
            }
        }
        Ok(())
    }

    /// The topics by name with their message counts (reads every message).
    pub fn topics(&self) -> Result<Vec<TopicInfo>> {
        let mut topics: Vec<TopicInfo> = Vec::new();
        self.visit(None, &mut |t, _, _| {
            match topics.iter_mut().find(|x| x.name == t.name) {
                Some(x) => x.count += 1,
                None => topics.push(TopicInfo { name: t.name.clone(), msg_type: t.msg_type.clone(), count: 1 }),
            }
            Ok(ControlFlow::Continue(()))
        })?;
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(topics)
    }

    /// Calls `f` with each cloud of `topic` in order (index, cloud) until it breaks.
    pub fn for_each_cloud(&self, topic: &str, f: &mut dyn FnMut(usize, PointCloud2) -> Result<ControlFlow<()>>) -> Result<()> {
        let mut k = 0;
        let mut seen = false;
        self.visit(Some(topic), &mut |t, time, data| {
            seen = true;
            let encoding = message_encoding(t).map_err(|m| Error::file(&self.path, m))?;
            let cloud = message_bytes(data, encoding)
                .and_then(|data| pointcloud2::decode(&data, encoding))
                .map_err(|m| Error::file(&self.path, format!("{} message {k} (time {time} ns): {m}", t.name)))?;
            k += 1;
            f(k - 1, cloud)
        })?;
        if !seen {
            let topics = self.topics()?;
            return Err(Error::file(&self.path, format!("no messages on topic {topic}; topics: {}", describe_topics(&topics))));
        }
        Ok(())
    }

    /// Checks every message of `topic` (decodes each) and returns their header stamps.
    pub fn clouds(&self, topic: &str) -> Result<Vec<Stamp>> {
        let mut stamps = Vec::new();
        self.for_each_cloud(topic, &mut |_, c| {
            stamps.push(c.stamp);
            Ok(ControlFlow::Continue(()))
        })?;
        Ok(stamps)
    }

    /// The clouds of `topic` from index `start` on, decoded on a thread a
    /// couple of messages ahead of the consumer; dropping the stream stops it.
    pub fn stream(&self, topic: &str, start: usize) -> CloudStream {
        let (tx, rx) = std::sync::mpsc::sync_channel(2);
        let (rec, topic) = (self.clone(), topic.to_owned());
        std::thread::spawn(move || {
            let result = rec.for_each_cloud(&topic, &mut |k, cloud| {
                if k < start {
                    return Ok(ControlFlow::Continue(()));
                }
                // A closed receiver: the consumer is done.
                Ok(if tx.send(Ok(cloud)).is_ok() { ControlFlow::Continue(()) } else { ControlFlow::Break(()) })
            });
            if let Err(e) = result {
                let _ = tx.send(Err(e));
            }
        });
        CloudStream { rx }
    }
}

/// The serialization of a topic's messages, when it is a PointCloud2 topic.
fn message_encoding(t: &Topic) -> std::result::Result<Encoding, String> {
    if !matches!(t.msg_type.as_str(), "sensor_msgs/PointCloud2" | "sensor_msgs/msg/PointCloud2") {
        return Err(format!("topic {} is {}, not sensor_msgs/PointCloud2", t.name, t.msg_type));
    }
    match t.encoding.as_str() {
        "ros1" => Ok(Encoding::Ros1),
        "cdr" => Ok(Encoding::Cdr),
        e => Err(format!("topic {}: unsupported message encoding {e:?} (supported: ros1, cdr)", t.name)),
    }
}

/// Why a recording's storage file must be a regular file, for the error.
const NEEDS_A_FILE: &str = "recordings are memory-mapped or read by SQLite";

/// The file at `path`, open, and its bytes memory-mapped, read only (the ROS 1
/// reader hands the open file on to the crate).
fn map_file(path: &Path) -> Result<(std::fs::File, memmap2::Mmap)> {
    // Only a regular file is mapped: a device's map is endless or fails, a pipe's open blocks.
    let (file, _) = crate::io::limits::open_regular(path, NEEDS_A_FILE)?;
    // SAFETY: the map is read only; like any reader of a file, one that another
    // process truncates while we read it gives wrong bytes (here possibly SIGBUS).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
    Ok((file, map))
}

/// A `compression_mode: file` storage file, decompressed.
fn unzstd(path: &Path) -> Result<Vec<u8>> {
    let (file, size) = crate::io::limits::open_regular(path, NEEDS_A_FILE)?;
    unzstd_capped(file, size, UNZSTD_FLOOR).map_err(|e| Error::file(path, e))
}

/// Storage files decompress to at most [`UNZSTD_RATIO`] times their size, or
/// this much, whichever is more: recorded sensor data compresses a few times,
/// a zstd bomb (a few KiB of RLE blocks) by tens of thousands.
const UNZSTD_FLOOR: u64 = 1 << 30;
const UNZSTD_RATIO: u64 = 1024;

/// `compressed` (`size` bytes) decompressed, at most the storage file's cap.
fn unzstd_capped(compressed: impl std::io::Read, size: u64, floor: u64) -> std::result::Result<Vec<u8>, String> {
    let cap = size.saturating_mul(UNZSTD_RATIO).max(floor);
    zstd_decode_capped(compressed, cap).map_err(|e| format!("zstd: {}", one_line(&e)))?.ok_or_else(|| {
        format!(
            "zstd: decompresses to more than {cap} bytes (the cap: {UNZSTD_RATIO} times the file's {size} bytes, at least {floor}): not a recording"
        )
    })
}

/// zstd-decoded bytes, or `None` past `cap` bytes: read through `take`, so a
/// decompression bomb stops at the cap instead of filling memory.
fn zstd_decode_capped(compressed: impl std::io::Read, cap: u64) -> std::io::Result<Option<Vec<u8>>> {
    use std::io::Read;
    let mut out = Vec::new();
    zstd::stream::Decoder::new(compressed)?.take(cap.saturating_add(1)).read_to_end(&mut out)?;
    Ok((out.len() as u64 <= cap).then_some(out))
}

/// Frame magic of zstd, as ROS 2 bags' `compression_mode: message` stores each message.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];
/// A serialized PointCloud2's length is a u32: no message decompresses to more.
const MAX_MESSAGE_BYTES: u64 = u32::MAX as u64 + 1024;

/// The message's serialized bytes: as stored, or decompressed when a ROS 2 bag
/// compressed each message (CDR starts with 0x00, so the zstd magic is unambiguous).
fn message_bytes(data: &[u8], encoding: Encoding) -> std::result::Result<std::borrow::Cow<'_, [u8]>, String> {
    if encoding != Encoding::Cdr || !data.starts_with(&ZSTD_MAGIC) {
        return Ok(data.into());
    }
    zstd_decode_capped(data, MAX_MESSAGE_BYTES)
        .map_err(|e| format!("zstd-compressed message: {}", one_line(&e)))?
        .map(Into::into)
        .ok_or_else(|| format!("zstd-compressed message decompresses to more than {MAX_MESSAGE_BYTES} bytes"))
}

/// Decoded clouds in order; see [`Recording::stream`].
pub struct CloudStream {
    rx: std::sync::mpsc::Receiver<Result<PointCloud2>>,
}

impl Iterator for CloudStream {
    type Item = Result<PointCloud2>;
    fn next(&mut self) -> Option<Self::Item> {
        self.rx.recv().ok()
    }
}

#[cfg(test)]
mod tests;
