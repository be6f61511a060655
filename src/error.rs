//! One error type for the whole crate. Every message is one line that names
//! the file (or the thing) and the cause.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The OS failed to read or write a file.
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A file exists but its contents are wrong (format, size, values).
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    /// No usable GPU/CPU adapter, device loss, a kernel that timed out, ...
    #[error("gpu: {0}")]
    Gpu(String),
    /// Weights that do not match the manifest (first mismatch named).
    #[error("weights: {0}")]
    Weights(String),
    /// Arguments or array shapes that a function cannot accept.
    #[error("{0}")]
    Invalid(String),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
    pub fn file(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::File { path: path.into(), msg: msg.into() }
    }
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(msg.into())
    }
}
