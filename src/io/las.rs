//! LAS / LAZ through the `las` crate (LAZ via its `laz` feature): scaled
//! coordinates in float64, intensity, point formats 0-10.
//!
//! The crate trusts some header sizes (the EVLR length, the point count it
//! multiplies by the record length), so the raw header is checked here first
//! against the caps and the file length before the crate sees the file.

use std::io::Cursor;
use std::path::Path;

use super::cloud::{Coords, RawCloud};
use super::limits::{add, check_point_count, mul};
use crate::{Error, Result};

/// Bytes of an EVLR header (the record length is a u64 at offset 20).
const EVLR_HEADER_BYTES: u64 = 60;

/// Most points a LAZ file may claim per byte of file (half a bit per point;
/// real LAZ takes several bytes per point): a tiny file claiming millions of
/// points is refused instead of being decoded into garbage.
const LAZ_MAX_POINTS_PER_BYTE: u64 = 16;

pub(crate) fn check_head(head: &[u8], _size: u64) -> std::result::Result<(), String> {
    match head.starts_with(b"LASF") {
        true => Ok(()),
        false => Err("not a LAS/LAZ file (no LASF signature)".into()),
    }
}

pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let bad = |msg: String| Error::file(path, msg);
    check_head(bytes, 0).map_err(bad)?;
    let n = check_header(bytes, path)?;
    // The LAZ decoder asserts on corrupt arithmetic-coded data (debug builds)
    // and indexes by decoded values: a panic inside the crate becomes this
    // file's error instead of ending the program.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode(bytes, n)));
    let (points, intensity) =
        decoded.unwrap_or_else(|_| Err("LAS/LAZ point data is corrupt (the decoder failed)".into())).map_err(bad)?;
    Ok(RawCloud { coords: Coords::F64(points), intensity: Some(intensity), notices: vec![] })
}

type Decoded = (Vec<[f64; 3]>, Vec<f32>);

/// The first `n` points through the `las` crate.
fn decode(bytes: &[u8], n: usize) -> std::result::Result<Decoded, String> {
    let mut reader = las::Reader::new(Cursor::new(bytes.to_vec())).map_err(|e| format!("bad LAS header: {e}"))?;
    let (mut points, mut intensity) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for (i, point) in reader.points().enumerate().take(n) {
        let p = point.map_err(|e| format!("point {i}: {e}"))?;
        points.push([p.x, p.y, p.z]);
        intensity.push(p.intensity as f32);
    }
    if points.len() < n {
        return Err(format!("{} points present, the header says {n}", points.len()));
    }
    Ok((points, intensity))
}

/// Checks the raw header's sizes; returns the point count.
fn check_header(bytes: &[u8], path: &Path) -> Result<usize> {
    let bad = |msg: String| Error::file(path, msg);
    let raw = las::raw::Header::read_from(bytes).map_err(|e| bad(format!("bad LAS header: {e}")))?;
    let count = match raw.large_file {
        Some(lf) if raw.number_of_point_records == 0 => lf.number_of_point_records,
        _ => raw.number_of_point_records as u64,
    };
    let n = check_point_count(path, count)?;
    let len = bytes.len() as u64;
    let start = raw.offset_to_point_data as u64;
    if start > len || start < raw.header_size as u64 {
        return Err(bad(format!("offset to point data {start} is outside the header and the file ({len} bytes)")));
    }
    let compressed = raw.point_data_record_format & 0x80 != 0 || raw.point_data_record_format & 0x40 != 0;
    if compressed && count > len.saturating_mul(LAZ_MAX_POINTS_PER_BYTE) {
        return Err(bad(format!("{count} points claimed by a compressed file of {len} bytes: corrupt")));
    }
    if compressed {
        check_chunk_table(bytes, start).map_err(bad)?;
    }
    if !compressed {
        let end = add(start, mul(count, raw.point_data_record_length as u64, "point data size").map_err(bad)?, "point data end")
            .map_err(bad)?;
        if end > len {
            return Err(bad(format!(
                "point data is truncated: {n} points of {} bytes need {end} bytes, the file has {len}",
                raw.point_data_record_length
            )));
        }
    }
    if let Some(evlr) = raw.evlr {
        let at = evlr.start_of_first_evlr;
        let header_end = add(at, EVLR_HEADER_BYTES, "EVLR offset").map_err(bad)?;
        let length = bytes
            .get(at.saturating_add(20) as usize..at.saturating_add(28) as usize)
            .filter(|_| header_end <= len)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()))
            .ok_or_else(|| bad(format!("extended VLR at {at} is outside the file ({len} bytes)")))?;
        if add(header_end, length, "EVLR size").map_err(bad)? > len {
            return Err(bad(format!("extended VLR of {length} bytes at {at} runs past the end of the file")));
        }
    }
    Ok(n)
}

/// The LAZ chunk table's entry count, which the `laz` crate allocates from:
/// found as the crate finds it (an i64 offset at the start of the point data,
/// else in the last 8 bytes), it must not exceed the file's length (every
/// chunk takes at least a byte).
fn check_chunk_table(bytes: &[u8], start: u64) -> std::result::Result<(), String> {
    let i64_at =
        |at: u64| bytes.get(at as usize..(at as usize).saturating_add(8)).map(|b| i64::from_le_bytes(b.try_into().unwrap()));
    let len = bytes.len() as u64;
    let mut offset = i64_at(start).unwrap_or(0);
    if offset <= start as i64 {
        offset = i64_at(len.saturating_sub(8)).unwrap_or(0);
        if offset <= start as i64 {
            return Ok(());
        }
    }
    let at = (offset as u64).saturating_add(4) as usize;
    if let Some(b) = bytes.get(at..at.saturating_add(4)) {
        let chunks = u32::from_le_bytes(b.try_into().unwrap()) as u64;
        if chunks > len {
            return Err(format!("LAZ chunk table claims {chunks} chunks in a file of {len} bytes: corrupt"));
        }
    }
    Ok(())
}
