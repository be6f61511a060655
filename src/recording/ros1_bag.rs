//! ROS 1 bags (format 2.0) through the `rosbag` crate: the chunks are read in
//! file order, each chunk's connection records name the topics.
//!
//! The crate trusts the bag header's `index_pos` (it slices the memory map
//! with it), so the header is checked here first: a truncated bag, or one
//! whose recording was cut before the index was written, fails with a message
//! instead of a panic. So are the chunk records' headers: the crate reserves a
//! compressed chunk's declared uncompressed size before it decompresses.

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::path::Path;

use rosbag::{ChunkRecord, MessageRecord, RosBag};

use super::{map_file, one_line, Topic, Visitor};
use crate::{Error, Result};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// The bag header record is padded to 4 KiB by every writer; more is not a bag header.
const MAX_HEADER: u32 = 1 << 20;

/// A chunk holds messages up to the writer's chunk threshold (768 KiB by
/// default) or one larger message: more than the readers' decoded-payload cap
/// (2 GiB) uncompressed is not a chunk read here (bz2 has no useful bound of
/// its own; lz4 gives at most 255 bytes per byte).
const MAX_CHUNK: u64 = crate::io::limits::MAX_DECODED_BYTES;

/// Where the chunk section starts and the index section starts, from the bag
/// header record of the file's bytes `map`.
fn chunk_section(path: &Path, map: &[u8]) -> Result<(u64, u64)> {
    let size = map.len() as u64;
    let head = &map[..map.len().min(MAGIC.len() + 4 + MAX_HEADER as usize + 4)];
    if !head.starts_with(MAGIC) {
        return Err(Error::file(path, "not a ROS 1 bag (no #ROSBAG V2.0 line)"));
    }
    let bad = || Error::file(path, "truncated or malformed ROS 1 bag header record");
    let u32_at = |at: usize| -> Option<u32> { Some(u32::from_le_bytes(head.get(at..at + 4)?.try_into().ok()?)) };
    let header_len = u32_at(MAGIC.len()).filter(|&n| n <= MAX_HEADER).ok_or_else(bad)? as usize;
    let fields_at = MAGIC.len() + 4;
    let mut fields = head.get(fields_at..fields_at + header_len).ok_or_else(bad)?;
    let mut index_pos = None;
    while fields.len() >= 4 {
        let n = u32::from_le_bytes(fields[..4].try_into().unwrap()) as usize;
        let field = fields.get(4..4 + n).ok_or_else(bad)?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            index_pos = Some(u64::from_le_bytes(v.try_into().map_err(|_| bad())?));
        }
        fields = &fields[4 + n..];
    }
    let data_len = u32_at(fields_at + header_len).ok_or_else(bad)? as u64;
    let start = (fields_at + header_len + 4) as u64 + data_len;
    let index_pos = index_pos.ok_or_else(bad)?;
    if index_pos == 0 {
        return Err(Error::file(path, "ROS 1 bag has no index (recording not closed?): reindex it with `rosbag reindex`"));
    }
    if index_pos > size {
        return Err(Error::file(
            path,
            format!("truncated ROS 1 bag: the index starts at byte {index_pos}, the file is {size} bytes"),
        ));
    }
    if index_pos < start {
        return Err(Error::file(path, format!("malformed ROS 1 bag: index_pos {index_pos} is inside the bag header")));
    }
    Ok((start, index_pos))
}

