//! The library's errors as Python exceptions, with the CLI's one-line text
//! (what `halflow` prints after `error: `).

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// OSError (and its subclasses) for the OS failing on a file, RuntimeError
/// for the device, ValueError for bad data (file contents, weights, arguments).
pub fn to_py(e: halflow::Error) -> PyErr {
    let text = e.to_string();
    match &e {
        halflow::Error::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(text),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(text),
            _ => PyOSError::new_err(text),
        },
        halflow::Error::Gpu(_) => PyRuntimeError::new_err(text),
        halflow::Error::File { .. } | halflow::Error::Weights(_) | halflow::Error::Invalid(_) => PyValueError::new_err(text),
    }
}

/// `?` on a library result inside a binding function.
pub trait IntoPy<T> {
    fn py_err(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for halflow::Result<T> {
    fn py_err(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
