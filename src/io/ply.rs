//! PLY: reads ascii, binary_little_endian and binary_big_endian (`vertex`
//! element with x, y, z; every other property and element is skipped by its
//! declared type, with a notice); writes binary little-endian x, y, z float +
//! red, green, blue uchar.
//!
//! Totality: the header ends only at an `end_header` line (not inside a
//! comment), counts are checked with checked arithmetic, every skip loop
//! consumes input or is not entered, and a binary body must end exactly where
//! the header says (misaligned records are an error, not points).

use std::path::Path;

use super::atomic_write;
use super::cloud::{Coords, RawCloud};
use super::limits::{add, check_point_count, header_lines, mul, MAX_FIELDS};
use super::scalar::Scalar;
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

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Binary { big_endian: bool },
}

/// Names that carry a per-point intensity in common PLY exporters.
const INTENSITY_NAMES: &[&str] = &["intensity", "scalar_intensity", "reflectance", "remission"];

/// Checks the magic bytes before the file is read whole.
pub(crate) fn check_head(head: &[u8], _size: u64) -> std::result::Result<(), String> {
    // An empty file gets its own message from `parse`.
    match head.is_empty() || head.starts_with(b"ply") {
        true => Ok(()),
        false => Err("not a PLY file (no 'ply' magic)".into()),
    }
}

pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let bad = |msg: String| Error::file(path, msg);
    if bytes.is_empty() {
        return Err(bad("empty file".into()));
    }
    let (encoding, elements, body_start) = parse_header(bytes).map_err(bad)?;
    let body = &bytes[body_start..];
    let vertex_pos = elements.iter().position(|e| e.name == "vertex").ok_or_else(|| bad("no vertex element".into()))?;
    let vertex = &elements[vertex_pos];
    let index_of = |want: &str| vertex.props.iter().position(|p| matches!(p, Prop::Scalar(n, _) if n.eq_ignore_ascii_case(want)));
    let (ix, iy, iz) = match (index_of("x"), index_of("y"), index_of("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err(bad("vertex element has no x, y, z properties".into())),
    };
    if vertex.props.iter().any(|p| matches!(p, Prop::List(..))) {
        return Err(bad("list property in vertex element".into()));
    }
    let ii = INTENSITY_NAMES.iter().find_map(|n| index_of(n));
    let n = check_point_count(path, vertex.count)?;
    if n == 0 {
        return Err(bad("no points (vertex count 0)".into()));
    }
    let ty = |i: usize| match &vertex.props[i] {
        Prop::Scalar(_, t) => *t,
        Prop::List(..) => Scalar::F64,
    };
    // Types float32 holds exactly stay float32; doubles and wide integers are read as float64.
    let narrow = [ix, iy, iz].iter().all(|&i| matches!(ty(i), Scalar::F32 | Scalar::I8 | Scalar::U8 | Scalar::I16 | Scalar::U16));
    let mut xyz: Vec<[f64; 3]> = Vec::new();
    let mut intensity: Option<Vec<f32>> = ii.map(|_| Vec::new());
    let mut push = |v: &[f64]| {
        xyz.push([v[ix], v[iy], v[iz]]);
        if let (Some(i), Some(out)) = (ii, intensity.as_mut()) {
            out.push(v[i] as f32);
        }
    };
    match encoding {
        Encoding::Ascii => read_ascii(body, &elements, vertex_pos, &mut push).map_err(bad)?,
        Encoding::Binary { big_endian } => read_binary(body, &elements, vertex_pos, big_endian, &mut push).map_err(bad)?,
    }
    let coords = if narrow { Coords::F32(xyz.iter().map(|p| p.map(|c| c as f32)).collect()) } else { Coords::F64(xyz) };
    let ignored: Vec<String> =
        elements.iter().filter(|e| e.name != "vertex" && e.count > 0).map(|e| format!("{} {}", e.count, e.name)).collect();
    let notices = match ignored.is_empty() {
        true => vec![],
        false => vec![format!("ignored {} (only the vertex element is read)", ignored.join(", "))],
    };
    Ok(RawCloud { coords, intensity, notices })
}

