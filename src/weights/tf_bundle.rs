//! TensorFlow "tensor bundle" checkpoints (`CKPT.index` + `CKPT.data-*`),
//! read without TensorFlow.
//!
//! The `.index` is a LevelDB table (see `sstable.rs`) from variable name to a
//! BundleEntryProto; the key `""` holds the BundleHeaderProto. The data
//! shards hold raw little-endian tensor bytes at each entry's offset.
//!
//! The protobuf decoding is hand-written: two tiny message types with scalar
//! fields do not justify a prost/protoc build step and generated code.

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::sstable::{mask_crc, read_table, varint, CHECK_CRC};
use crate::{Error, Result};

/// `DataType::DT_FLOAT` in tensorflow/core/framework/types.proto.
pub const DT_FLOAT: i32 = 1;

/// One variable of a checkpoint (a decoded BundleEntryProto).
#[derive(Clone, Debug, PartialEq)]
pub struct BundleEntry {
    /// The variable's name, e.g. `sa1/layer0/conv0/weights`.
    pub name: String,
    /// TF `DataType` ([`DT_FLOAT`] for every variable read).
    pub dtype: i32,
    /// Dimension sizes (-1 for unknown).
    pub shape: Vec<i64>,
    /// The `.data-NNNNN-of-NNNNN` shard holding it.
    pub shard_id: u32,
    /// Byte offset in the shard.
    pub offset: u64,
    /// Bytes in the shard.
    pub size: u64,
    /// Masked crc32c of the tensor's bytes, when the writer recorded one.
    pub crc32c: Option<u32>,
}

impl BundleEntry {
    /// Number of elements (product of the shape; 0 for unknown dimensions),
    /// saturating at `u64::MAX` for shapes no file can hold.
    pub fn num_elements(&self) -> u64 {
        self.shape.iter().fold(1u64, |n, &d| n.saturating_mul(d.max(0) as u64))
    }

    /// Bytes of its f32 values, `None` when that overflows a u64.
    pub fn f32_bytes(&self) -> Option<u64> {
        self.shape.iter().try_fold(4u64, |n, &d| n.checked_mul(d.max(0) as u64))
    }
}

/// Largest `.index` file read (the released one is 40 KB).
pub const MAX_INDEX_BYTES: u64 = 64 << 20;

/// Largest tensor read from a data shard (the largest of the model is 128 KB;
/// the whole model is 19 MB), so a corrupt entry cannot allocate gigabytes.
pub const MAX_TENSOR_BYTES: u64 = 1 << 30;

/// Most dimensions a shape may have (TF's own limit is 254).
pub const MAX_RANK: usize = 64;

/// The decoded `.index`: shard count and every entry but the header.
#[derive(Clone, Debug)]
pub struct BundleIndex {
    /// Data shards of the checkpoint.
    pub num_shards: u32,
    /// Every variable, in the index's (sorted) order.
    pub entries: Vec<BundleEntry>,
}

/// Training-only variables that a converter drops: Adam slots, the Adam
/// beta powers and the global step (`Variable` in the released model).
pub fn is_optimizer_state(name: &str) -> bool {
    name.ends_with("/Adam")
        || name.ends_with("/Adam_1")
        || matches!(name, "beta1_power" | "beta2_power" | "Variable" | "global_step")
}

/// A protobuf field value by wire type.
enum Value<'a> {
    Varint(u64),
    Fixed64,
    Bytes(&'a [u8]),
    Fixed32(u32),
}

/// The next `len` bytes at `*pos`, advancing it; an error when the buffer
/// has fewer.
fn take<'a>(buf: &'a [u8], pos: &mut usize, len: usize) -> std::result::Result<&'a [u8], String> {
    let end = pos.checked_add(len).filter(|&e| e <= buf.len()).ok_or("truncated field")?;
    let bytes = &buf[*pos..end];
    *pos = end;
    Ok(bytes)
}

