//! NumPy `.npz` (a zip of `.npy` members), read with every member's inflated
//! size bounded before it is inflated: the npy header is inflated first, the
//! shape is checked for what the member is read as (points: at most
//! [`MAX_POINTS`](super::MAX_POINTS) rows of float32/float64), the shape gives
//! the data size, and that size is checked against [`MAX_DECODED_BYTES`],
//! against what the compressed bytes can hold and against what is left of
//! the archive's [`MAX_ARCHIVE_DECODED_BYTES`]. Inflation then stops at that
//! size, whatever the deflate stream holds beyond it (a zip bomb behind a
//! small shape inflates no further than the shape).

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use super::cloud::{Cloud64, RawCloud};
use super::limits::{read_checked, MAX_DECODED_BYTES};
use super::npy;
use super::npy_header::{parse_header, NpyHeader};
use crate::{Error, Result};

/// Deflate expands at most ~1032:1; a member claiming more is corrupt.
const DEFLATE_MAX_RATIO: u64 = 1032;
/// What is inflated before the npy header is parsed.
const HEAD_BYTES: u64 = 64 << 10;
/// What the members read from one archive may inflate to in all: twice
/// [`MAX_DECODED_BYTES`], above the 3.6 GB of the three 50 M-point float64
/// arrays an evaluation pair reads (pos1, pos2, flow).
pub const MAX_ARCHIVE_DECODED_BYTES: u64 = 2 * MAX_DECODED_BYTES;

/// An opened `.npz`; arrays are inflated one at a time, on request.
pub struct Npz {
    path: PathBuf,
    /// Bytes of the whole archive: no member holds more compressed bytes.
    archive_bytes: u64,
    archive: zip::ZipArchive<Cursor<Vec<u8>>>,
    /// Bytes the members read so far may still inflate to.
    budget: u64,
}

impl Npz {
    /// Opens `path` (size-checked like every point file; zip magic first).
    pub fn open(path: &Path) -> Result<Npz> {
        let bytes = read_checked(path, |head, _| match head.starts_with(b"PK") {
            true => Ok(()),
            false => Err("not an .npz file (no zip magic)".into()),
        })?;
        Npz::from_bytes(bytes, path)
    }

    /// An archive held in memory; `path` names it in errors.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<Npz> {
        let archive_bytes = bytes.len() as u64;
        let archive =
            zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| Error::file(path, format!("not an .npz file: {e}")))?;
        Ok(Npz { path: path.to_path_buf(), archive_bytes, archive, budget: MAX_ARCHIVE_DECODED_BYTES })
    }

    /// The member's name in errors: `archive.npz/pos1`.
    fn member_path(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The whole `.npy` bytes of the member `name` (or `name.npy`), if present;
    /// `check` judges its header (the shape it is read as) before the data is inflated.
    fn member(&mut self, name: &str, check: impl Fn(&NpyHeader, &Path) -> Result<()>) -> Result<Option<Vec<u8>>> {
        let path = self.member_path(name);
        let bad = |msg: String| Error::file(&path, msg);
        let file_name = [format!("{name}.npy"), name.to_string()].into_iter().find(|n| self.archive.file_names().any(|f| f == n));
        let Some(file_name) = file_name else { return Ok(None) };
        let mut member = self.archive.by_name(&file_name).map_err(|e| bad(format!("cannot read member: {e}")))?;
        // The directory's claim, but never more than the archive holds.
        let compressed = member.compressed_size().min(self.archive_bytes);
        let mut bytes = Vec::new();
        (&mut member).take(HEAD_BYTES).read_to_end(&mut bytes).map_err(|e| bad(format!("cannot inflate: {e}")))?;
        let header = parse_header(&bytes).map_err(bad)?;
        check(&header, &path)?;
        let need = npy::data_bytes(&header).map_err(bad)?.saturating_add(header.data_start as u64);
        if need > MAX_DECODED_BYTES {
            return Err(bad(format!(
                "array of shape {:?} needs {need} bytes, more than the {MAX_DECODED_BYTES} allowed",
                header.shape
            )));
        }
        if need > compressed.saturating_mul(DEFLATE_MAX_RATIO).saturating_add(HEAD_BYTES) {
            return Err(bad(format!(
                "array of shape {:?} needs {need} bytes, more than its {compressed} compressed bytes can hold",
                header.shape
            )));
        }
        if need > self.budget {
            return Err(bad(format!(
                "array of shape {:?} needs {need} bytes, more than the {} left of the {MAX_ARCHIVE_DECODED_BYTES} one archive may inflate to",
                header.shape, self.budget
            )));
        }
        self.budget -= need;
        // Never past the shape's bytes: the stream may hold far more (a bomb).
        bytes.truncate(need as usize);
        if (bytes.len() as u64) < need {
            bytes.reserve_exact(need as usize - bytes.len());
            let rest = need - bytes.len() as u64;
            (&mut member).take(rest).read_to_end(&mut bytes).map_err(|e| bad(format!("cannot inflate: {e}")))?;
        }
        Ok(Some(bytes))
    }

    /// Points of the first present member among `names` (shape `(N, >=3)`).
    pub fn points(&mut self, names: &[&str]) -> Result<Option<Cloud64>> {
        Ok(self.raw_points(names)?.map(RawCloud::into_cloud64))
    }

    pub(crate) fn raw_points(&mut self, names: &[&str]) -> Result<Option<RawCloud>> {
        for name in names {
            let check = |h: &NpyHeader, p: &Path| npy::points_layout(h, p).map(drop);
            if let Some(bytes) = self.member(name, check)? {
                let path = self.member_path(name);
                let array = npy::split(&bytes).map_err(|m| Error::file(&path, m))?;
                let raw = array.points(&path)?;
                raw.check_magnitude(&path)?;
                return Ok(Some(raw));
            }
        }
        Ok(None)
    }

    /// Every element of the member `name` as a flag (bool or number != 0).
    pub fn flags(&mut self, name: &str) -> Result<Option<Vec<bool>>> {
        let check = |h: &NpyHeader, p: &Path| npy::flags_count(h, p).map(drop);
        let Some(bytes) = self.member(name, check)? else { return Ok(None) };
        let path = self.member_path(name);
        let array = npy::split(&bytes).map_err(|m| Error::file(&path, m))?;
        array.flags(&path).map(Some)
    }
}

