//! Caps every reader enforces, and the checked file read they share.
//!
//! Hostile or corrupt files must give a one-line error naming the file, never
//! a panic, a hang or a runaway allocation: every size read from a file is
//! checked against these caps and against the bytes actually present before
//! anything is allocated from it.

use std::io::Read;
use std::path::Path;

use crate::{Error, Result};

/// Largest cloud any reader accepts. A 64-beam scan has ~120k points, so this
/// only stops corrupt headers (or the wrong file) from allocating gigabytes:
/// 50 M points are 600 MB of coordinates.
pub const MAX_POINTS: usize = 50_000_000;

/// Largest point-cloud file read (2 GiB): 50 M ascii points fit, a sparse or
/// corrupt multi-gigabyte file is refused before it is read.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Largest decoded payload (an npz member inflated, a PCD `binary_compressed`
/// block decompressed): 2 GiB, above the 1.2 GB of 50 M float64 xyz points.
pub const MAX_DECODED_BYTES: u64 = 2 << 30;

/// Largest text header (PLY, PCD) and npy header dictionary.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Most fields, properties, elements or columns a header may declare.
pub const MAX_FIELDS: usize = 4096;

/// Largest coordinate magnitude accepted (metres). The network works in
/// float32 (max 3.4e38) and sums squared distances: with |c| <= 1e14 a squared
/// distance is at most 3 (2e14)^2 = 1.2e29, and even the sum of 50 M of them
/// ([`MAX_POINTS`]) stays finite (6e36). Beyond it float32 distances overflow
/// to inf and the flow turns NaN. No real scan comes near: the Sun is 1.5e11 m
/// away.
pub const MAX_COORDINATE: f64 = 1e14;

/// How many bytes of a file are read first, to check its magic bytes before
/// the whole file is read.
const HEAD_BYTES: u64 = 4096;

/// Fails with a clear message when a header announces more than [`MAX_POINTS`].
pub(crate) fn check_point_count(path: &Path, n: u64) -> Result<usize> {
    if n > MAX_POINTS as u64 {
        return Err(Error::file(path, format!("{n} points is more than the supported maximum of {MAX_POINTS}")));
    }
    Ok(n as usize)
}

/// `a * b` for sizes read from a file; an overflow is an error naming `what`.
pub(crate) fn mul(a: u64, b: u64, what: &str) -> std::result::Result<u64, String> {
    a.checked_mul(b).ok_or_else(|| format!("{what} overflows ({a} x {b})"))
}

/// `a + b` for sizes read from a file.
pub(crate) fn add(a: u64, b: u64, what: &str) -> std::result::Result<u64, String> {
    a.checked_add(b).ok_or_else(|| format!("{what} overflows ({a} + {b})"))
}

/// Reads a point-cloud file: the first bytes and the file size go to
/// `check_head` (magic bytes, a size the format allows) before anything else, then the size is checked against [`MAX_FILE_BYTES`],
/// then the rest is read.
pub(crate) fn read_checked(path: &Path, check_head: impl Fn(&[u8], u64) -> std::result::Result<(), String>) -> Result<Vec<u8>> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut head = Vec::new();
    (&mut file).take(HEAD_BYTES).read_to_end(&mut head).map_err(|e| Error::io(path, e))?;
    check_head(&head, size).map_err(|m| Error::file(path, m))?;
    if size > MAX_FILE_BYTES {
        return Err(Error::file(
            path,
            format!("file is {size} bytes, more than the {MAX_FILE_BYTES} bytes a point cloud may have"),
        ));
    }
    let mut bytes = head;
    bytes.reserve_exact((size as usize).saturating_sub(bytes.len()));
    // `take` bounds the read even when the file grows while it is read.
    (&mut file).take(MAX_FILE_BYTES + 1 - bytes.len() as u64).read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(Error::file(path, format!("file is more than the {MAX_FILE_BYTES} bytes a point cloud may have")));
    }
    Ok(bytes)
}

/// The bytes of a text header: up to and including the line that `is_last`
/// accepts (or the end of the input), at most [`MAX_HEADER_BYTES`]. Returns
/// the header lines and the offset of the first body byte.
pub(crate) fn header_lines<'a>(
    bytes: &'a [u8],
    format: &str,
    is_last: impl Fn(&str) -> bool,
) -> std::result::Result<(Vec<&'a str>, usize), String> {
    let mut lines = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        if pos > MAX_HEADER_BYTES {
            return Err(format!("{format} header is longer than {MAX_HEADER_BYTES} bytes"));
        }
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| format!("{format} header is not text"))?;
        let line = line.strip_suffix('\r').unwrap_or(line);
        pos = (end + 1).min(bytes.len());
        lines.push(line);
        if is_last(line) {
            return Ok((lines, pos));
        }
    }
    Ok((lines, pos))
}
