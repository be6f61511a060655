//! The `.npy` header, parsed here rather than by `npyz`: its parser is
//! exponential in nested brackets (a 312-byte header never finishes), and
//! point arrays only need the plain form numpy writes:
//! `{'descr': '<f4', 'fortran_order': False, 'shape': (N, 3), }`.
//! This parser is one loop over the text, bounded by its length, and refuses
//! anything else (structured dtypes, nesting deeper than the shape tuple).

use super::limits::{MAX_FIELDS, MAX_HEADER_BYTES};
use super::scalar::Scalar;

const MAGIC: &[u8] = b"\x93NUMPY";

/// Element type of an array.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dtype {
    Bool,
    Number(Scalar),
}

/// A parsed header and where the data starts.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct NpyHeader {
    pub dtype: Dtype,
    pub descr: String,
    pub big_endian: bool,
    pub fortran: bool,
    pub shape: Vec<u64>,
    pub data_start: usize,
}

impl NpyHeader {
    pub fn item_size(&self) -> usize {
        match self.dtype {
            Dtype::Bool => 1,
            Dtype::Number(s) => s.size(),
        }
    }
}

/// Whether `bytes` start like an `.npy` file.
pub(crate) fn has_magic(bytes: &[u8]) -> bool {
    bytes.starts_with(MAGIC)
}

/// Parses the header at the start of `bytes` (which may hold only the first
/// part of a file: enough for the header is enough).
pub(crate) fn parse_header(bytes: &[u8]) -> Result<NpyHeader, String> {
    if !has_magic(bytes) {
        return Err("not a .npy file (no \\x93NUMPY magic)".into());
    }
    let short = || "not a .npy file (truncated header)".to_string();
    let major = *bytes.get(6).ok_or_else(short)?;
    let (len, start) = match major {
        1 => (u16::from_le_bytes(bytes.get(8..10).ok_or_else(short)?.try_into().unwrap()) as usize, 10),
        2 | 3 => (u32::from_le_bytes(bytes.get(8..12).ok_or_else(short)?.try_into().unwrap()) as usize, 12),
        v => return Err(format!("npy format version {v} is not supported (1, 2 or 3)")),
    };
    if len > MAX_HEADER_BYTES {
        return Err(format!("npy header of {len} bytes is longer than {MAX_HEADER_BYTES}"));
    }
    let text = bytes.get(start..start + len).ok_or_else(short)?;
    let text = std::str::from_utf8(text).map_err(|_| "npy header is not text".to_string())?;
    let mut header = parse_dict(text)?;
    header.data_start = start + len;
    Ok(header)
}

/// The dictionary literal: keys descr, fortran_order, shape.
fn parse_dict(text: &str) -> Result<NpyHeader, String> {
    check_depth(text)?;
    let mut p = Cursor { s: text.as_bytes(), i: 0 };
    p.expect(b'{')?;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        p.skip_ws();
        if p.eat(b'}') {
            break;
        }
        let key = p.string()?;
        p.skip_ws();
        p.expect(b':')?;
        p.skip_ws();
        match key.as_str() {
            "descr" => {
                if p.peek() == Some(b'[') {
                    return Err("npy header: structured dtypes are not supported".into());
                }
                descr = Some(p.string()?);
            }
            "fortran_order" => fortran = Some(p.boolean()?),
            "shape" => shape = Some(p.tuple()?),
            other => return Err(format!("npy header: unknown key {other:?}")),
        }
        p.skip_ws();
        if !p.eat(b',') {
            p.skip_ws();
            p.expect(b'}')?;
            break;
        }
    }
    let descr = descr.ok_or("npy header has no 'descr'")?;
    let (dtype, big_endian) = parse_descr(&descr)?;
    Ok(NpyHeader {
        dtype,
        descr,
        big_endian,
        fortran: fortran.ok_or("npy header has no 'fortran_order'")?,
        shape: shape.ok_or("npy header has no 'shape'")?,
        data_start: 0,
    })
}

