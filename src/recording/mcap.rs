//! MCAP files (plain, or the storage of a ROS 2 bag) through the `mcap`
//! crate's sans-io record reader: file order, chunks decompressed (lz4,
//! zstd) and their CRCs checked, the end magic required (a cut recording is
//! an error, not a silently shorter sequence).
//!
//! The crate trusts record lengths inside a chunk unless given a record
//! length limit (without one, a length near 2^64 overflows in it, and a
//! compressed chunk's record reserves and zero-fills whatever it claims). The
//! limit is checked here first: each chunk's uncompressed size must be one
//! its compression can reach from its compressed bytes, and no record may be
//! longer than the file or the largest such chunk, nor (uncompressed) run past
//! its chunk's end; no chunk may claim more than the readers' decoded-payload
//! cap (2 GiB), so a record's zero-filled buffer stays bounded. Likewise each string of a
//! schema or channel record must fit in its record before the crate parses it.

use std::ops::ControlFlow;
use std::path::Path;

use mcap::read::ChannelAccumulator;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::{map_file, one_line, Topic, Visitor};
use crate::io::limits::MAX_DECODED_BYTES;
use crate::{Error, Result};

/// Every message in file order (`only`: of that topic), with its topic and log time.
pub(super) fn visit(path: &Path, only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    visit_bytes(path, &map_file(path)?.1, only, f)
}

/// How many times its compressed size a chunk can decompress to: lz4 (a
/// sequence's length bytes give at most 255 bytes each), zstd (a 4-byte RLE
/// block gives at most 128 KiB); `None` for a compression the crate rejects.
fn max_ratio(compression: &[u8]) -> Option<u64> {
    match compression {
        b"" => Some(1),
        b"lz4" => Some(256),
        b"zstd" => Some(32768),
        _ => None,
    }
}

/// The longest record the file's chunks can hold: its length, or its largest
/// chunk's uncompressed size once each is checked against [`max_ratio`]. The
/// walk over the top-level records, up to the footer, fails on one that runs
/// past the end of the file, and stops at a chunk header it cannot read (the
/// crate then reports it).
fn record_length_limit(path: &Path, map: &[u8]) -> Result<usize> {
    let u64_at = |at: usize| -> Option<u64> { Some(u64::from_le_bytes(map.get(at..at.checked_add(8)?)?.try_into().ok()?)) };
    let mut limit = map.len() as u64;
    let mut at = mcap::MAGIC.len();
    while let (Some(&opcode), Some(len)) = (map.get(at), u64_at(at + 1)) {
        if opcode == mcap::records::op::FOOTER {
            break; // the end magic follows
        }
        let body = at + 9;
        // The crate reads a chunk's records before it sees that the chunk runs past the end of the file.
        let Some(end) = usize::try_from(len).ok().and_then(|len| body.checked_add(len)).filter(|&end| end <= map.len()) else {
            return Err(Error::file(
                path,
                format!(
                    "malformed MCAP: the record at byte {at} (opcode {opcode:#04x}, {len} bytes) runs past the end of the file"
                ),
            ));
        };
        if opcode == mcap::records::op::CHUNK {
            // Chunk: start and end time, uncompressed size (u64), CRC (u32), compression (u32 length + name), records length (u64).
            let name_len = map.get(body + 28..body + 32).map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize);
            let name = name_len.and_then(|n| map.get(body + 32..(body + 32).checked_add(n)?));
            let (Some(uncompressed), Some(name)) = (u64_at(body + 16), name) else { break };
            let Some(compressed) = u64_at(body + 32 + name.len()) else { break };
            let records_at = body + 40 + name.len();
            let records = usize::try_from(compressed).ok().and_then(|n| map.get(records_at..records_at.checked_add(n)?));
            if let (b"", Some(mut records)) = (name, records) {
                // Uncompressed: each record (opcode, u64 length, body) must end inside the chunk.
                while !records.is_empty() {
                    let len = records.get(1..9).map(|b| u64::from_le_bytes(b.try_into().unwrap()));
                    let Some(end) = len.and_then(|n| usize::try_from(n).ok()?.checked_add(9)).filter(|&e| e <= records.len())
                    else {
                        return Err(Error::file(
                            path,
                            format!("malformed MCAP: a record in the chunk at byte {at} runs past the chunk's end"),
                        ));
                    };
                    records = &records[end..];
                }
            }
            if uncompressed > MAX_DECODED_BYTES {
                return Err(Error::file(
                    path,
                    format!(
                        "malformed MCAP: the chunk at byte {at} declares {uncompressed} bytes (more than {MAX_DECODED_BYTES})"
                    ),
                ));
            }
            if let Some(ratio) = max_ratio(name) {
                if uncompressed > compressed.saturating_mul(ratio) {
                    let name = String::from_utf8_lossy(name);
                    let how = if name.is_empty() { "uncompressed".to_owned() } else { format!("{name}-compressed") };
                    return Err(Error::file(
                        path,
                        format!(
                            "malformed MCAP: the chunk at byte {at} declares {uncompressed} bytes from {compressed} {how} bytes (at most {ratio} times as many)"
                        ),
                    ));
                }
                limit = limit.max(uncompressed);
            }
        }
        at = end;
    }
    Ok(usize::try_from(limit).unwrap_or(usize::MAX))
}

