//! PCL `.pcd` (v0.7 and older): DATA ascii, binary or binary_compressed (LZF,
//! fields stored column-major); fields x, y, z of any SIZE/TYPE (U1..U8,
//! I1..I8, F4, F8), matched case-insensitively (PDAL writes `X Y Z`);
//! optional intensity. Organized clouds keep their NaN rows.

use std::path::Path;

use super::cloud::{Coords, RawCloud};
use super::limits::{add, check_point_count, header_lines, mul, MAX_DECODED_BYTES, MAX_FIELDS};
use super::scalar::Scalar;
use crate::{Error, Result};

/// An LZF back-reference turns 3 bytes into at most 264: a block claiming
/// more than this ratio is corrupt, and is refused before allocating.
const LZF_MAX_RATIO: u64 = 88;

struct Field {
    name: String,
    ty: Scalar,
    count: usize,
}

struct Header {
    fields: Vec<Field>,
    points: u64,
    data: String,
    body_start: usize,
}

/// PCD has no fixed magic: the first line must look like a header line.
pub(crate) fn check_head(head: &[u8], _size: u64) -> std::result::Result<(), String> {
    let first = head.split(|&b| b == b'\n').next().unwrap_or(&[]);
    let ok = [&b"#"[..], b"VERSION", b"FIELDS", b"COLUMNS"].iter().any(|m| first.starts_with(m));
    match ok || head.is_empty() {
        true => Ok(()),
        false => Err("not a PCD file (first line is not a comment, VERSION or FIELDS)".into()),
    }
}

pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let bad = |msg: String| Error::file(path, msg);
    if bytes.is_empty() {
        return Err(bad("empty file".into()));
    }
    let header = parse_header(bytes).map_err(bad)?;
    let n = check_point_count(path, header.points)?;
    if n == 0 {
        return Err(bad("no points (POINTS 0)".into()));
    }
    // Offset of each field's first element, in values and in bytes of one point
    // (sums bounded: at most MAX_FIELDS fields of COUNT <= MAX_FIELDS, SIZE <= 8).
    let (mut value_offsets, mut byte_offsets) = (Vec::new(), Vec::new());
    let (mut vals, mut stride) = (0usize, 0usize);
    for f in &header.fields {
        value_offsets.push(vals);
        byte_offsets.push(stride);
        vals += f.count;
        stride += f.count * f.ty.size();
    }
    let find = |name: &str| header.fields.iter().position(|f| f.name.eq_ignore_ascii_case(name));
    let xyz = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => return Err(bad("FIELDS has no x y z".into())),
    };
    let fi = find("intensity");
    let narrow =
        xyz.iter().all(|&f| matches!(header.fields[f].ty, Scalar::F32 | Scalar::I8 | Scalar::U8 | Scalar::I16 | Scalar::U16));
    let body = &bytes[header.body_start..];
    let table = mul(n as u64, stride as u64, "PCD data size").map_err(bad)?;
    let (xyz64, intensity) = match header.data.to_ascii_lowercase().as_str() {
        "ascii" => read_ascii(body, n, vals, &value_offsets, xyz, fi).map_err(bad)?,
        "binary" => {
            if (body.len() as u64) < table {
                return Err(bad(format!("binary data is truncated: {} bytes for {n} points of {stride} bytes", body.len())));
            }
            let value = |i: usize, f: usize| header.fields[f].ty.read_le(&body[i * stride + byte_offsets[f]..]);
            assemble(n, xyz, fi, value)
        }
        "binary_compressed" => {
            let data = decompress(body, table).map_err(bad)?;
            // Column-major: field f's values for all points are one block.
            let value = |i: usize, f: usize| {
                let field = &header.fields[f];
                header.fields[f].ty.read_le(&data[n * byte_offsets[f] + i * field.count * field.ty.size()..])
            };
            assemble(n, xyz, fi, value)
        }
        other => return Err(bad(format!("unknown DATA kind {other:?}"))),
    };
    let coords = if narrow { Coords::F32(xyz64.iter().map(|p| p.map(|c| c as f32)).collect()) } else { Coords::F64(xyz64) };
    Ok(RawCloud { coords, intensity, notices: vec![] })
}

type Columns = (Vec<[f64; 3]>, Option<Vec<f32>>);