/// An `.npz` point cloud: the first member among `points`, `pos1`, `points1`,
/// `pc1`, `xyz` (the names scene-flow data sets use).
pub(crate) fn parse(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let mut npz = Npz::from_bytes(bytes.to_vec(), path)?;
    npz.raw_points(&["points", "pos1", "points1", "pc1", "xyz"])?
        .ok_or_else(|| Error::file(path, "no point array (looked for points, pos1, points1, pc1, xyz)"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn npy(shape: &str, data: &[u8]) -> Vec<u8> {
        let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        b.extend_from_slice(dict.as_bytes());
        b.extend_from_slice(data);
        b
    }

    fn archive(members: &[(&str, Vec<u8>)]) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut zip = zip::ZipWriter::new(&mut out);
        for (name, bytes) in members {
            let options = zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Deflated);
            zip.start_file(*name, options).unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap();
        drop(zip);
        out.into_inner()
    }

    #[test]
    fn members_share_the_archive_budget() {
        let pos = npy("(100, 3)", &[0; 1200]);
        let bytes = archive(&[("pos1.npy", pos.clone()), ("pos2.npy", pos.clone())]);
        let mut npz = Npz::from_bytes(bytes, Path::new("a.npz")).unwrap();
        // Room for one member, not two.
        npz.budget = pos.len() as u64 + 10;
        assert_eq!(npz.points(&["pos1"]).unwrap().unwrap().points.len(), 100);
        let e = npz.points(&["pos2"]).unwrap_err().to_string();
        assert!(e.starts_with("a.npz/pos2: array of shape [100, 3] needs 1271 bytes, more than the 10 left of the"), "{e}");
    }

    #[test]
    fn inflation_stops_at_the_shape() {
        // (2, 3) float32 declared, 1 MiB behind it: the member is the header and 24 bytes.
        let bytes = archive(&[("pos1.npy", npy("(2, 3)", &vec![0; 1 << 20]))]);
        let mut npz = Npz::from_bytes(bytes, Path::new("a.npz")).unwrap();
        let member = npz.member("pos1", |_, _| Ok(())).unwrap().unwrap();
        assert_eq!(member.len(), npy("(2, 3)", &[0; 24]).len());
        assert_eq!(npz.budget, MAX_ARCHIVE_DECODED_BYTES - member.len() as u64);
    }
}
