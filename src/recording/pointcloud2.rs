//! `sensor_msgs/PointCloud2` from its serialized bytes: ROS 1 serialization
//! (little-endian, no alignment, u32 length prefixes) or ROS 2 CDR (an
//! encapsulation header giving the byte order, fields aligned to their size).
//!
//! Hand-written rather than through a serde CDR crate: the message is eleven
//! fields, one reader covers both encodings with the same checks, and every
//! length is bounded by the bytes left (a declared length never allocates
//! before its bytes are known to be there); the declared cloud size is capped
//! at [`crate::io::MAX_POINTS`] and checked against the data it claims.

use crate::io::MAX_POINTS;

/// How a message's bytes are serialized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1: little-endian, packed, `header.seq` first, strings without NUL.
    Ros1,
    /// ROS 2 (and MCAP `cdr`): 4-byte encapsulation header, aligned fields.
    Cdr,
}

/// A message's time: `header.stamp` (seconds and nanoseconds since the epoch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i64,
    /// Nanoseconds within the second (below 1e9).
    pub nanosec: u32,
}

impl std::fmt::Display for Stamp {
    /// Seconds with nine decimals, exact (no float round-off): `1700000000.100000000`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ns = self.sec as i128 * 1_000_000_000 + self.nanosec as i128;
        let sign = if ns < 0 { "-" } else { "" };
        write!(f, "{sign}{}.{:09}", ns.abs() / 1_000_000_000, ns.abs() % 1_000_000_000)
    }
}

/// A decoded cloud: `height * width` points, row-major, as the message
/// stores them; invalid points (NaN, usual when `is_dense` is false) are kept
/// so that point `i` is the message's point `i`.
#[derive(Clone, Debug, PartialEq)]
pub struct PointCloud2 {
    /// `header.stamp`.
    pub stamp: Stamp,
    /// `header.frame_id`, the sensor's frame.
    pub frame_id: String,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The message's claim that no point is invalid.
    pub is_dense: bool,
    /// x, y, z as float32 (float32 fields exactly; other types converted).
    pub points: Vec<[f32; 3]>,
    /// The `intensity` field when the message has one.
    pub intensity: Option<Vec<f32>>,
}

/// A field of the point record.
struct Field {
    name: String,
    offset: u32,
    datatype: u8,
}

/// Bytes of one value of a PointField datatype (1 INT8 .. 8 FLOAT64).
fn datatype_size(datatype: u8) -> Option<u32> {
    match datatype {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

/// Reads the little- or big-endian value at the start of `b` (at least its size long) as f32.
fn value(b: &[u8], datatype: u8, big: bool) -> f32 {
    macro_rules! num {
        ($t:ty, $n:expr) => {{
            let a: [u8; $n] = b[..$n].try_into().unwrap();
            if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        }};
    }
    match datatype {
        1 => b[0] as i8 as f32,
        2 => b[0] as f32,
        3 => num!(i16, 2) as f32,
        4 => num!(u16, 2) as f32,
        5 => num!(i32, 4) as f32,
        6 => num!(u32, 4) as f32,
        7 => num!(f32, 4),
        _ => num!(f64, 8) as f32,
    }
}

/// A bounded cursor over the message bytes.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// Where CDR alignment counts from (just after the encapsulation header); None: packed.
    align_origin: Option<usize>,
    big: bool,
    encoding: Encoding,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(format!("truncated message: {what} needs {n} bytes at byte {}, {left} left", self.pos));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn align(&mut self, size: usize) -> Result<(), String> {
        if let Some(origin) = self.align_origin {
            let pad = (size - (self.pos - origin) % size) % size;
            self.take(pad, "alignment")?;
        }
        Ok(())
    }

    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.align(4)?;
        let a: [u8; 4] = self.take(4, what)?.try_into().unwrap();
        Ok(if self.big { u32::from_be_bytes(a) } else { u32::from_le_bytes(a) })
    }

    /// A string: u32 length, then that many bytes (CDR counts a trailing NUL).
    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)? as usize;
        let mut s = self.take(n, what)?;
        if self.encoding == Encoding::Cdr {
            s = s.strip_suffix(&[0]).unwrap_or(s);
        }
        Ok(String::from_utf8_lossy(s).into_owned())
    }
}

