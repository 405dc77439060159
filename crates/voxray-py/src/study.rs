//! `voxray.study` and `voxray.gallery`.

use pyo3::exceptions::PyNotImplementedError;
use pyo3::prelude::*;

#[pyfunction]
pub fn study() -> PyResult<()> {
    Err(PyNotImplementedError::new_err("not yet"))
}

#[pyfunction]
pub fn gallery() -> PyResult<()> {
    Err(PyNotImplementedError::new_err("not yet"))
}
