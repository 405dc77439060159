//! What `voxray.dask` (sort-last frames on Dask) calls: a frame described
//! once on the client as JSON (settings, camera, size; every option checked
//! as `render` checks it, against the whole volume's facts), each part
//! rendered on a worker into its partial, the partials merged and the image
//! finished (`voxray_cpu::part`); the value range and histogram of a chunk
//! and Otsu's threshold of their sum (the whole volume's defaults); OME-Zarr
//! metadata and boxes read on the worker that renders them.

use numpy::{PyArray1, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde_json::{json, Value};
use voxray::part::{self, Part, Partial};
use voxray::{Camera, Mode, Projection, RenderSettings, Vec3, VolumeFacts, VoxelData};

use crate::errors::{type_error, value_error, OrPy};
use crate::volume::PyVolume;

/// The whole volume's facts from the dict `voxray.dask` keeps.
fn facts_of(d: &Bound<'_, PyDict>) -> PyResult<VolumeFacts> {
    let get = |k: &str| {
        d.get_item(k)?
            .ok_or_else(|| type_error(format!("the volume's facts lack '{k}'")))
    };
    let dims: [usize; 3] = get("dims")?.extract()?;
    let spacing: [f64; 3] = get("spacing")?.extract()?;
    let range: (f64, f64) = get("value_range")?.extract()?;
    voxray::volume::check_dims(&format!("{}", get("name")?), dims).or_py()?;
    let facts = VolumeFacts {
        name: get("name")?.extract()?,
        dims,
        spacing,
        value_range: range,
        threshold: get("threshold")?.extract()?,
    };
    Ok(facts)
}

fn vec3(v: Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

fn vec3_of(v: &Value, what: &str) -> PyResult<Vec3> {
    let a: [f32; 3] = serde_json::from_value(v.clone())
        .map_err(|_| value_error(format!("the frame's camera {what} is not three numbers")))?;
    Ok(Vec3::new(a[0], a[1], a[2]))
}

/// A frame: settings, camera and size.
struct Frame {
    settings: RenderSettings,
    camera: Camera,
    width: u32,
    height: u32,
}

fn frame_json(f: &Frame) -> String {
    let c = &f.camera;
    json!({
        "settings": f.settings,
        "camera": {
            "eye": vec3(c.eye), "forward": vec3(c.forward), "right": vec3(c.right), "up": vec3(c.up),
            "projection": c.projection, "half_height": c.half_height,
        },
        "width": f.width,
        "height": f.height,
    })
    .to_string()
}

/// A frame's JSON and its settings.
fn json_and_settings(text: &str) -> PyResult<(Value, RenderSettings)> {
    let v: Value = serde_json::from_str(text).map_err(|e| value_error(format!("a frame that is not JSON: {e}")))?;
    let settings = serde_json::from_value(v["settings"].clone())
        .map_err(|e| value_error(format!("the frame's settings: {e}")))?;
    Ok((v, settings))
}

/// The orbit camera of `view` for the whole volume's box (as
/// `Camera::for_volume` makes it; no orientation: a dask array has none).
fn orbit_camera(facts: &VolumeFacts, view: &voxray::View, width: u32, height: u32) -> PyResult<Camera> {
    let size = [0, 1, 2].map(|a| ((facts.dims[a] - 1) as f64 * facts.spacing[a]) as f32);
    Camera::oriented(Vec3::new(size[0], size[1], size[2]), None, view, width as f32 / height as f32).or_py()
}

fn frame_of_json(text: &str) -> PyResult<Frame> {
    let (v, settings) = json_and_settings(text)?;
    let c = &v["camera"];
    let projection: Projection = serde_json::from_value(c["projection"].clone())
        .map_err(|e| value_error(format!("the frame's projection: {e}")))?;
    let camera = Camera {
        eye: vec3_of(&c["eye"], "eye")?,
        forward: vec3_of(&c["forward"], "forward")?,
        right: vec3_of(&c["right"], "right")?,
        up: vec3_of(&c["up"], "up")?,
        projection,
        half_height: c["half_height"].as_f64().unwrap_or(f64::NAN) as f32,
    };
    camera.validate().or_py()?;
    let size = |k: &str| {
        v[k].as_u64()
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| value_error(format!("the frame's {k} is not a whole number")))
    };
    Ok(Frame {
        settings,
        camera,
        width: size("width")?,
        height: size("height")?,
    })
}

/// _voxray.dask_frame(whole, options) -> str: the frame `render(volume,
/// **options)` would draw of the whole volume, as JSON, checked.
#[pyfunction]
pub fn dask_frame(py: Python<'_>, whole: &Bound<'_, PyDict>, options: &Bound<'_, PyDict>) -> PyResult<String> {
    let facts = facts_of(whole)?;
    let p = crate::options::parse(py, options, voxray::Backend::Cpu, &|k| k != "backend" && k != "threads", "voxray.dask.render")?;
    let o = &p.options;
    let (settings, view) = o.settings_over(None);
    o.check(&settings, &view).or_py()?;
    if !settings.channels.is_empty() {
        return Err(value_error("voxray.dask renders one channel"));
    }
    let (width, height) = o.size;
    voxray::settings::check_image_size(width, height).or_py()?;
    let camera = match p.camera {
        Some(c) => c,
        None => orbit_camera(&facts, &view, width, height)?,
    };
    settings.resolve_facts(&facts).or_py()?;
    Ok(frame_json(&Frame { settings, camera, width, height }))
}

/// _voxray.dask_frame_of_view(whole, text) -> str: a frame given as
/// {"settings", "view", "width", "height"} (the command line's `--dask`)
/// with its orbit camera for the whole volume, as `dask_frame` gives it.
#[pyfunction]
pub fn dask_frame_of_view(whole: &Bound<'_, PyDict>, text: &str) -> PyResult<String> {
    let facts = facts_of(whole)?;
    let (v, settings) = json_and_settings(text)?;
    let view: voxray::View = serde_json::from_value(v["view"].clone())
        .map_err(|e| value_error(format!("the frame's view: {e}")))?;
    let (width, height) = (
        v["width"].as_u64().unwrap_or(0) as u32,
        v["height"].as_u64().unwrap_or(0) as u32,
    );
    voxray::settings::check_image_size(width, height).or_py()?;
    let camera = orbit_camera(&facts, &view, width, height)?;
    settings.resolve_facts(&facts).or_py()?;
    Ok(frame_json(&Frame { settings, camera, width, height }))
}

/// _voxray.dask_apron(frame) -> int: voxels of apron each part needs.
#[pyfunction]
pub fn dask_apron(frame: &str) -> PyResult<usize> {
    Ok(part::apron(&frame_of_json(frame)?.settings))
}

/// A partial as Python holds it: (mode, pixels (H, W, 4) float32, depth
/// (H, W) float32 or None, samples taken).
fn partial_to_py<'py>(py: Python<'py>, p: Partial) -> PyResult<Bound<'py, PyTuple>> {
    let (w, h) = (p.width as usize, p.height as usize);
    let pixels = PyArray1::from_vec(py, p.pixels.into_flattened()).call_method1("reshape", ((h, w, 4),))?;
    let depth = if p.mode == Mode::Iso {
        PyArray1::from_vec(py, p.depth).call_method1("reshape", ((h, w),))?
    } else {
        py.None().into_bound(py)
    };
    PyTuple::new(py, [p.mode.name().into_pyobject(py)?.into_any(), pixels, depth, p.stats.evaluated.into_pyobject(py)?.into_any()])
}

