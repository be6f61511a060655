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

/// Longest key accepted: TF keys are variable names (tens of bytes), so a
/// longer one is a corrupt length, not a name.
pub const MAX_KEY_LEN: usize = 4096;

/// Most entries a table may hold (the released index has 1126).
pub const MAX_ENTRIES: usize = 1_000_000;

/// Most bytes of keys and values a table may decode to. Prefix compression and
/// an index block naming one data block many times make a small file decode
/// to far more than its size, so the decoded total is capped, not the file.
pub const MAX_DECODED_BYTES: usize = 256 << 20;

/// Whether checksums are enforced: always, except in `cargo fuzz` builds
/// (`cfg(fuzzing)`), where a mutated byte would otherwise stop every input
/// at the checksum and the parsers behind it would never be reached.
#[allow(unexpected_cfgs)]
pub(crate) const CHECK_CRC: bool = !cfg!(fuzzing);

/// LevelDB/TF mask of a crc32c: stored CRCs are rotated and offset so that a
/// CRC of data that itself contains CRCs does not degenerate.
pub fn mask_crc(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Decodes a base-128 varint at `*pos`, advancing it. A 10th byte may only
/// carry the top bit of a u64: anything more does not fit and is an error.
pub fn varint(buf: &[u8], pos: &mut usize) -> Result<u64, String> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *buf.get(*pos).ok_or("truncated varint")?;
        *pos += 1;
        if shift == 63 && byte > 1 {
            return Err("varint does not fit in 64 bits".into());
        }
        value |= ((byte & 0x7f) as u64) << shift;
        if byte & 0x80 == 0 {
            return Ok(value);
        }
    }
    Err("varint longer than 10 bytes".into())
}

/// A varint that must fit a `usize` no larger than `limit` (`what` names it).
fn varint_len(buf: &[u8], pos: &mut usize, limit: usize, what: &str) -> Result<usize, String> {
    let v = varint(buf, pos)?;
    usize::try_from(v).ok().filter(|&n| n <= limit).ok_or_else(|| format!("{what} {v} exceeds {limit}"))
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
    let offset = varint_len(buf, pos, usize::MAX, "block offset")?;
    let size = varint_len(buf, pos, usize::MAX, "block size")?;
    Ok(BlockHandle { offset, size })
}

/// The contents of a block, after checking its trailer.
fn block(table: &[u8], h: BlockHandle) -> Result<&[u8], String> {
    let end = h
        .offset
        .checked_add(h.size)
        .filter(|&e| e.checked_add(TRAILER_LEN).is_some_and(|t| t <= table.len()))
        .ok_or_else(|| format!("block at offset {} (size {}) runs past the end of the file", h.offset, h.size))?;
    let contents = &table[h.offset..end];
    let kind = table[end];
    if kind != 0 {
        return Err(format!(
            "block at offset {} uses compression type {kind}; only uncompressed tables (type 0) are supported",
            h.offset
        ));
    }
    let stored = u32::from_le_bytes([table[end + 1], table[end + 2], table[end + 3], table[end + 4]]);
    let actual = mask_crc(crc32c::crc32c_append(crc32c::crc32c(contents), &[kind]));
    if CHECK_CRC && stored != actual {
        return Err(format!("block at offset {} has a bad checksum (file corrupt?)", h.offset));
    }
    Ok(contents)
}

/// What is left of the table-wide caps while its blocks are decoded.
struct Budget {
    entries: usize,
    bytes: usize,
}

impl Budget {
    fn take(&mut self, bytes: usize) -> Result<(), String> {
        self.entries = self.entries.checked_sub(1).ok_or_else(|| format!("more than {MAX_ENTRIES} entries"))?;
        self.bytes =
            self.bytes.checked_sub(bytes).ok_or_else(|| format!("entries decode to more than {MAX_DECODED_BYTES} bytes"))?;
        Ok(())
    }
}

/// All `(key, value)` entries of a block, in order. Every entry consumes at
/// least 3 bytes, so the loop ends within the block.
fn entries<'a>(block: &'a [u8], budget: &mut Budget) -> Result<Vec<BlockEntry<'a>>, String> {
    let bad = |why: &str| format!("malformed block ({why})");
    let Some(count_at) = block.len().checked_sub(4) else {
        return Err(bad("shorter than its restart count"));
    };
    let num_restarts = u32::from_le_bytes([block[count_at], block[count_at + 1], block[count_at + 2], block[count_at + 3]]);
    let data_end = (num_restarts as usize)
        .checked_mul(4)
        .and_then(|r| count_at.checked_sub(r))
        .ok_or_else(|| bad("restart array larger than the block"))?;
    let mut out = Vec::new();
    let mut key: Vec<u8> = Vec::new();
    let mut pos = 0;
    while pos < data_end {
        let shared = varint_len(block, &mut pos, key.len(), "shared key length")?;
        let non_shared = varint_len(block, &mut pos, MAX_KEY_LEN - shared, "key length")?;
        let value_len = varint_len(block, &mut pos, data_end, "value length")?;
        let value_at = pos + non_shared; // both <= data_end, no overflow
        let end = value_at.checked_add(value_len).filter(|&e| e <= data_end).ok_or_else(|| bad("entry runs past the block"))?;
        budget.take(shared + non_shared + value_len)?;
        key.truncate(shared);
        key.extend_from_slice(&block[pos..value_at]);
        out.push((key.clone(), &block[value_at..end]));
        pos = end;
    }
    Ok(out)
}

/// Every `(key, value)` of the table, in key order.
pub fn read_table(table: &[u8]) -> Result<Vec<KeyValue>, String> {
    let Some(footer_at) = table.len().checked_sub(FOOTER_LEN) else {
        return Err(format!("{} bytes is too short for a table (footer is {FOOTER_LEN})", table.len()));
    };
    let footer = &table[footer_at..];
    let magic = u64::from_le_bytes(footer[40..48].try_into().expect("footer is 48 bytes"));
    if magic != MAGIC {
        return Err("not a TF checkpoint index (bad table magic)".into());
    }
    let mut pos = 0;
    let _metaindex = block_handle(&footer[..40], &mut pos)?;
    let index = block_handle(&footer[..40], &mut pos)?;
    let mut budget = Budget { entries: MAX_ENTRIES, bytes: MAX_DECODED_BYTES };
    let mut out = Vec::new();
    for (_, handle) in entries(block(table, index)?, &mut budget)? {
        let h = block_handle(handle, &mut 0)?;
        for (k, v) in entries(block(table, h)?, &mut budget)? {
            out.push((k, v.to_vec()));
        }
    }
    Ok(out)
}