fn assemble(n: usize, [x, y, z]: [usize; 3], fi: Option<usize>, value: impl Fn(usize, usize) -> f64) -> Columns {
    let points = (0..n).map(|i| [value(i, x), value(i, y), value(i, z)]).collect();
    let intensity = fi.map(|f| (0..n).map(|i| value(i, f) as f32).collect());
    (points, intensity)
}

fn read_ascii(
    body: &[u8],
    n: usize,
    vals: usize,
    value_offsets: &[usize],
    xyz: [usize; 3],
    fi: Option<usize>,
) -> std::result::Result<Columns, String> {
    let text = std::str::from_utf8(body).map_err(|_| "ascii data is not text")?;
    // Capacity from the text, not from the claimed count: a point takes at least 2 bytes.
    let cap = n.min(body.len() / 2);
    let (mut points, mut intensity) = (Vec::with_capacity(cap), fi.map(|_| Vec::with_capacity(cap)));
    let mut row = Vec::with_capacity(vals.min(MAX_FIELDS));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    for i in 0..n {
        let line = lines.next().ok_or_else(|| format!("ascii data has {i} points, header says POINTS {n}"))?;
        row.clear();
        for t in line.split_ascii_whitespace().take(vals) {
            // PCL writes "nan" for missing values; f64::parse accepts it.
            row.push(t.parse::<f64>().map_err(|_| format!("bad number {t:?} in point {i}"))?);
        }
        if row.len() < vals {
            return Err(format!("point {i} has {} values, expected {vals}", row.len()));
        }
        let v = |f: usize| row[value_offsets[f]];
        points.push([v(xyz[0]), v(xyz[1]), v(xyz[2])]);
        if let (Some(f), Some(out)) = (fi, intensity.as_mut()) {
            out.push(v(f) as f32);
        }
    }
    Ok((points, intensity))
}

/// The `binary_compressed` block: u32 compressed size, u32 uncompressed
/// size, LZF data. Sizes are checked against the body and the header's
/// `POINTS x record size` before the output is allocated.
fn decompress(body: &[u8], expected: u64) -> std::result::Result<Vec<u8>, String> {
    let word = |k: usize| body.get(k..k + 4).map(|b| u32::from_le_bytes(b.try_into().unwrap()) as u64);
    let (Some(compressed), Some(uncompressed)) = (word(0), word(4)) else {
        return Err("binary_compressed data is truncated (no size words)".into());
    };
    if add(compressed, 8, "compressed size")? > body.len() as u64 {
        return Err(format!(
            "binary_compressed data is truncated: {compressed} compressed bytes declared, {} present",
            body.len() - 8
        ));
    }
    if uncompressed != expected {
        return Err(format!("binary_compressed block inflates to {uncompressed} bytes, the header needs {expected}"));
    }
    if uncompressed > MAX_DECODED_BYTES || uncompressed > compressed.saturating_mul(LZF_MAX_RATIO) {
        return Err(format!("binary_compressed block claims {uncompressed} bytes from {compressed}: corrupt"));
    }
    let data = lzf::decompress(&body[8..8 + compressed as usize], uncompressed as usize)
        .map_err(|e| format!("binary_compressed data is corrupt (LZF: {e:?})"))?;
    if data.len() as u64 != uncompressed {
        return Err(format!("binary_compressed block inflates to {} bytes, header says {uncompressed}", data.len()));
    }
    Ok(data)
}