fn read_ascii(
    body: &[u8],
    elements: &[Element],
    vertex_pos: usize,
    push: &mut dyn FnMut(&[f64]),
) -> std::result::Result<(), String> {
    let text = std::str::from_utf8(body).map_err(|_| "ascii body is not text")?;
    let mut tokens = text.split_ascii_whitespace();
    let mut next = || -> std::result::Result<f64, String> {
        let t = tokens.next().ok_or("unexpected end of ascii data")?;
        t.parse::<f64>().map_err(|_| format!("bad number {t:?} in ascii data"))
    };
    // Elements before the vertices: each item takes at least one token (the
    // loop ends with the tokens), items of elements without properties take none.
    for element in elements[..vertex_pos].iter().filter(|e| !e.props.is_empty()) {
        for _ in 0..element.count {
            for prop in &element.props {
                if let Prop::List(..) = prop {
                    let len = next()?;
                    if !(len >= 0.0 && len.fract() == 0.0) {
                        return Err(format!("bad list length {len} in ascii data"));
                    }
                    for _ in 0..len as u64 {
                        next()?;
                    }
                } else {
                    next()?;
                }
            }
        }
    }
    let vertex = &elements[vertex_pos];
    let mut values = Vec::with_capacity(vertex.props.len());
    for _ in 0..vertex.count {
        values.clear();
        for _ in &vertex.props {
            values.push(next()?);
        }
        push(&values);
    }
    Ok(())
}

fn read_binary(
    body: &[u8],
    elements: &[Element],
    vertex_pos: usize,
    big: bool,
    push: &mut dyn FnMut(&[f64]),
) -> std::result::Result<(), String> {
    let len = body.len() as u64;
    let mut pos = 0u64;
    for (k, element) in elements.iter().enumerate() {
        let fixed: Option<u64> = element.props.iter().try_fold(0u64, |s, p| match p {
            Prop::Scalar(_, t) => Some(s + t.size() as u64),
            Prop::List(..) => None,
        });
        match fixed {
            Some(stride) => {
                let bytes = mul(element.count, stride, &format!("element {} size", element.name))?;
                let end = add(pos, bytes, "PLY body size")?;
                if end > len {
                    return Err(format!(
                        "binary {} data is truncated: {} bytes for {} items of {stride} bytes",
                        element.name,
                        len - pos,
                        element.count
                    ));
                }
                if k == vertex_pos {
                    let records = &body[pos as usize..end as usize];
                    decode_records(records, &element.props, stride as usize, big, push);
                }
                pos = end;
            }
            // Items with a list: each takes at least its count byte, and
            // every step compares the offset with the body length.
            None => {
                for _ in 0..element.count {
                    for prop in &element.props {
                        let (size, items) = match prop {
                            Prop::Scalar(_, t) => (t.size() as u64, 0),
                            Prop::List(ct, it) => {
                                let c = body
                                    .get(pos as usize..(pos as usize).saturating_add(ct.size()))
                                    .ok_or("binary data is truncated")?;
                                let count = ct.read(c, big);
                                if !(count >= 0.0 && count.fract() == 0.0) {
                                    return Err(format!("bad list length {count} in {}", element.name));
                                }
                                (ct.size() as u64, mul(count as u64, it.size() as u64, "list size")?)
                            }
                        };
                        pos = add(add(pos, size, "PLY body size")?, items, "PLY body size")?;
                        if pos > len {
                            return Err(format!("binary {} data is truncated", element.name));
                        }
                    }
                }
            }
        }
    }
    if pos != len {
        return Err(format!(
            "misaligned records: the header describes {pos} body bytes but the file has {len} (wrong vertex count or property types?)"
        ));
    }
    Ok(())
}

fn decode_records(records: &[u8], props: &[Prop], stride: usize, big: bool, push: &mut dyn FnMut(&[f64])) {
    let mut offsets = Vec::with_capacity(props.len());
    let mut at = 0;
    for p in props {
        if let Prop::Scalar(_, t) = p {
            offsets.push((at, *t));
            at += t.size();
        }
    }
    let mut values = Vec::with_capacity(props.len());
    for record in records.chunks_exact(stride.max(1)) {
        values.clear();
        values.extend(offsets.iter().map(|&(o, t)| t.read(&record[o..], big)));
        push(&values);
    }
}

