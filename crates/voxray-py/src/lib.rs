//! `voxray._voxray`: the extension module under the `voxray` Python package
//! (`python/voxray`), on the `voxray` library crate. The package's public
//! names are re-exported by `voxray/__init__.py`, which adds the pieces that
//! are plain Python (the keyword arguments of `render`, the widget, the
//! napari reader).
//!
//! Every render option goes through `voxray::options::RenderOptions`, the
//! command line's mapping, and every setting is validated by core
//! (`RenderSettings::resolve_frame`, the camera constructors), so the
//! package refuses what the command line refuses, with its messages.

use pyo3::prelude::*;

mod camera;
mod dask;
mod errors;
mod options;
mod render;
mod study;
mod tf;
mod volume;

#[pymodule]
fn _voxray(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<volume::PyVolume>()?;
    m.add_function(wrap_pyfunction!(volume::open, m)?)?;
    m.add_function(wrap_pyfunction!(volume::sample, m)?)?;
    m.add_function(wrap_pyfunction!(volume::_can_read, m)?)?;
    m.add_function(wrap_pyfunction!(render::sample_preset, m)?)?;
    m.add_class::<render::PyRenderer>()?;
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(render::encode_png, m)?)?;
    m.add_function(wrap_pyfunction!(options::option_acts, m)?)?;
    m.add_function(wrap_pyfunction!(options::render_options, m)?)?;
    m.add_class::<tf::PyTransferFunction>()?;
    m.add_class::<camera::PyCamera>()?;
    m.add_class::<camera::PyArcball>()?;
    m.add_function(wrap_pyfunction!(study::study, m)?)?;
    m.add_function(wrap_pyfunction!(study::gallery, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_frame, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_frame_of_view, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_apron, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_render_part, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_merge, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_empty, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_finish, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_low_side_first, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_range, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(dask::dask_otsu, m)?)?;
    m.add_function(wrap_pyfunction!(dask::zarr_info, m)?)?;
    m.add_function(wrap_pyfunction!(dask::zarr_read, m)?)?;
    Ok(())
}
