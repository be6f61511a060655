//! The point-cloud formats, in one table: extension -> reader, whether
//! commands can write it, and the frame a file of it is in by default. Every
//! command that reads or writes points goes through [`input_format`] and
//! [`output_format`], so an unknown extension is an error everywhere (never
//! a silent PLY).

use std::path::Path;

use super::cloud::RawCloud;
use super::{kitti_bin, las, npy, npy_header, npz, pcd, ply, Frame};
use crate::{Error, Result};

type Parse = fn(&[u8], &Path) -> Result<RawCloud>;
type CheckHead = fn(&[u8], u64) -> std::result::Result<(), String>;

/// One file format.
#[derive(Debug)]
pub struct Format {
    /// Lower-case extension without the dot.
    pub ext: &'static str,
    /// What the format is, for `--help` and error messages.
    pub description: &'static str,
    /// The frame a file is taken to be in unless the user says otherwise.
    pub default_frame: Frame,
    /// Whether `flow` can write its rows in it (`.npy` (N, 3), raw `.bin`, `.ply` points).
    pub writable: bool,
    pub(crate) parse: Parse,
    /// Checks the first bytes and the size before the whole file is read.
    pub(crate) check_head: CheckHead,
}

fn npy_head(head: &[u8], _size: u64) -> std::result::Result<(), String> {
    match npy_header::has_magic(head) {
        true => Ok(()),
        false => Err("not a .npy file (no \\x93NUMPY magic)".into()),
    }
}

fn zip_head(head: &[u8], _size: u64) -> std::result::Result<(), String> {
    match head.starts_with(b"PK") {
        true => Ok(()),
        false => Err("not an .npz file (no zip magic)".into()),
    }
}

/// Every format, in the order error messages list them.
pub const FORMATS: &[Format] = &[
    Format {
        ext: "bin",
        description: "KITTI Velodyne: float32 x, y, z, reflectance",
        default_frame: Frame::Velodyne,
        writable: true,
        parse: kitti_bin::parse,
        check_head: kitti_bin::check_head,
    },
    Format {
        ext: "npy",
        description: "NumPy float32/float64 (N, >=3)",
        default_frame: Frame::Net,
        writable: true,
        parse: npy::parse,
        check_head: npy_head,
    },
    Format {
        ext: "npz",
        description: "NumPy zip: the first of points, pos1, points1, pc1, xyz",
        default_frame: Frame::Net,
        writable: false,
        parse: npz::parse,
        check_head: zip_head,
    },
    Format {
        ext: "ply",
        description: "PLY ascii / binary little or big endian, vertex x, y, z",
        default_frame: Frame::Net,
        writable: true,
        parse: ply::parse,
        check_head: ply::check_head,
    },
    Format {
        ext: "pcd",
        description: "PCL PCD ascii / binary / binary_compressed, fields x y z",
        default_frame: Frame::Net,
        writable: false,
        parse: pcd::parse,
        check_head: pcd::check_head,
    },
    Format {
        ext: "las",
        description: "ASPRS LAS 1.0-1.4, point formats 0-10, scaled coordinates (z up)",
        default_frame: Frame::Velodyne,
        writable: false,
        parse: las::parse,
        check_head: las::check_head,
    },
    Format {
        ext: "laz",
        description: "LASzip-compressed LAS",
        default_frame: Frame::Velodyne,
        writable: false,
        parse: las::parse,
        check_head: las::check_head,
    },
];

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default()
}

/// The format of `path` by its extension (case-insensitive), if known.
pub fn format_of(path: &Path) -> Option<&'static Format> {
    format_by_ext(&extension(path))
}

/// The format with extension `ext` (lower-case, no dot).
pub fn format_by_ext(ext: &str) -> Option<&'static Format> {
    FORMATS.iter().find(|f| f.ext == ext)
}

fn list(pick: impl Fn(&Format) -> bool) -> String {
    FORMATS.iter().filter(|f| pick(f)).map(|f| format!(".{}", f.ext)).collect::<Vec<_>>().join(", ")
}

/// The reader for `path`; an unknown extension is an error listing the known ones.
pub fn input_format(path: &Path) -> Result<&'static Format> {
    format_of(path).ok_or_else(|| {
        Error::file(path, format!("unknown point cloud extension {:?} (supported: {})", extension(path), list(|_| true)))
    })
}

/// Writable extensions in the order messages list them (the default output first).
const OUTPUT_ORDER: &[&str] = &["npy", "bin", "ply"];

/// The format `path` is written in; an extension that is unknown or not
/// writable is an error listing the writable ones.
pub fn output_format(path: &Path) -> Result<&'static Format> {
    match format_of(path) {
        Some(f) if f.writable => Ok(f),
        _ => {
            let writable: Vec<String> =
                OUTPUT_ORDER.iter().filter(|e| format_by_ext(e).is_some_and(|f| f.writable)).map(|e| format!(".{e}")).collect();
            Err(Error::file(path, format!("unknown output extension {:?} (supported: {})", extension(path), writable.join(", "))))
        }
    }
}

/// The frame a file is in unless the user says otherwise (network frame for
/// extensions that are not in the table).
pub fn default_frame(path: &Path) -> Frame {
    format_of(path).map_or(Frame::Net, |f| f.default_frame)
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_writable_format_is_listed_in_messages() {
        let listed = super::FORMATS.iter().filter(|f| f.writable).all(|f| super::OUTPUT_ORDER.contains(&f.ext));
        assert!(listed);
    }
}