/// Decodes a serialized PointCloud2; the error is the cause alone (the caller names the file).
pub(crate) fn decode(bytes: &[u8], encoding: Encoding) -> Result<PointCloud2, String> {
    let mut r = Reader { bytes, pos: 0, align_origin: None, big: false, encoding };
    if encoding == Encoding::Cdr {
        let head = r.take(4, "CDR encapsulation header")?;
        // 0x0000/0x0001: CDR big/little-endian; 0x0006/0x0007: plain CDR2 (same layout here).
        r.big = match [head[0], head[1]] {
            [0, 0] | [0, 6] => true,
            [0, 1] | [0, 7] => false,
            k => return Err(format!("unsupported CDR encapsulation {:#06x}", u16::from_be_bytes(k))),
        };
        r.align_origin = Some(4);
    } else {
        r.u32("header.seq")?;
    }
    let sec = r.u32("header.stamp")?;
    let nanosec = r.u32("header.stamp")?;
    // ROS 1 time is unsigned seconds, ROS 2 signed.
    let sec = if encoding == Encoding::Cdr { sec as i32 as i64 } else { sec as i64 };
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let n_fields = r.u32("fields")?;
    let mut fields = Vec::new();
    for _ in 0..n_fields {
        // Each field consumes at least 9 bytes, so a huge count ends at the end of the bytes.
        let name = r.string("field name")?;
        let offset = r.u32("field offset")?;
        let datatype = r.u8("field datatype")?;
        r.u32("field count")?;
        fields.push(Field { name, offset, datatype });
    }
    let big = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let data_len = r.u32("data")? as usize;
    let data = r.take(data_len, "data")?;
    // Some writers end without is_dense; a missing flag means "may hold invalid points".
    let is_dense = r.u8("is_dense").map(|b| b != 0).unwrap_or(false);

    let n = height as u64 * width as u64;
    if n > MAX_POINTS as u64 {
        return Err(format!("{height} x {width} points is more than the supported maximum of {MAX_POINTS}"));
    }
    if row_step as u64 * height as u64 != data.len() as u64 {
        return Err(format!(
            "data is {} bytes, but height {height} x row_step {row_step} is {}",
            data.len(),
            row_step as u64 * height as u64
        ));
    }
    if point_step as u64 * width as u64 > row_step as u64 {
        return Err(format!("width {width} x point_step {point_step} does not fit in row_step {row_step}"));
    }
    let find = |name: &str| -> Result<Option<&Field>, String> {
        let Some(f) = fields.iter().find(|f| f.name.eq_ignore_ascii_case(name)) else {
            return Ok(None);
        };
        let size = datatype_size(f.datatype).ok_or_else(|| format!("field {name} has unknown datatype {}", f.datatype))?;
        if f.offset as u64 + size as u64 > point_step as u64 {
            return Err(format!("field {name} (offset {}, {size} bytes) ends past point_step {point_step}", f.offset));
        }
        Ok(Some(f))
    };
    let mut xyz = Vec::with_capacity(3);
    for name in ["x", "y", "z"] {
        let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
        xyz.push(find(name)?.ok_or_else(|| format!("no {name} field (fields: {})", names.join(", ")))?);
    }
    let intensity_field = find("intensity")?;
    // Every check above bounds each read below inside `data`.
    let (w, ps, rs) = (width as usize, point_step as usize, row_step as usize);
    let record = |i: usize| &data[(i / w) * rs + (i % w) * ps..];
    let at = |i: usize, f: &Field| value(&record(i)[f.offset as usize..], f.datatype, big);
    let n = n as usize;
    let points: Vec<[f32; 3]> = (0..n).map(|i| [at(i, xyz[0]), at(i, xyz[1]), at(i, xyz[2])]).collect();
    let intensity = intensity_field.map(|f| (0..n).map(|i| at(i, f)).collect());
    Ok(PointCloud2 { stamp: Stamp { sec, nanosec }, frame_id, height, width, is_dense, points, intensity })
}