/// A dict holding one tuple is 2 deep; anything deeper is not a point array.
fn check_depth(text: &str) -> Result<(), String> {
    let mut depth = 0usize;
    for b in text.bytes() {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > 2 {
                    return Err("npy header nests brackets more than 2 deep".into());
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

/// `<f4`, `>f8`, `|b1`, `<i2`, `|u1`, ...
fn parse_descr(descr: &str) -> Result<(Dtype, bool), String> {
    let bad = || format!("dtype {descr:?} is not supported");
    let b = descr.as_bytes();
    if b.len() < 3 {
        return Err(bad());
    }
    let big_endian = match b[0] {
        b'<' | b'|' | b'=' => false,
        b'>' => true,
        _ => return Err(bad()),
    };
    let size: usize = descr[2..].parse().map_err(|_| bad())?;
    let dtype = match (b[1], size) {
        (b'b', 1) => Dtype::Bool,
        (b'f', 4 | 8) => Dtype::Number(Scalar::from_pcd("F", size).ok_or_else(bad)?),
        (b'i', _) => Dtype::Number(Scalar::from_pcd("I", size).ok_or_else(bad)?),
        (b'u', _) => Dtype::Number(Scalar::from_pcd("U", size).ok_or_else(bad)?),
        _ => return Err(bad()),
    };
    Ok((dtype, big_endian))
}

struct Cursor<'a> {
    s: &'a [u8],
    i: usize,
}

impl Cursor<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }
    fn skip_ws(&mut self) {
        while self.peek().is_some_and(|c| c.is_ascii_whitespace()) {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        let hit = self.peek() == Some(c);
        self.i += hit as usize;
        hit
    }
    fn expect(&mut self, c: u8) -> Result<(), String> {
        if self.eat(c) {
            return Ok(());
        }
        Err(format!("npy header: expected {:?} at byte {}", c as char, self.i))
    }
    fn string(&mut self) -> Result<String, String> {
        let quote = self.peek().filter(|&q| q == b'\'' || q == b'"').ok_or("npy header: expected a quoted string")?;
        self.i += 1;
        let start = self.i;
        while self.peek().is_some_and(|c| c != quote) {
            self.i += 1;
        }
        let s = std::str::from_utf8(&self.s[start..self.i]).map_err(|_| "npy header is not text")?.to_string();
        self.expect(quote)?;
        Ok(s)
    }
    fn boolean(&mut self) -> Result<bool, String> {
        for (word, v) in [("True", true), ("False", false)] {
            if self.s[self.i..].starts_with(word.as_bytes()) {
                self.i += word.len();
                return Ok(v);
            }
        }
        Err("npy header: fortran_order is not True or False".into())
    }
    fn tuple(&mut self) -> Result<Vec<u64>, String> {
        self.expect(b'(')?;
        let mut dims = Vec::new();
        loop {
            self.skip_ws();
            if self.eat(b')') {
                return Ok(dims);
            }
            let start = self.i;
            while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                self.i += 1;
            }
            let digits = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
            let dim = digits.parse::<u64>().map_err(|_| format!("npy header: bad shape entry at byte {start}"))?;
            if dims.len() == MAX_FIELDS {
                return Err(format!("npy header: shape has more than {MAX_FIELDS} dimensions"));
            }
            dims.push(dim);
            self.skip_ws();
            // Trailing 'L' of Python 2 longs.
            self.eat(b'L');
            self.skip_ws();
            if !self.eat(b',') {
                self.skip_ws();
                self.expect(b')')?;
                return Ok(dims);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(dict: &str) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[1, 0]);
        b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        b.extend_from_slice(dict.as_bytes());
        b
    }

    #[test]
    fn numpy_headers_parse() {
        let h = parse_header(&npy("{'descr': '<f4', 'fortran_order': False, 'shape': (7, 3), }  \n")).unwrap();
        assert_eq!((h.dtype, h.big_endian, h.fortran, h.shape.clone()), (Dtype::Number(Scalar::F32), false, false, vec![7, 3]));
        let h = parse_header(&npy("{'descr': '>f8', 'fortran_order': True, 'shape': (5,)}")).unwrap();
        assert_eq!((h.big_endian, h.fortran, h.shape), (true, true, vec![5]));
        assert_eq!(parse_header(&npy("{'descr': '|b1', 'fortran_order': False, 'shape': ()}")).unwrap().dtype, Dtype::Bool);
    }

    #[test]
    fn hostile_headers_are_refused() {
        let deep = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {}{}}}", "(".repeat(150), ")".repeat(150));
        assert!(parse_header(&npy(&deep)).unwrap_err().contains("2 deep"));
        let structured = "{'descr': ['x'], 'fortran_order': False, 'shape': (3,)}";
        assert!(parse_header(&npy(structured)).unwrap_err().contains("structured"));
        assert!(parse_header(&npy("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999, 3)}")).is_err());
        assert!(parse_header(&npy("{'descr': '<f4'")).is_err());
        assert!(parse_header(b"\x93NUMPY\x01").is_err());
        assert!(parse_header(&npy("{'descr': '<c16', 'fortran_order': False, 'shape': (3,)}")).is_err());
    }
}