/// Iterates the `(field number, value)` pairs of a protobuf message.
fn fields(buf: &[u8]) -> impl Iterator<Item = std::result::Result<(u64, Value<'_>), String>> {
    let mut pos = 0;
    std::iter::from_fn(move || {
        if pos >= buf.len() {
            return None;
        }
        let mut next = || -> std::result::Result<(u64, Value), String> {
            let tag = varint(buf, &mut pos)?;
            let value = match tag & 7 {
                0 => Value::Varint(varint(buf, &mut pos)?),
                1 => {
                    take(buf, &mut pos, 8)?;
                    Value::Fixed64
                }
                2 => {
                    let len = usize::try_from(varint(buf, &mut pos)?).map_err(|_| "truncated field")?;
                    Value::Bytes(take(buf, &mut pos, len)?)
                }
                5 => {
                    let b = take(buf, &mut pos, 4)?;
                    Value::Fixed32(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                }
                w => return Err(format!("unsupported protobuf wire type {w}")),
            };
            Ok((tag >> 3, value))
        };
        let r = next();
        if r.is_err() {
            pos = buf.len(); // stop after the first error
        }
        Some(r)
    })
}

/// TensorShapeProto: repeated `dim` (2) messages with `size` (1).
fn decode_shape(buf: &[u8]) -> std::result::Result<Vec<i64>, String> {
    let mut dims = Vec::new();
    for f in fields(buf) {
        if let (2, Value::Bytes(dim)) = f? {
            if dims.len() == MAX_RANK {
                return Err(format!("shape has more than {MAX_RANK} dimensions"));
            }
            let mut size = 0;
            for g in fields(dim) {
                if let (1, Value::Varint(v)) = g? {
                    size = v as i64;
                }
            }
            dims.push(size);
        }
    }
    Ok(dims)
}

/// BundleEntryProto: dtype 1, shape 2, shard_id 3, offset 4, size 5, crc32c 6.
fn decode_entry(name: String, buf: &[u8]) -> std::result::Result<BundleEntry, String> {
    let mut e = BundleEntry { name, dtype: 0, shape: vec![], shard_id: 0, offset: 0, size: 0, crc32c: None };
    for f in fields(buf) {
        match f? {
            (1, Value::Varint(v)) => e.dtype = i32::try_from(v).map_err(|_| format!("{}: dtype {v} out of range", e.name))?,
            (2, Value::Bytes(b)) => e.shape = decode_shape(b).map_err(|m| format!("{}: {m}", e.name))?,
            (3, Value::Varint(v)) => e.shard_id = u32::try_from(v).map_err(|_| format!("{}: shard {v} out of range", e.name))?,
            (4, Value::Varint(v)) => e.offset = v,
            (5, Value::Varint(v)) => e.size = v,
            (6, Value::Fixed32(v)) => e.crc32c = Some(v),
            (7, _) => return Err(format!("{}: sliced (partitioned) variables are not supported", e.name)),
            _ => {}
        }
    }
    Ok(e)
}

/// Reads and decodes a checkpoint `.index` file (at most [`MAX_INDEX_BYTES`]).
pub fn read_index(path: &Path) -> Result<BundleIndex> {
    let bytes = crate::io::poses::read_capped(path, MAX_INDEX_BYTES, "a checkpoint index")?;
    parse_index(&bytes, &path.display().to_string())
}

/// Decodes the bytes of a `.index` file; errors are prefixed by `name`.
pub fn parse_index(bytes: &[u8], name: &str) -> Result<BundleIndex> {
    let bad = |msg: String| Error::file(name, msg);
    let mut index = BundleIndex { num_shards: 1, entries: Vec::new() };
    for (key, value) in read_table(bytes).map_err(bad)? {
        if key.is_empty() {
            // BundleHeaderProto: num_shards 1, endianness 2 (0 = little).
            for f in fields(&value) {
                match f.map_err(bad)? {
                    (1, Value::Varint(n)) => {
                        index.num_shards = u32::try_from(n)
                            .ok()
                            .filter(|&n| n > 0)
                            .ok_or_else(|| bad(format!("header: {n} shards (expected 1 to {})", u32::MAX)))?
                    }
                    (2, Value::Varint(1)) => return Err(bad("big-endian checkpoints are not supported".into())),
                    _ => {}
                }
            }
            continue;
        }
        let name = String::from_utf8(key).map_err(|_| bad("variable name is not UTF-8".into()))?;
        index.entries.push(decode_entry(name, &value).map_err(bad)?);
    }
    Ok(index)
}

/// `{prefix}.data-{shard:05}-of-{num_shards:05}`, TF's shard file name.
pub fn data_path(prefix: &Path, shard: u32, num_shards: u32) -> PathBuf {
    let mut s = prefix.as_os_str().to_owned();
    s.push(format!(".data-{shard:05}-of-{num_shards:05}"));
    PathBuf::from(s)
}

/// Checks `entry` against a data shard of `shard_len` bytes: DT_FLOAT, its
/// size matches its shape, at most [`MAX_TENSOR_BYTES`], inside the shard.
/// Returns the byte range. Errors name the data file and the tensor.
pub fn tensor_span(data_file: &str, shard_len: u64, entry: &BundleEntry) -> Result<std::ops::Range<u64>> {
    let bad = |msg: String| Error::file(data_file, format!("tensor {}: {msg}", entry.name));
    if entry.dtype != DT_FLOAT {
        return Err(bad(format!("dtype {} is not DT_FLOAT", entry.dtype)));
    }
    match entry.f32_bytes() {
        Some(expected) if expected == entry.size => {}
        Some(expected) => return Err(bad(format!("index says {} bytes, shape {:?} needs {expected}", entry.size, entry.shape))),
        None => return Err(bad(format!("shape {:?} is too large", entry.shape))),
    }
    if entry.size > MAX_TENSOR_BYTES {
        return Err(bad(format!("{} bytes exceeds the limit of {MAX_TENSOR_BYTES} bytes per tensor", entry.size)));
    }
    match entry.offset.checked_add(entry.size) {
        Some(end) if end <= shard_len => Ok(entry.offset..end),
        end => Err(bad(format!(
            "needs bytes {}..{} but the file has {shard_len} bytes (truncated?)",
            entry.offset,
            end.map_or_else(|| "2^64".to_string(), |e| e.to_string())
        ))),
    }
}

/// The values of a tensor from its bytes: the crc32c when the index has one,
/// then every value finite.
fn decode_tensor(data_file: &str, bytes: &[u8], entry: &BundleEntry) -> Result<Vec<f32>> {
    let bad = |msg: String| Error::file(data_file, format!("tensor {}: {msg}", entry.name));
    if let Some(stored) = entry.crc32c {
        let actual = mask_crc(crc32c::crc32c(bytes));
        if CHECK_CRC && actual != stored {
            return Err(bad(format!("crc32c mismatch (index {stored:#010x}, data {actual:#010x})")));
        }
    }
    let values: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    super::check_finite(&values).map_err(bad)?;
    Ok(values)
}

/// [`read_tensor`] on a data shard held in memory (`data_file` names it).
pub fn parse_tensor(data_file: &str, shard: &[u8], entry: &BundleEntry) -> Result<Vec<f32>> {
    let span = tensor_span(data_file, shard.len() as u64, entry)?;
    // The span lies inside the slice, so it fits a usize.
    decode_tensor(data_file, &shard[span.start as usize..span.end as usize], entry)
}

/// Reads one float tensor's values from its data shard, checking that the
/// entry's size matches its shape, that the file holds the bytes (before
/// allocating), the crc32c when the index has one, and that every value is
/// finite. Errors name the data file and the tensor.
pub fn read_tensor(data_file: &Path, file: &mut std::fs::File, entry: &BundleEntry) -> Result<Vec<f32>> {
    let name = data_file.display().to_string();
    let len = file.metadata().map_err(|e| Error::io(data_file, e))?.len();
    let span = tensor_span(&name, len, entry)?;
    let mut bytes = vec![0u8; entry.size as usize];
    file.seek(SeekFrom::Start(span.start)).and_then(|_| file.read_exact(&mut bytes)).map_err(|e| Error::io(data_file, e))?;
    decode_tensor(&name, &bytes, entry)
}