fn partial_of(t: &Bound<'_, PyAny>) -> PyResult<Partial> {
    let (mode, pixels, depth, samples): (String, PyReadonlyArray3<'_, f32>, Option<numpy::PyReadonlyArray2<'_, f32>>, u64) =
        t.extract().map_err(|_| type_error("a partial is (mode, float32 (H, W, 4) pixels, float32 (H, W) depth or None, samples)"))?;
    let mode = voxray::options::parse_mode(&mode).or_py()?;
    let shape = pixels.shape();
    if shape[2] != 4 {
        return Err(value_error("a partial's pixels are (H, W, 4)"));
    }
    let flat: Vec<f32> = pixels.as_array().iter().copied().collect();
    let px: Vec<[f32; 4]> = flat.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    let p = Partial {
        mode,
        width: shape[1] as u32,
        height: shape[0] as u32,
        pixels: px,
        depth: depth.map(|d| d.as_array().iter().copied().collect()).unwrap_or_default(),
        stats: voxray::Stats { evaluated: samples, ..Default::default() },
    };
    p.check().or_py()?;
    Ok(p)
}

/// _voxray.dask_render_part(part, origin, cells, whole, frame) -> partial:
/// `part` (a Volume of the part's voxels and apron, its voxel (0, 0, 0) at
/// the whole volume's `origin` (x, y, z)) owning `cells` ((start, end) per
/// axis x, y, z), rendered into its partial of `frame`.
#[pyfunction]
pub fn dask_render_part<'py>(
    py: Python<'py>,
    part: PyRef<'py, PyVolume>,
    origin: [usize; 3],
    cells: [(usize, usize); 3],
    whole: &Bound<'py, PyDict>,
    frame: &str,
) -> PyResult<Bound<'py, PyTuple>> {
    let facts = facts_of(whole)?;
    let f = frame_of_json(frame)?;
    let v = part.inner.clone();
    drop(part);
    let p = py
        .detach(|| {
            part::render_part(
                &Part { volume: &v, origin, cells: cells.map(|(a, b)| a..b) },
                &facts,
                &f.settings,
                &f.camera,
                f.width,
                f.height,
            )
        })
        .or_py()?;
    partial_to_py(py, p)
}

