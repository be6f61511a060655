//! Helpers shared by the subcommands: weights, presets, frames, outputs.

use std::path::Path;

use halflow::io::{self, Frame};
use halflow::weights::Weights;
use halflow::{Error, Preset, Result};

/// Frame names on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum FrameArg {
    /// KITTI Velodyne: x forward, y left, z up.
    Velodyne,
    /// Network frame: x left, y up, z forward.
    Net,
}

impl From<FrameArg> for Frame {
    fn from(f: FrameArg) -> Frame {
        match f {
            FrameArg::Velodyne => Frame::Velodyne,
            FrameArg::Net => Frame::Net,
        }
    }
}

impl FrameArg {
    /// `.bin` scans are KITTI Velodyne; other files are taken as network frame.
    pub fn default_for(path: &Path) -> Frame {
        match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
            Some("bin") => Frame::Velodyne,
            _ => Frame::Net,
        }
    }
}

pub fn parse_preset(s: &str) -> Result<Preset> {
    Preset::parse(s)
}

/// `--weights FILE`, or the built-in default weights.
pub fn load_weights(path: Option<&Path>) -> Result<Weights> {
    match path {
        Some(p) => Weights::load(p),
        None => Ok(halflow::default_weights()),
    }
}

/// Fails early (before any work) when `path` cannot be created.
pub fn check_writable(path: &Path) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(Error::file(path, "cannot write: the folder does not exist"));
    }
    tempfile::NamedTempFile::new_in(dir).map(drop).map_err(|e| Error::file(path, format!("cannot write: {e}")))
}
