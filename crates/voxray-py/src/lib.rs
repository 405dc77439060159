use pyo3::prelude::*;
#[pymodule]
fn _voxray(_m: &Bound<'_, PyModule>) -> PyResult<()> { Ok(()) }
