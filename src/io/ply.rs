//! PLY: reads ascii and binary_little_endian (`vertex` element with x, y, z;
//! every other property and element is skipped by its declared type); writes
//! binary little-endian x, y, z float + red, green, blue uchar.

use std::path::Path;

use super::scalar::Scalar;
use super::{atomic_write, check_point_count, read_all, Cloud};
use crate::{Error, Result};

/// A property of an element: a scalar, or a list (count type, item type).
#[derive(Clone, Debug)]
enum Prop {
    Scalar(String, Scalar),
    List(Scalar, Scalar),
}

struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

#[derive(PartialEq)]
enum Encoding {
    Ascii,
    BinaryLe,
}

/// Names that carry a per-point intensity in common PLY exporters.
const INTENSITY_NAMES: &[&str] = &["intensity", "scalar_intensity", "reflectance", "remission"];

pub(crate) fn read(path: &Path) -> Result<Cloud> {
    let bytes = read_all(path)?;
    let bad = |msg: String| Error::file(path, msg);
    if bytes.is_empty() {
        return Err(bad("empty file".into()));
    }
    let (encoding, elements, body) = parse_header(&bytes).map_err(bad)?;
    let vertex_pos = elements.iter().position(|e| e.name == "vertex").ok_or_else(|| bad("no vertex element".into()))?;
    let vertex = &elements[vertex_pos];
    let index_of = |want: &str| vertex.props.iter().position(|p| matches!(p, Prop::Scalar(n, _) if n == want));
    let (ix, iy, iz) = match (index_of("x"), index_of("y"), index_of("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err(bad("vertex element has no x, y, z properties".into())),
    };
    let ii = INTENSITY_NAMES.iter().find_map(|n| index_of(n));
    let n = check_point_count(path, vertex.count)?;
    if n == 0 {
        return Err(bad("no points (vertex count 0)".into()));
    }
    let mut values = Vec::with_capacity(vertex.props.len());
    let mut cloud = Cloud { points: Vec::with_capacity(n), intensity: ii.map(|_| Vec::with_capacity(n)) };
    let mut push = |v: &[f64]| {
        cloud.points.push([v[ix] as f32, v[iy] as f32, v[iz] as f32]);
        if let (Some(i), Some(out)) = (ii, cloud.intensity.as_mut()) {
            out.push(v[i] as f32);
        }
    };
    match encoding {
        Encoding::Ascii => {
            let text = std::str::from_utf8(body).map_err(|_| bad("ascii body is not text".into()))?;
            let mut tokens = text.split_ascii_whitespace();
            let mut next = || -> Result<f64> {
                let t = tokens.next().ok_or_else(|| bad("unexpected end of ascii data".into()))?;
                t.parse::<f64>().map_err(|_| bad(format!("bad number {t:?} in ascii data")))
            };
            for element in &elements[..vertex_pos] {
                for _ in 0..element.count {
                    for prop in &element.props {
                        if let Prop::List(..) = prop {
                            let len = next()? as u64;
                            for _ in 0..len {
                                next()?;
                            }
                        } else {
                            next()?;
                        }
                    }
                }
            }
            for _ in 0..n {
                values.clear();
                for prop in &vertex.props {
                    match prop {
                        Prop::Scalar(..) => values.push(next()?),
                        Prop::List(..) => return Err(bad("list property in vertex element".into())),
                    }
                }
                push(&values);
            }
        }
        Encoding::BinaryLe => {
            let mut pos = 0usize;
            let short = || bad("binary data is truncated".into());
            for element in &elements[..vertex_pos] {
                for _ in 0..element.count {
                    for prop in &element.props {
                        pos += match prop {
                            Prop::Scalar(_, t) => t.size(),
                            Prop::List(ct, it) => {
                                let c = body.get(pos..pos + ct.size()).ok_or_else(short)?;
                                ct.size() + ct.read_le(c) as usize * it.size()
                            }
                        };
                    }
                }
            }
            let mut offsets = Vec::new();
            let mut stride = 0;
            for prop in &vertex.props {
                match prop {
                    Prop::Scalar(_, t) => {
                        offsets.push((stride, *t));
                        stride += t.size();
                    }
                    Prop::List(..) => return Err(bad("list property in vertex element".into())),
                }
            }
            let data = body.get(pos..).unwrap_or(&[]);
            if data.len() < n * stride {
                return Err(bad(format!(
                    "binary vertex data is truncated: {} bytes for {n} vertices of {stride} bytes",
                    data.len()
                )));
            }
            for record in data.chunks_exact(stride).take(n) {
                values.clear();
                values.extend(offsets.iter().map(|&(o, t)| t.read_le(&record[o..])));
                push(&values);
            }
        }
    }
    Ok(cloud)
}

/// Splits a PLY file into its encoding, element list and the body bytes.
fn parse_header(bytes: &[u8]) -> std::result::Result<(Encoding, Vec<Element>, &[u8]), String> {
    const END: &[u8] = b"end_header";
    if !bytes.starts_with(b"ply") {
        return Err("not a PLY file (no 'ply' magic)".into());
    }
    let end = bytes.windows(END.len()).position(|w| w == END).ok_or("PLY header has no end_header")?;
    let mut body_start = end + END.len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "PLY header is not text")?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in header.lines().skip(1) {
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", "ascii", _] => encoding = Some(Encoding::Ascii),
            ["format", "binary_little_endian", _] => encoding = Some(Encoding::BinaryLe),
            ["format", other, ..] => {
                return Err(format!("PLY format {other} is not supported (use ascii or binary_little_endian)"))
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| format!("bad element count {count:?}"))?,
                props: Vec::new(),
            }),
            ["property", "list", ct, it, _name] => {
                let ty = |t: &str| Scalar::from_ply(t).ok_or(format!("unknown PLY type {t:?}"));
                let prop = Prop::List(ty(ct)?, ty(it)?);
                elements.last_mut().ok_or("property before any element")?.props.push(prop);
            }
            ["property", ty, name] => {
                let t = Scalar::from_ply(ty).ok_or(format!("unknown PLY type {ty:?}"))?;
                let prop = Prop::Scalar(name.to_string(), t);
                elements.last_mut().ok_or("property before any element")?.props.push(prop);
            }
            _ => return Err(format!("bad PLY header line {line:?}")),
        }
    }
    let encoding = encoding.ok_or("PLY header has no format line")?;
    Ok((encoding, elements, &bytes[body_start..]))
}

