//! One error type for the whole crate. Every message is one line that names
//! the file (or the thing) and the cause.

use std::path::PathBuf;

/// The crate's result: [`Error`] unless said otherwise.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong, by kind; `Display` is the one-line message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The OS failed to read or write a file.
    #[error("{}: {source}", escape_controls(&path.display().to_string()))]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file exists but its contents are wrong (format, size, values).
    #[error("{}: {msg}", escape_controls(&path.display().to_string()))]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it (control characters escaped).
        msg: String,
    },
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
    /// [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
    /// `msg` may quote the file (names, strings): control characters are escaped.
    pub fn file(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        Error::File { path: path.into(), msg: escape_controls(&msg.into()) }
    }
    /// [`Error::Invalid`]; control characters in `msg` are escaped.
    pub fn invalid(msg: impl Into<String>) -> Self {
        Error::Invalid(escape_controls(&msg.into()))
    }
}

/// `s` with control characters (newlines included) escaped as Rust writes
/// them (`\n`, `\u{1b}`), so that text taken from a file or a path cannot
/// break an error message over lines.
pub fn escape_controls(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return s.to_string();
    }
    s.chars().map(|c| if c.is_control() { c.escape_default().to_string() } else { c.to_string() }).collect()
}

/// A multi-line message (a dependency's) on one line: whitespace runs become one space.
pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    #[test]
    fn messages_quoting_a_file_stay_on_one_line() {
        let e = super::Error::file("a\nb.pcd", "no x field (fields: \n, \r\u{1b}, intensity)");
        assert_eq!(e.to_string(), "a\\nb.pcd: no x field (fields: \\n, \\r\\u{1b}, intensity)");
        assert_eq!(super::escape_controls("plain"), "plain");
    }
}