/// Checks the declared uncompressed size of each compressed chunk in the chunk
/// section (`section`, at byte `start` of the file); a record it cannot read
/// the crate then reports.
fn check_chunks(path: &Path, section: &[u8], start: u64) -> Result<()> {
    let u32_at =
        |b: &[u8], at: usize| -> Option<usize> { Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize) };
    let mut at = 0;
    // A record: header length (u32), header fields (u32 length, `name=value`), data length (u32), data.
    while let Some(header_len) = u32_at(section, at) {
        let (Some(mut fields), Some(data_len)) = (section.get(at + 4..at + 4 + header_len), u32_at(section, at + 4 + header_len))
        else {
            break;
        };
        let (mut op, mut compression, mut size) = (None, None, None);
        while let Some(n) = u32_at(fields, 0) {
            let Some(field) = fields.get(4..4 + n) else { break };
            if let Some(v) = field.strip_prefix(b"op=") {
                op = v.first().copied();
            } else if let Some(v) = field.strip_prefix(b"compression=") {
                compression = Some(v);
            } else if let Some(v) = field.strip_prefix(b"size=") {
                size = v.try_into().ok().map(u32::from_le_bytes);
            }
            fields = &fields[4 + n..];
        }
        if let (Some(0x05), Some(compression), Some(size)) = (op, compression, size) {
            let max = match compression {
                b"lz4" => (256 * data_len as u64 + 1024).min(MAX_CHUNK),
                b"bz2" => MAX_CHUNK,
                _ => u64::MAX, // none: the crate checks the size against the data
            };
            if size as u64 > max {
                let c = String::from_utf8_lossy(compression);
                return Err(Error::file(
                    path,
                    format!(
                        "malformed ROS 1 bag: the chunk at byte {} declares {size} bytes from {data_len} {c}-compressed bytes (at most {max})",
                        start + at as u64
                    ),
                ));
            }
        }
        at += 8 + header_len + data_len;
    }
    Ok(())
}

/// A path that opens the very file `file` is: the crate takes only a path and
/// maps it again, and the header it then trusts must be the one checked here,
/// not that of a file put at `path` in between. Linux names an open file
/// `/proc/self/fd/N`; elsewhere `path` itself.
fn same_file(path: &Path, file: &std::fs::File) -> std::path::PathBuf {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let fd = std::path::PathBuf::from(format!("/proc/self/fd/{}", file.as_raw_fd()));
        if fd.exists() {
            return fd;
        }
    }
    let _ = file;
    path.to_path_buf()
}

/// Every message in file order (`only`: of that topic), with its topic and receive time.
pub(super) fn visit(path: &Path, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    let (file, map) = map_file(path)?;
    let (start, index_pos) = chunk_section(path, &map)?;
    let section = map.get(start as usize..index_pos as usize).unwrap_or_default();
    check_chunks(path, section, start)?;
    let bag = RosBag::new(same_file(path, &file)).map_err(|e| Error::io(path, e))?;
    let bad = |e: rosbag::Error, at: &str| Error::file(path, format!("malformed ROS 1 bag: {at}: {}", one_line(&e)));
    // Connection id -> topic; a message on an id not yet seen is an error (the format puts connections first).
    let mut connections: HashMap<u32, Topic> = HashMap::new();
    for (k, chunk) in bag.chunk_records().enumerate() {
        let chunk = match chunk.map_err(|e| bad(e, &format!("chunk record {k}")))? {
            ChunkRecord::Chunk(c) => c,
            ChunkRecord::IndexData(_) => continue,
        };
        for record in chunk.messages() {
            match record.map_err(|e| bad(e, &format!("in chunk {k}")))? {
                MessageRecord::Connection(c) => {
                    let topic = Topic { name: c.topic.to_owned(), msg_type: c.tp.to_owned(), encoding: "ros1".into() };
                    connections.insert(c.id, topic);
                }
                MessageRecord::MessageData(m) => {
                    let topic = connections.get(&m.conn_id).ok_or_else(|| {
                        Error::file(path, format!("malformed ROS 1 bag: message on connection {} before its record", m.conn_id))
                    })?;
                    if only.is_some_and(|t| t != topic.name) {
                        continue;
                    }
                    if let ControlFlow::Break(()) = f(topic, m.time, m.data)? {
                        return Ok(());
                    }
                }
            }
        }
    }
    Ok(())
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::same_file;

    #[test]
    fn the_crate_reads_the_file_that_was_checked_even_if_the_path_is_replaced() {
        let dir = std::env::temp_dir().join(format!("halflow-same-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.bag");
        std::fs::write(&path, b"checked").unwrap();
        let file = std::fs::File::open(&path).unwrap();
        std::fs::write(dir.join("b.bag"), b"swapped in").unwrap();
        std::fs::rename(dir.join("b.bag"), &path).unwrap();
        let read = std::fs::read(same_file(&path, &file)).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(read, b"checked");
    }
}