/// One group of points with a colour per point (`colors.len() == points.len()`).
#[derive(Clone, Copy, Debug)]
pub struct PlyLayer<'a> {
    pub points: &'a [[f32; 3]],
    pub colors: &'a [[u8; 3]],
}

/// Writes all layers as one binary little-endian PLY vertex list (x, y, z
/// float; red, green, blue uchar), atomically. Layers let a caller put e.g.
/// PC1, PC2 and the flowed PC1 in one file, each in its own colours.
pub fn write_ply(path: &Path, layers: &[PlyLayer]) -> Result<()> {
    for (i, layer) in layers.iter().enumerate() {
        if layer.points.len() != layer.colors.len() {
            return Err(Error::invalid(format!(
                "{}: layer {i} has {} points but {} colours",
                path.display(),
                layer.points.len(),
                layer.colors.len()
            )));
        }
    }
    let n: usize = layers.iter().map(|l| l.points.len()).sum();
    atomic_write(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by halflow\nelement vertex {n}\n\
             property float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        )?;
        let mut record = [0u8; 15];
        for layer in layers {
            for (p, c) in layer.points.iter().zip(layer.colors) {
                for (k, v) in p.iter().enumerate() {
                    record[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
                }
                record[12..].copy_from_slice(c);
                w.write_all(&record)?;
            }
        }
        Ok(())
    })
}