/// Whether every length-prefixed string of a schema or channel record fits in
/// the record: the crate reserves what each length claims before it reads.
fn strings_fit(opcode: u8, body: &[u8]) -> bool {
    // The string at `*at` (u32 length, bytes): its length, `*at` moved past it, if it fits.
    let string = |at: &mut usize| -> Option<usize> {
        let n = u32::from_le_bytes(body.get(*at..*at + 4)?.try_into().ok()?) as usize;
        *at = at.checked_add(4 + n).filter(|&end| end <= body.len())?;
        Some(n)
    };
    match opcode {
        // id, name, encoding (the data's length the crate checks).
        mcap::records::op::SCHEMA => {
            let mut at = 2;
            string(&mut at).and_then(|_| string(&mut at)).is_some()
        }
        // id, schema id, topic, message encoding, metadata (byte length, then key and value strings).
        mcap::records::op::CHANNEL => {
            let mut at = 4;
            let (Some(_), Some(_), Some(map_len)) = (string(&mut at), string(&mut at), string(&mut at)) else { return false };
            let map_end = at;
            at -= map_len;
            while at < map_end {
                if string(&mut at).and_then(|_| string(&mut at)).is_none_or(|_| at > map_end) {
                    return false;
                }
            }
            true
        }
        _ => true,
    }
}

/// [`visit`] on the file's bytes (`path` names it in errors).
pub(super) fn visit_bytes(path: &Path, map: &[u8], only: Option<&str>, f: &mut Visitor<'_>) -> Result<()> {
    let bad = |e: mcap::McapError| Error::file(path, format!("malformed MCAP: {}", one_line(&e)));
    let options =
        LinearReaderOptions::default().with_validate_chunk_crcs(true).with_record_length_limit(record_length_limit(path, map)?);
    let mut reader = LinearReader::new_with_options(options);
    let mut channels = ChannelAccumulator::default();
    // After the data end record: the summary, which repeats schemas and channels and holds no messages.
    let mut past_data_end = false;
    let mut rest = map;
    let mut topics: Vec<(u16, Topic)> = Vec::new();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(bad)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        use mcap::records::{op, Record};
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE | op::DATA_END) {
            continue; // header, indexes, statistics, attachments, metadata: not needed
        }
        if !strings_fit(opcode, data) {
            return Err(Error::file(
                path,
                format!("malformed MCAP: a string of a record (opcode {opcode:#04x}) runs past its end"),
            ));
        }
        match mcap::parse_record(opcode, data).map_err(bad)? {
            Record::DataEnd(_) => past_data_end = true,
            Record::Schema { .. } | Record::Channel(_) if past_data_end => {}
            Record::Schema { header, data } => channels.add_schema(header, data.into_owned().into()).map_err(bad)?,
            Record::Channel(channel) => channels.add_channel(channel).map_err(bad)?,
            Record::Message { header, data } => {
                if past_data_end {
                    return Err(Error::file(path, "malformed MCAP: a message record after the data end record"));
                }
                let id = header.channel_id;
                let i = match topics.iter().position(|(c, _)| *c == id) {
                    Some(i) => i,
                    None => {
                        let channel =
                            channels.get(id).ok_or_else(|| Error::file(path, format!("malformed MCAP: unknown channel {id}")))?;
                        let msg_type = channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                        topics.push((
                            id,
                            Topic { name: channel.topic.clone(), msg_type, encoding: channel.message_encoding.clone() },
                        ));
                        topics.len() - 1
                    }
                };
                let topic = &topics[i].1;
                if only.is_some_and(|t| t != topic.name) {
                    continue;
                }
                if let ControlFlow::Break(()) = f(topic, header.log_time, &data)? {
                    return Ok(());
                }
            }
            _ => {}
        }
    }
    Ok(())
}
