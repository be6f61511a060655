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

/// What a file that is not a regular one is, for messages; `None` for a
/// regular file (a symlink is followed by the `stat` that gave `kind`).
fn special_kind(kind: std::fs::FileType) -> Option<&'static str> {
    if kind.is_file() {
        return None;
    }
    if kind.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_fifo() {
            return Some("a pipe (FIFO)");
        }
        if kind.is_char_device() {
            return Some("a character device");
        }
        if kind.is_block_device() {
            return Some("a block device");
        }
        if kind.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a regular file")
}

fn is_fifo(kind: std::fs::FileType) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        kind.is_fifo()
    }
    #[cfg(not(unix))]
    {
        let _ = kind;
        false
    }
}

/// `Some(len)` for a regular file, `None` for a pipe; anything else (a
/// folder, a device, a socket) is the error naming the file.
fn input_len(path: &Path, meta: &std::fs::Metadata) -> Result<Option<u64>> {
    match special_kind(meta.file_type()) {
        None => Ok(Some(meta.len())),
        Some(_) if is_fifo(meta.file_type()) => Ok(None),
        Some(what) => Err(Error::file(path, format!("is {what}, not a file; refusing to read it"))),
    }
}

/// Opens a file to be read whole, after looking at what it is: a regular
/// file comes with its length (which decides before anything is read); a
/// pipe (FIFO, `<(...)`) comes with `None`, to be read as bytes arrive under
/// the caller's cap; a folder, a device (`/dev/zero`) or a socket is refused
/// without being opened, and a symlink loop or a missing file is the OS
/// error, each one line naming the file. The kind is decided again on the
/// open file, so a name swapped in between changes nothing.
pub(crate) fn open_input(path: &Path) -> Result<(std::fs::File, Option<u64>)> {
    input_len(path, &std::fs::metadata(path).map_err(|e| Error::io(path, e))?)?;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = input_len(path, &file.metadata().map_err(|e| Error::io(path, e))?)?;
    Ok((file, len))
}

/// Opens a regular file and gives its length, for readers that memory-map
/// or seek (recordings, checkpoint shards): anything else, a pipe included,
/// is refused before it is opened, naming the file and `needs` (why the
/// reader needs a regular file).
pub(crate) fn open_regular(path: &Path, needs: &str) -> Result<(std::fs::File, u64)> {
    let refuse = |what: &str| Error::file(path, format!("is {what}, not a regular file ({needs})"));
    if let Some(what) = special_kind(std::fs::metadata(path).map_err(|e| Error::io(path, e))?.file_type()) {
        return Err(refuse(what));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let meta = file.metadata().map_err(|e| Error::io(path, e))?;
    match special_kind(meta.file_type()) {
        Some(what) => Err(refuse(what)),
        None => Ok((file, meta.len())),
    }
}

/// Reads what is left of `file` onto `bytes`, stopping one byte past `limit`
/// bytes in all (so a pipe that never ends, or a file that grows while it
/// is read, cannot run the read away); `Ok(false)` when that byte came.
pub(crate) fn read_rest_capped(file: &mut std::fs::File, bytes: &mut Vec<u8>, limit: u64) -> std::io::Result<bool> {
    let left = (limit + 1).saturating_sub(bytes.len() as u64);
    file.take(left).read_to_end(bytes)?;
    Ok(bytes.len() as u64 <= limit)
}

/// Reads a point-cloud file: the first bytes and the file size go to
/// `check_head` (magic bytes, a size the format allows) before anything else, then the size is checked against [`MAX_FILE_BYTES`],
/// then the rest is read. A pipe has no size until its end: it is read
/// first, at most [`MAX_FILE_BYTES`], then checked the same way; folders and
/// devices are refused unread ([`open_input`]).
pub(crate) fn read_checked(path: &Path, check_head: impl Fn(&[u8], u64) -> std::result::Result<(), String>) -> Result<Vec<u8>> {
    let (mut file, size) = open_input(path)?;
    let too_large = || Error::file(path, format!("file is more than the {MAX_FILE_BYTES} bytes a point cloud may have"));
    let mut bytes = Vec::new();
    (&mut file).take(HEAD_BYTES).read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    let size = match size {
        Some(size) => size,
        None => {
            if !read_rest_capped(&mut file, &mut bytes, MAX_FILE_BYTES).map_err(|e| Error::io(path, e))? {
                return Err(too_large());
            }
            bytes.len() as u64
        }
    };
    check_head(&bytes[..bytes.len().min(HEAD_BYTES as usize)], size).map_err(|m| Error::file(path, m))?;
    if size > MAX_FILE_BYTES {
        return Err(Error::file(
            path,
            format!("file is {size} bytes, more than the {MAX_FILE_BYTES} bytes a point cloud may have"),
        ));
    }
    bytes.reserve_exact((size as usize).saturating_sub(bytes.len()));
    // Bounded even when the file grows while it is read.
    if !read_rest_capped(&mut file, &mut bytes, MAX_FILE_BYTES).map_err(|e| Error::io(path, e))? {
        return Err(too_large());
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