/// _voxray.dask_merge(front, back) -> partial (`Partial::merge`).
#[pyfunction]
pub fn dask_merge<'py>(py: Python<'py>, front: &Bound<'py, PyAny>, back: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
    let (a, b) = (partial_of(front)?, partial_of(back)?);
    let m = py.detach(|| Partial::merge(&a, &b)).or_py()?;
    partial_to_py(py, m)
}

/// _voxray.dask_empty(frame) -> partial: what a part with no cells gives.
#[pyfunction]
pub fn dask_empty<'py>(py: Python<'py>, frame: &str) -> PyResult<Bound<'py, PyTuple>> {
    let f = frame_of_json(frame)?;
    partial_to_py(py, Partial::empty(f.settings.mode, f.width, f.height))
}

/// _voxray.dask_finish(partial, whole, frame) -> (H, W, 4) float32: the image.
#[pyfunction]
pub fn dask_finish<'py>(
    py: Python<'py>,
    partial: &Bound<'py, PyAny>,
    whole: &Bound<'py, PyDict>,
    frame: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let (p, facts, f) = (partial_of(partial)?, facts_of(whole)?, frame_of_json(frame)?);
    let r = f.settings.resolve_facts(&facts).or_py()?;
    let image = p.finish(&r).or_py()?;
    PyArray1::from_vec(py, image.pixels.into_flattened())
        .call_method1("reshape", ((f.height as usize, f.width as usize, 4),))
}

/// _voxray.dask_low_side_first(frame, spacing, axis, voxel) -> bool
/// (`part::low_side_first`, with axis 0 = x).
#[pyfunction]
pub fn dask_low_side_first(frame: &str, spacing: [f64; 3], axis: usize, voxel: usize) -> PyResult<bool> {
    if axis > 2 {
        return Err(value_error(format!("axis {axis}: 0 (x), 1 (y) or 2 (z)")));
    }
    Ok(part::low_side_first(&frame_of_json(frame)?.camera, spacing, axis, voxel))
}

/// _voxray.dask_range(part) -> (lo, hi): the finite value range of a
/// chunk (None for none), as `Volume::value_range` finds it.
#[pyfunction]
pub fn dask_range(part: PyRef<'_, PyVolume>) -> Option<(f64, f64)> {
    voxray::volume::finite_range(&part.inner.data)
}

/// _voxray.dask_histogram(part, lo, hi) -> 256 counts over [lo, hi], as
/// `Volume::threshold` bins them.
#[pyfunction]
pub fn dask_histogram(part: PyRef<'_, PyVolume>, lo: f64, hi: f64) -> Vec<u64> {
    voxray::volume::histogram(&part.inner.data, (lo, hi), 256)
}

/// _voxray.dask_otsu(counts, lo, hi) -> float (`volume::otsu`).
#[pyfunction]
pub fn dask_otsu(counts: Vec<u64>, lo: f64, hi: f64) -> f64 {
    voxray::volume::otsu(&counts, (lo, hi))
}

/// _voxray.zarr_info(path) -> dict: an OME-Zarr image's level 0 (dims x,
/// y, z, spacing, dtype, chunk shape, the stored statistics) without voxels.
#[pyfunction]
pub fn zarr_info<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let z = voxray::formats::zarr::ZarrImage::open(&path, &Default::default()).or_py()?;
    let d = PyDict::new(py);
    d.set_item("name", z.name())?;
    d.set_item("dims", z.dims(0))?;
    d.set_item("spacing", z.spacing(0))?;
    d.set_item("dtype", crate::volume::numpy_name(z.scalar_type()))?;
    d.set_item("chunks", z.chunk_shape(0))?;
    d.set_item("statistics", z.statistics())?;
    Ok(d)
}

/// _voxray.zarr_read(path, origin, size) -> (z, y, x) array: the box of
/// level 0 from `origin` (x, y, z), `size` voxels.
#[pyfunction]
pub fn zarr_read<'py>(py: Python<'py>, path: std::path::PathBuf, origin: [usize; 3], size: [usize; 3]) -> PyResult<Bound<'py, PyAny>> {
    let z = voxray::formats::zarr::ZarrImage::open(&path, &Default::default()).or_py()?;
    let data = py.detach(|| z.read_box(0, origin, size)).or_py()?;
    let shape = (size[2], size[1], size[0]);
    let flat = match data {
        VoxelData::U8(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::I8(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::U16(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::I16(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::U32(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::I32(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::F32(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
        VoxelData::F64(v) => PyArray1::from_vec(py, v.to_vec()).into_any(),
    };
    flat.call_method1("reshape", (shape,))
}