/// Parses the header: the encoding, the elements and the first body byte.
fn parse_header(bytes: &[u8]) -> std::result::Result<(Encoding, Vec<Element>, usize), String> {
    check_head(bytes, 0)?;
    let (lines, body_start) = header_lines(bytes, "PLY", |l| l.trim_end() == "end_header")?;
    if lines.last().is_none_or(|l| l.trim_end() != "end_header") {
        return Err("PLY header has no end_header line".into());
    }
    if lines[0].trim_end() != "ply" {
        return Err("not a PLY file (first line is not 'ply')".into());
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in &lines[1..lines.len() - 1] {
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        let props = |elements: &mut Vec<Element>| -> std::result::Result<usize, String> {
            let e = elements.last().ok_or("property before any element")?;
            match e.props.len() < MAX_FIELDS {
                true => Ok(elements.len() - 1),
                false => Err(format!("element {} has more than {MAX_FIELDS} properties", e.name)),
            }
        };
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", "ascii", _] => encoding = Some(Encoding::Ascii),
            ["format", "binary_little_endian", _] => encoding = Some(Encoding::Binary { big_endian: false }),
            ["format", "binary_big_endian", _] => encoding = Some(Encoding::Binary { big_endian: true }),
            ["format", other, ..] => return Err(format!("PLY format {other} is not supported")),
            ["element", name, count] => {
                if elements.len() == MAX_FIELDS {
                    return Err(format!("PLY header has more than {MAX_FIELDS} elements"));
                }
                let count = count.parse().map_err(|_| format!("bad element count {count:?}"))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            ["property", "list", ct, it, _name] => {
                let ty = |t: &str| Scalar::from_ply(t).ok_or(format!("unknown PLY type {t:?}"));
                let prop = Prop::List(ty(ct)?, ty(it)?);
                let e = props(&mut elements)?;
                elements[e].props.push(prop);
            }
            ["property", ty, name] => {
                let t = Scalar::from_ply(ty).ok_or(format!("unknown PLY type {ty:?}"))?;
                let e = props(&mut elements)?;
                elements[e].props.push(Prop::Scalar(name.to_string(), t));
            }
            _ => return Err(format!("bad PLY header line {line:?}")),
        }
    }
    let encoding = encoding.ok_or("PLY header has no format line")?;
    Ok((encoding, elements, body_start))
}

/// One group of points with a colour per point (`colors.len() == points.len()`)
/// and, optionally, a label per point.
#[derive(Clone, Copy, Debug)]
pub struct PlyLayer<'a> {
    /// The layer's points.
    pub points: &'a [[f32; 3]],
    /// RGB of each point.
    pub colors: &'a [[u8; 3]],
    /// Written as a `label` uchar property when some layer has labels
    /// (layers without get 255).
    pub labels: Option<&'a [u8]>,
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
        if layer.labels.is_some_and(|l| l.len() != layer.points.len()) {
            return Err(Error::invalid(format!("{}: layer {i} has a label count unlike its point count", path.display())));
        }
    }
    let n: usize = layers.iter().map(|l| l.points.len()).sum();
    let labelled = layers.iter().any(|l| l.labels.is_some());
    atomic_write(path, |w| {
        write!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by halflow\nelement vertex {n}\n\
             property float x\nproperty float y\nproperty float z\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\n{}end_header\n",
            if labelled { "property uchar label\n" } else { "" }
        )?;
        let mut record = [0u8; 16];
        let size = if labelled { 16 } else { 15 };
        for layer in layers {
            for (i, (p, c)) in layer.points.iter().zip(layer.colors).enumerate() {
                for (k, v) in p.iter().enumerate() {
                    record[4 * k..4 * k + 4].copy_from_slice(&v.to_le_bytes());
                }
                record[12..15].copy_from_slice(c);
                record[15] = layer.labels.map_or(255, |l| l[i]);
                w.write_all(&record[..size])?;
            }
        }
        Ok(())
    })
}
