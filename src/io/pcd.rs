//! PCL `.pcd` (v0.7 and older): DATA ascii or binary; fields x, y, z (any
//! numeric type), optional intensity. binary_compressed is refused with a
//! clear error (it needs LZF; convert with `pcl_convert_pcd_ascii_binary`).

use std::path::Path;

use super::scalar::Scalar;
use super::{check_point_count, read_all, Cloud};
use crate::{Error, Result};

struct Field {
    name: String,
    ty: Scalar,
    count: usize,
}

pub(crate) fn read(path: &Path) -> Result<Cloud> {
    let bytes = read_all(path)?;
    let bad = |msg: String| Error::file(path, msg);
    if bytes.is_empty() {
        return Err(bad("empty file".into()));
    }
    let header = parse_header(&bytes).map_err(bad)?;
    let n = check_point_count(path, header.points)?;
    if n == 0 {
        return Err(bad("no points (POINTS 0)".into()));
    }
    // Offset (in values per point, and in bytes) of each field's first element.
    let mut value_offsets = Vec::new();
    let mut byte_offsets = Vec::new();
    let (mut vals, mut stride) = (0, 0);
    for f in &header.fields {
        value_offsets.push(vals);
        byte_offsets.push(stride);
        vals += f.count;
        stride += f.count * f.ty.size();
    }
    let find = |name: &str| header.fields.iter().position(|f| f.name == name);
    let (fx, fy, fz) = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err(bad("FIELDS has no x y z".into())),
    };
    let fi = find("intensity");
    let mut cloud = Cloud { points: Vec::with_capacity(n), intensity: fi.map(|_| Vec::with_capacity(n)) };
    let body = &bytes[header.body_start..];
    match header.data.as_str() {
        "ascii" => {
            let text = std::str::from_utf8(body).map_err(|_| bad("ascii data is not text".into()))?;
            let mut row = Vec::with_capacity(vals);
            let mut lines = text.lines().filter(|l| !l.trim().is_empty());
            for i in 0..n {
                let line = lines.next().ok_or_else(|| bad(format!("ascii data has {i} points, header says POINTS {n}")))?;
                row.clear();
                for t in line.split_ascii_whitespace() {
                    // PCL writes "nan" for missing values; f64::parse accepts it.
                    row.push(t.parse::<f64>().map_err(|_| bad(format!("bad number {t:?} in point {i}")))?);
                }
                if row.len() < vals {
                    return Err(bad(format!("point {i} has {} values, expected {vals}", row.len())));
                }
                let v = |f: usize| row[value_offsets[f]] as f32;
                cloud.points.push([v(fx), v(fy), v(fz)]);
                if let (Some(f), Some(out)) = (fi, cloud.intensity.as_mut()) {
                    out.push(v(f));
                }
            }
        }
        "binary" => {
            if body.len() < n * stride {
                return Err(bad(format!("binary data is truncated: {} bytes for {n} points of {stride} bytes", body.len())));
            }
            for record in body.chunks_exact(stride).take(n) {
                let v = |f: usize| header.fields[f].ty.read_le(&record[byte_offsets[f]..]) as f32;
                cloud.points.push([v(fx), v(fy), v(fz)]);
                if let (Some(f), Some(out)) = (fi, cloud.intensity.as_mut()) {
                    out.push(v(f));
                }
            }
        }
        "binary_compressed" => return Err(bad("DATA binary_compressed is not supported (save as binary or ascii)".into())),
        other => return Err(bad(format!("unknown DATA kind {other:?}"))),
    }
    Ok(cloud)
}

struct Header {
    fields: Vec<Field>,
    points: u64,
    data: String,
    body_start: usize,
}

fn parse_header(bytes: &[u8]) -> std::result::Result<Header, String> {
    let (mut names, mut sizes, mut types, mut counts) = (vec![], vec![], vec![], vec![]);
    let (mut width, mut height, mut points) = (None, 1u64, None);
    let mut pos = 0;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| "PCD header is not text")?;
        pos = (end + 1).min(bytes.len());
        let mut words = line.split_ascii_whitespace();
        let Some(key) = words.next() else { continue };
        let rest: Vec<&str> = words.collect();
        let num = |s: &str| s.parse::<u64>().map_err(|_| format!("bad number {s:?} in {key}"));
        match key {
            k if k.starts_with('#') => {}
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" | "COLUMNS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?,
            "TYPE" => types = rest.iter().map(|s| s.to_string()).collect(),
            "COUNT" => counts = rest.iter().map(|s| num(s)).collect::<std::result::Result<_, _>>()?,
            "WIDTH" => width = Some(num(rest.first().ok_or("WIDTH without a value")?)?),
            "HEIGHT" => height = num(rest.first().ok_or("HEIGHT without a value")?)?,
            "POINTS" => points = Some(num(rest.first().ok_or("POINTS without a value")?)?),
            "DATA" => {
                let data = rest.first().ok_or("DATA without a kind")?.to_string();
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
                let mut fields = Vec::new();
                for i in 0..names.len() {
                    let ty = Scalar::from_pcd(&types[i], sizes[i] as usize)
                        .ok_or(format!("unsupported TYPE {} SIZE {} for field {}", types[i], sizes[i], names[i]))?;
                    fields.push(Field { name: names[i].clone(), ty, count: counts[i] as usize });
                }
                let points = match (points, width) {
                    (Some(p), _) => p,
                    (None, Some(w)) => w * height,
                    (None, None) => return Err("PCD header has neither POINTS nor WIDTH".into()),
                };
                return Ok(Header { fields, points, data, body_start: pos });
            }
            other => return Err(format!("unknown PCD header line {other:?} (is this a .pcd file?)")),
        }
    }
    Err("PCD header has no DATA line".into())
}
