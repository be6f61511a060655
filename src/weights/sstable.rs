//! A reader for the LevelDB table format that TF tensor bundles use for their
//! `.index` file (tensorflow/core/lib/io/table_builder.cc, format.cc).
//!
//! Layout: data blocks, a metaindex block, an index block, then a 48-byte
//! footer: metaindex and index BlockHandles (varint64 offset, size), zero
//! padding, magic `0xdb4775248b80fb57` (u64 LE). Every block is followed by a
//! 5-byte trailer: compression type (TF writes 0 = none) and the masked
//! crc32c of the block plus that byte. A block holds prefix-compressed
//! entries (`shared`, `non_shared`, `value_len` varint32, key delta, value),
//! then the restart array (u32 LE offsets) and its length (u32 LE). The index
//! block maps each data block's last key to its BlockHandle.

const FOOTER_LEN: usize = 48;
const MAGIC: u64 = 0xdb47_7524_8b80_fb57;
const TRAILER_LEN: usize = 5;

/// LevelDB/TF mask of a crc32c: stored CRCs are rotated and offset so that a
/// CRC of data that itself contains CRCs does not degenerate.
pub fn mask_crc(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Decodes a base-128 varint at `*pos`, advancing it.
pub fn varint(buf: &[u8], pos: &mut usize) -> Result<u64, String> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *buf.get(*pos).ok_or("truncated varint")?;
        *pos += 1;
        value |= ((byte & 0x7f) as u64) << shift;
        if byte & 0x80 == 0 {
            return Ok(value);
        }
    }
    Err("varint longer than 10 bytes".into())
}

/// A key (rebuilt from its shared prefix) and its value inside a block.
type BlockEntry<'a> = (Vec<u8>, &'a [u8]);

/// An owned table entry.
pub type KeyValue = (Vec<u8>, Vec<u8>);

/// Offset and size of a block (without its trailer).
#[derive(Clone, Copy, Debug)]
struct BlockHandle {
    offset: usize,
    size: usize,
}

fn block_handle(buf: &[u8], pos: &mut usize) -> Result<BlockHandle, String> {
    let offset = varint(buf, pos)? as usize;
    let size = varint(buf, pos)? as usize;
    Ok(BlockHandle { offset, size })
}

/// The contents of a block, after checking its trailer.
fn block(table: &[u8], h: BlockHandle) -> Result<&[u8], String> {
    let end = h
        .offset
        .checked_add(h.size)
        .filter(|&e| e + TRAILER_LEN <= table.len())
        .ok_or_else(|| format!("block at offset {} (size {}) runs past the end of the file", h.offset, h.size))?;
    let contents = &table[h.offset..end];
    let kind = table[end];
    if kind != 0 {
        return Err(format!(
            "block at offset {} uses compression type {kind}; only uncompressed tables (type 0) are supported",
            h.offset
        ));
    }
    let stored = u32::from_le_bytes(table[end + 1..end + 5].try_into().unwrap());
    let actual = mask_crc(crc32c::crc32c_append(crc32c::crc32c(contents), &[kind]));
    if stored != actual {
        return Err(format!("block at offset {} has a bad checksum (file corrupt?)", h.offset));
    }
    Ok(contents)
}

/// All `(key, value)` entries of a block, in order.
fn entries(block: &[u8]) -> Result<Vec<BlockEntry<'_>>, String> {
    let bad = || "malformed block".to_string();
    if block.len() < 4 {
        return Err(bad());
    }
    let num_restarts = u32::from_le_bytes(block[block.len() - 4..].try_into().unwrap()) as usize;
    let data_end = block.len().checked_sub(4 + 4 * num_restarts).ok_or_else(bad)?;
    let mut out = Vec::new();
    let mut key: Vec<u8> = Vec::new();
    let mut pos = 0;
    while pos < data_end {
        let shared = varint(block, &mut pos)? as usize;
        let non_shared = varint(block, &mut pos)? as usize;
        let value_len = varint(block, &mut pos)? as usize;
        if shared > key.len() || pos + non_shared + value_len > data_end {
            return Err(bad());
        }
        key.truncate(shared);
        key.extend_from_slice(&block[pos..pos + non_shared]);
        pos += non_shared;
        out.push((key.clone(), &block[pos..pos + value_len]));
        pos += value_len;
    }
    Ok(out)
}

/// Every `(key, value)` of the table, in key order.
pub fn read_table(table: &[u8]) -> Result<Vec<KeyValue>, String> {
    if table.len() < FOOTER_LEN {
        return Err(format!("{} bytes is too short for a table (footer is {FOOTER_LEN})", table.len()));
    }
    let footer = &table[table.len() - FOOTER_LEN..];
    let magic = u64::from_le_bytes(footer[40..].try_into().unwrap());
    if magic != MAGIC {
        return Err("not a TF checkpoint index (bad table magic)".into());
    }
    let mut pos = 0;
    let _metaindex = block_handle(footer, &mut pos)?;
    let index = block_handle(footer, &mut pos)?;
    let mut out = Vec::new();
    for (_, handle) in entries(block(table, index)?)? {
        let h = block_handle(handle, &mut 0)?;
        for (k, v) in entries(block(table, h)?)? {
            out.push((k, v.to_vec()));
        }
    }
    Ok(out)
}
