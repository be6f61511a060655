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

use super::sstable::{mask_crc, read_table, varint};
use crate::{Error, Result};

/// `DataType::DT_FLOAT` in tensorflow/core/framework/types.proto.
pub const DT_FLOAT: i32 = 1;

/// One variable of a checkpoint (a decoded BundleEntryProto).
#[derive(Clone, Debug, PartialEq)]
pub struct BundleEntry {
    pub name: String,
    pub dtype: i32,
    /// Dimension sizes (-1 for unknown).
    pub shape: Vec<i64>,
    pub shard_id: u32,
    pub offset: u64,
    pub size: u64,
    /// Masked crc32c of the tensor's bytes, when the writer recorded one.
    pub crc32c: Option<u32>,
}

impl BundleEntry {
    /// Number of elements (product of the shape; 0 for unknown dimensions).
    pub fn num_elements(&self) -> u64 {
        self.shape.iter().map(|&d| d.max(0) as u64).product()
    }
}

/// The decoded `.index`: shard count and every entry but the header.
#[derive(Clone, Debug)]
pub struct BundleIndex {
    pub num_shards: u32,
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
                    pos += 8;
                    Value::Fixed64
                }
                2 => {
                    let len = varint(buf, &mut pos)? as usize;
                    let bytes = buf.get(pos..pos + len).ok_or("truncated field")?;
                    pos += len;
                    Value::Bytes(bytes)
                }
                5 => {
                    let b = buf.get(pos..pos + 4).ok_or("truncated field")?;
                    pos += 4;
                    Value::Fixed32(u32::from_le_bytes(b.try_into().unwrap()))
                }
                w => return Err(format!("unsupported protobuf wire type {w}")),
            };
            if pos > buf.len() {
                return Err("truncated field".into());
            }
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
            (1, Value::Varint(v)) => e.dtype = v as i32,
            (2, Value::Bytes(b)) => e.shape = decode_shape(b)?,
            (3, Value::Varint(v)) => e.shard_id = v as u32,
            (4, Value::Varint(v)) => e.offset = v,
            (5, Value::Varint(v)) => e.size = v,
            (6, Value::Fixed32(v)) => e.crc32c = Some(v),
            (7, _) => return Err(format!("{}: sliced (partitioned) variables are not supported", e.name)),
            _ => {}
        }
    }
    Ok(e)
}

/// Reads and decodes a checkpoint `.index` file.
pub fn read_index(path: &Path) -> Result<BundleIndex> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |msg: String| Error::file(path, msg);
    let mut index = BundleIndex { num_shards: 1, entries: Vec::new() };
    for (key, value) in read_table(&bytes).map_err(bad)? {
        if key.is_empty() {
            // BundleHeaderProto: num_shards 1, endianness 2 (0 = little).
            for f in fields(&value) {
                match f.map_err(bad)? {
                    (1, Value::Varint(n)) => index.num_shards = n as u32,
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

/// Reads one float tensor's values from its data shard, checking that the
/// entry's size matches its shape, that the file holds the bytes, and the
/// crc32c when the index has one. Errors name the data file and the tensor.
pub fn read_tensor(data_file: &Path, file: &mut std::fs::File, entry: &BundleEntry) -> Result<Vec<f32>> {
    let bad = |msg: String| Error::file(data_file, format!("tensor {}: {msg}", entry.name));
    if entry.dtype != DT_FLOAT {
        return Err(bad(format!("dtype {} is not DT_FLOAT", entry.dtype)));
    }
    let expected = entry.num_elements() * 4;
    if entry.size != expected {
        return Err(bad(format!("index says {} bytes, shape {:?} needs {expected}", entry.size, entry.shape)));
    }
    let len = file.metadata().map_err(|e| Error::io(data_file, e))?.len();
    let end = entry.offset + entry.size;
    if end > len {
        return Err(bad(format!("needs bytes {}..{end} but the file has {len} bytes (truncated?)", entry.offset)));
    }
    let mut bytes = vec![0u8; entry.size as usize];
    file.seek(SeekFrom::Start(entry.offset)).and_then(|_| file.read_exact(&mut bytes)).map_err(|e| Error::io(data_file, e))?;
    if let Some(stored) = entry.crc32c {
        let actual = mask_crc(crc32c::crc32c(&bytes));
        if actual != stored {
            return Err(bad(format!("crc32c mismatch (index {stored:#010x}, data {actual:#010x})")));
        }
    }
    Ok(bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect())
}
