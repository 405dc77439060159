//! voxray's errors as Python exceptions, with the command line's messages
//! (what `voxray: error: …` prints, without the prefix).

use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyPermissionError, PyRuntimeError, PyTypeError,
    PyValueError,
};
use pyo3::PyErr;
use voxray::Error;

/// A file that is not there: `FileNotFoundError`; one that may not be read:
/// `PermissionError`; anything else wrong with a file or a setting:
/// `ValueError`; a render given up: `KeyboardInterrupt`.
pub fn to_py(e: Error) -> PyErr {
    let text = e.to_string();
    match &e {
        Error::File { message, .. } if message == "no such file" => {
            PyFileNotFoundError::new_err(text)
        }
        Error::File { message, .. } if message == "permission denied" => {
            PyPermissionError::new_err(text)
        }
        Error::Cancelled => PyKeyboardInterrupt::new_err(text),
        _ => PyValueError::new_err(text),
    }
}

/// The GPU failed (no adapter, a lost device, an upload or a frame that
/// failed): `RuntimeError`, with the message.
pub fn gpu(e: Error) -> PyErr {
    match e {
        Error::Cancelled => to_py(e),
        e => PyRuntimeError::new_err(e.to_string()),
    }
}

pub fn type_error(message: impl Into<String>) -> PyErr {
    PyTypeError::new_err(message.into())
}

pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// `Result<T, voxray::Error>` → `PyResult<T>`.
pub trait OrPy<T> {
    fn or_py(self) -> pyo3::PyResult<T>;
}

impl<T> OrPy<T> for voxray::Result<T> {
    fn or_py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