fn parse_header(bytes: &[u8]) -> std::result::Result<Header, String> {
    let is_data = |l: &str| l.split_ascii_whitespace().next() == Some("DATA");
    let (lines, body_start) = header_lines(bytes, "PCD", is_data)?;
    let (mut names, mut sizes, mut types, mut counts) = (vec![], vec![], vec![], vec![]);
    let (mut width, mut height, mut points) = (None, 1u64, None);
    for line in lines {
        let mut words = line.split_ascii_whitespace();
        let Some(key) = words.next() else { continue };
        let rest: Vec<&str> = words.take(MAX_FIELDS + 1).collect();
        if rest.len() > MAX_FIELDS {
            return Err(format!("PCD {key} has more than {MAX_FIELDS} entries"));
        }
        let num = |s: &str| s.parse::<u64>().map_err(|_| format!("bad number {s:?} in {key}"));
        let first = || rest.first().copied().ok_or(format!("{key} without a value"));
        match key {
            k if k.starts_with('#') => {}
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" | "COLUMNS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?,
            "TYPE" => types = rest.iter().map(|s| s.to_string()).collect(),
            "COUNT" => counts = rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?,
            "WIDTH" => width = Some(num(first()?)?),
            "HEIGHT" => height = num(first()?)?,
            "POINTS" => points = Some(num(first()?)?),
            "DATA" => {
                let data = first()?.to_string();
                let fields = fields(&names, &sizes, &types, counts)?;
                let points = match (points, width) {
                    (Some(p), _) => p,
                    (None, Some(w)) => mul(w, height, "WIDTH x HEIGHT")?,
                    (None, None) => return Err("PCD header has neither POINTS nor WIDTH".into()),
                };
                return Ok(Header { fields, points, data, body_start });
            }
            other => return Err(format!("unknown PCD header line {other:?} (is this a .pcd file?)")),
        }
    }
    Err("PCD header has no DATA line".into())
}

fn fields(names: &[String], sizes: &[u64], types: &[String], mut counts: Vec<u64>) -> std::result::Result<Vec<Field>, String> {
    if names.is_empty() {
        return Err("PCD header has no FIELDS".into());
    }
    if sizes.len() != names.len() || types.len() != names.len() {
        return Err("PCD header: FIELDS, SIZE and TYPE have different lengths".into());
    }
    if counts.is_empty() {
        counts = vec![1; names.len()];
    } else if counts.len() != names.len() {
        return Err("PCD header: FIELDS and COUNT have different lengths".into());
    }
    let mut fields = Vec::with_capacity(names.len());
    for i in 0..names.len() {
        let ty = Scalar::from_pcd(&types[i].to_ascii_uppercase(), sizes[i].min(16) as usize)
            .ok_or(format!("unsupported TYPE {} SIZE {} for field {}", types[i], sizes[i], names[i]))?;
        if counts[i] == 0 || counts[i] > MAX_FIELDS as u64 {
            return Err(format!("COUNT {} of field {} is not in 1..={MAX_FIELDS}", counts[i], names[i]));
        }
        fields.push(Field { name: names[i].clone(), ty, count: counts[i] as usize });
    }
    Ok(fields)
}

#[cfg(test)]
mod tests {
    use super::decompress;

    /// `[compressed size, uncompressed size, data]` as PCD stores it.
    fn block(declared_out: u32, lzf: &[u8]) -> Vec<u8> {
        let mut b = (lzf.len() as u32).to_le_bytes().to_vec();
        b.extend(declared_out.to_le_bytes());
        b.extend(lzf);
        b
    }

    #[test]
    fn lzf_decodes_literals_and_back_references() {
        // Literal run of 3 ("abc"), then a back-reference: length 3+2... copies "abcab".
        let lzf = [2, b'a', b'b', b'c', 0b0110_0000, 2];
        assert_eq!(decompress(&block(8, &lzf), 8).unwrap(), b"abcabcab");
    }

    #[test]
    fn lzf_bad_input_is_an_error() {
        let err = |b: Vec<u8>, out: u64| decompress(&b, out).unwrap_err();
        // A back-reference before the start of the output.
        assert!(err(block(8, &[0, b'a', 0b0010_0000, 5]), 8).contains("corrupt"));
        // A literal run longer than the input.
        assert!(err(block(8, &[7, b'a']), 8).contains("corrupt"));
        // More output than declared.
        assert!(err(block(2, &[2, b'a', b'b', b'c']), 2).contains("corrupt"));
        // Less output than declared.
        assert!(err(block(4, &[1, b'a', b'b']), 4).contains("inflates to 2"));
        // A back-reference cut off after its control byte.
        assert!(err(block(8, &[0, b'a', 0b1110_0000]), 8).contains("corrupt"));
        // Sizes: declared compressed bytes past the body, an impossible ratio, no size words.
        let mut b = block(8, &[0, b'a']);
        b[0] = 200;
        assert!(err(b, 8).contains("truncated"));
        assert!(err(block(1000, &[0, b'a']), 1000).contains("corrupt"));
        assert!(err(vec![1, 2, 3], 8).contains("no size words"));
        assert!(err(block(8, &[]), 8).contains("corrupt"));
    }
}
