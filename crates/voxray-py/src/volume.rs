//! `voxray.Volume`, `voxray.open` and `voxray.sample`: volumes read from
//! files, or wrapped around numpy arrays without copying them.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::ndarray::ArrayView3;
use numpy::{Element, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use voxray::options::ReaderFlags;
use voxray::volume::Orientation;
use voxray::{with_voxels, ScalarType, Volume, VoxelData, VoxelSource, Voxels};

use crate::errors::{type_error, value_error, OrPy};

/// A numpy array's memory, read in place. The array is kept alive (a
/// reference to it) as long as any volume reads from it; it was made
/// C-contiguous, aligned and native-endian before (`np.require`), so the
/// pointer covers `len` valid values of `T`.
struct NumpySource<T> {
    _array: Py<PyAny>,
    ptr: *const T,
    len: usize,
}

// SAFETY: the memory stays where it is while `_array` holds the array (a
// numpy array never moves its buffer while it is referenced), and `Py` may
// be sent and shared between threads. Python code can write the array while
// a render reads it (the caller's business, as with any view of a buffer):
// the renderers' memory safety rests on the dimensions, never on the values.
unsafe impl<T> Send for NumpySource<T> {}
unsafe impl<T> Sync for NumpySource<T> {}

impl<T: 'static> VoxelSource<T> for NumpySource<T> {
    fn voxels(&self) -> &[T] {
        // SAFETY: see the type's comment; len ≥ 1 (every axis has a voxel).
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

/// A scalar volume on a regular grid, in voxray's terms: `dims` are
/// (x, y, z), `data` is the numpy array indexed (z, y, x).
#[pyclass(name = "Volume", module = "voxray")]
pub struct PyVolume {
    pub inner: Arc<Volume>,
    /// The numpy array the voxels are read from, when they came from one.
    array: Option<Py<PyAny>>,
    /// The bundled sample: renders start from its gallery preset, as
    /// `voxray render --sample` does.
    pub sample: bool,
    /// Whether the constructor had to copy the array it was given.
    copied: bool,
}

impl PyVolume {
    pub fn from_volume(volume: Volume, sample: bool) -> Self {
        PyVolume {
            inner: Arc::new(volume),
            array: None,
            sample,
            copied: false,
        }
    }
}

fn borrowed<T: Element + Copy + 'static>(
    array: &Bound<'_, PyAny>,
    wrap: fn(Voxels<T>) -> VoxelData,
) -> PyResult<VoxelData> {
    let a = array
        .cast::<PyArray3<T>>()
        .map_err(|e| type_error(e.to_string()))?;
    let source = NumpySource {
        _array: array.clone().unbind(),
        ptr: a.data() as *const T,
        len: a.len(),
    };
    Ok(wrap(Voxels::borrowed(Arc::new(source))))
}

/// The voxel type of a numpy dtype: (kind, item size).
fn scalar_type_of(kind: &str, size: usize) -> Option<ScalarType> {
    Some(match (kind, size) {
        ("u", 1) => ScalarType::U8,
        ("i", 1) => ScalarType::I8,
        ("u", 2) => ScalarType::U16,
        ("i", 2) => ScalarType::I16,
        ("u", 4) => ScalarType::U32,
        ("i", 4) => ScalarType::I32,
        ("f", 4) => ScalarType::F32,
        ("f", 8) => ScalarType::F64,
        _ => return None,
    })
}

/// The numpy dtype name of a voxel type.
pub fn numpy_name(t: ScalarType) -> &'static str {
    match t {
        ScalarType::I8 => "int8",
        ScalarType::U8 => "uint8",
        ScalarType::I16 => "int16",
        ScalarType::U16 => "uint16",
        ScalarType::I32 => "int32",
        ScalarType::U32 => "uint32",
        ScalarType::F32 => "float32",
        ScalarType::F64 => "float64",
    }
}

pub fn three(v: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; 3]> {
    let items: Vec<f64> = v
        .extract()
        .map_err(|_| type_error(format!("{what} must be three numbers, got {}", repr(v))))?;
    items
        .try_into()
        .map_err(|_| value_error(format!("{what} must be three numbers, got {}", repr(v))))
}

pub fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

#[pymethods]
impl PyVolume {
    /// Volume(array, spacing=(1, 1, 1), origin=None, directions=None, name="array")
    ///
    /// Wraps a 3-D numpy array indexed (z, y, x) (x last, as numpy and napari
    /// index volumes) of uint8, int8, uint16, int16, uint32, int32, float32 or
    /// float64. A C-contiguous array is read in place, not copied (`data` is
    /// the array; changes to it show in later renders once `refresh()` is
    /// called for the statistics); a Fortran-ordered, strided or byte-swapped
    /// one is copied once. `spacing` is (sx, sy, sz), the distance between
    /// voxel centres along x, y and z; `origin` (LPS) and `directions` (the
    /// unit vectors of the x, y and z index axes in LPS, one per row) place
    /// the volume in patient space, for `view="anterior"` and the like.
    #[new]
    #[pyo3(signature = (array, spacing=None, origin=None, directions=None, name=None))]
    fn new(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        spacing: Option<&Bound<'_, PyAny>>,
        origin: Option<&Bound<'_, PyAny>>,
        directions: Option<&Bound<'_, PyAny>>,
        name: Option<String>,
    ) -> PyResult<Self> {
        let np = py.import("numpy")?;
        if array.is_instance_of::<PyVolume>() {
            return Err(type_error(
                "Volume() takes a numpy array; this is a Volume already",
            ));
        }
        let a0 = np.call_method1("asarray", (array,))?;
        let ndim: usize = a0.getattr("ndim")?.extract()?;
        let shape: Vec<usize> = a0.getattr("shape")?.extract()?;
        if ndim != 3 {
            return Err(value_error(format!(
                "a volume needs a 3-D array indexed (z, y, x), got an array of shape {}",
                repr(&a0.getattr("shape")?)
            )));
        }
        let dtype = a0.getattr("dtype")?;
        let kind: String = dtype.getattr("kind")?.extract()?;
        let size: usize = dtype.getattr("itemsize")?.extract()?;
        let Some(ty) = scalar_type_of(&kind, size) else {
            return Err(type_error(format!(
                "voxray reads uint8, int8, uint16, int16, uint32, int32, float32 and float64 voxels; this array holds {}",
                dtype.str()?
            )));
        };
        // Native byte order, C order, aligned: read in place when it is all three.
        let mut a = a0.clone();
        if !dtype.getattr("isnative")?.extract::<bool>()? {
            a = a.call_method1("astype", (dtype.call_method1("newbyteorder", ("=",))?,))?;
        }
        let kw = PyDict::new(py);
        kw.set_item("requirements", PyList::new(py, ["C", "A"])?)?;
        a = np.call_method("require", (&a,), Some(&kw))?;
        let copied = !a.is(array);
        let data = match ty {
            ScalarType::U8 => borrowed::<u8>(&a, VoxelData::U8)?,
            ScalarType::I8 => borrowed::<i8>(&a, VoxelData::I8)?,
            ScalarType::U16 => borrowed::<u16>(&a, VoxelData::U16)?,
            ScalarType::I16 => borrowed::<i16>(&a, VoxelData::I16)?,
            ScalarType::U32 => borrowed::<u32>(&a, VoxelData::U32)?,
            ScalarType::I32 => borrowed::<i32>(&a, VoxelData::I32)?,
            ScalarType::F32 => borrowed::<f32>(&a, VoxelData::F32)?,
            ScalarType::F64 => borrowed::<f64>(&a, VoxelData::F64)?,
        };
        let spacing = match spacing {
            Some(s) => three(s, "spacing")?,
            None => [1.0; 3],
        };
        let name = name.unwrap_or_else(|| "array".into());
        let mut volume =
            Volume::new(name, [shape[2], shape[1], shape[0]], spacing, data).or_py()?;
        if origin.is_some() || directions.is_some() {
            let mut o = Orientation::default();
            if let Some(v) = origin {
                o.origin = three(v, "origin")?;
            }
            if let Some(d) = directions {
                let rows: Vec<Bound<'_, PyAny>> = d
                    .try_iter()?
                    .collect::<PyResult<_>>()
                    .map_err(|_| type_error("directions must be three rows of three numbers"))?;
                if rows.len() != 3 {
                    return Err(value_error(format!(
                        "directions must be three rows of three numbers (the x, y and z axes), got {}",
                        repr(d)
                    )));
                }
                for (i, r) in rows.iter().enumerate() {
                    o.directions[i] = three(r, "each row of directions")?;
                }
            }
            volume = volume.with_orientation(o).or_py()?;
        }
        Ok(PyVolume {
            inner: Arc::new(volume),
            array: Some(a.unbind()),
            sample: false,
            copied,
        })
    }

    /// The name (the file's stem, "array", or the one given).
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Voxels along (x, y, z), as `voxray info` gives them (`shape` reversed).
    #[getter]
    fn dims(&self) -> (usize, usize, usize) {
        let [x, y, z] = self.inner.dims;
        (x, y, z)
    }

    /// The numpy shape of `data`: (z, y, x).
    #[getter]
    fn shape(&self) -> (usize, usize, usize) {
        let [x, y, z] = self.inner.dims;
        (z, y, x)
    }

    /// Distance between voxel centres along (x, y, z), in the file's units.
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let [x, y, z] = self.inner.spacing;
        (x, y, z)
    }

    /// Where voxel (0, 0, 0) sits in patient space (LPS), or None.
    #[getter]
    fn origin(&self) -> Option<(f64, f64, f64)> {
        self.inner.orientation.map(|o| {
            let [x, y, z] = o.origin;
            (x, y, z)
        })
    }

    /// The unit vectors of the x, y and z index axes in LPS (one per row), or None.
    #[getter]
    fn directions(&self) -> Option<[[f64; 3]; 3]> {
        self.inner.orientation.map(|o| o.directions)
    }

    /// The smallest and largest finite voxel value.
    #[getter]
    fn value_range(&self, py: Python<'_>) -> (f64, f64) {
        let v = self.inner.clone();
        py.detach(move || v.value_range())
    }

    /// Otsu's threshold: where the default isovalue and windows start.
    #[getter]
    fn threshold(&self, py: Python<'_>) -> f64 {
        let v = self.inner.clone();
        py.detach(move || v.threshold())
    }

    /// The numpy dtype of the voxels.
    #[getter]
    fn dtype<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("numpy")?
            .call_method1("dtype", (numpy_name(self.inner.scalar_type()),))
    }

    /// Whether this is the bundled sample (renders start from its gallery preset).
    #[getter]
    fn is_sample(&self) -> bool {
        self.sample
    }

    /// Bytes the voxels take.
    #[getter]
    fn nbytes(&self) -> usize {
        self.inner.voxel_count() * self.inner.scalar_type().size()
    }

    /// Whether the constructor copied the array it was given (Fortran
    /// order, strides, byte order, alignment); False for files.
    #[getter]
    fn copied(&self) -> bool {
        self.copied
    }

    /// What the reader had to say beside the voxels, as (key, value) pairs.
    #[getter]
    fn notes(&self) -> Vec<(String, String)> {
        self.inner.notes.clone()
    }

    /// The voxels as a numpy array indexed (z, y, x), not a copy: the array
    /// the volume was made from, or a read-only view of the voxels read from
    /// a file.
    #[getter]
    fn data<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let py = slf.py();
        let this = slf.borrow();
        if let Some(a) = &this.array {
            return Ok(a.bind(py).clone());
        }
        let [x, y, z] = this.inner.dims;
        let arr = with_voxels!(&this.inner.data, v => {
            let view = ArrayView3::from_shape((z, y, x), &v[..])
                .map_err(|e| value_error(e.to_string()))?;
            // SAFETY: the voxels belong to `inner`, which `slf` (the base
            // object of the array) keeps alive and never reallocates:
            // `refresh` replaces `inner` only for volumes made from arrays,
            // which never come here.
            unsafe { PyArray3::borrow_from_array(&view, slf.clone().into_any()) }.into_any()
        });
        arr.getattr("flags")?.setattr("writeable", false)?;
        Ok(arr)
    }

    /// After changing the numpy array in place: forget the statistics
    /// (value range, threshold) made from the old values. (A `Renderer` on
    /// the GPU keeps the copy it uploaded: make a new one.)
    fn refresh(&mut self) -> PyResult<()> {
        if self.array.is_none() {
            return Ok(());
        }
        let v = &self.inner;
        let mut fresh = Volume::new(v.name.clone(), v.dims, v.spacing, v.data.clone()).or_py()?;
        fresh.orientation = v.orientation;
        fresh.notes = v.notes.clone();
        self.inner = Arc::new(fresh);
        Ok(())
    }

    #[pyo3(signature = (dtype=None, copy=None))]
    fn __array__<'py>(
        slf: &Bound<'py, Self>,
        dtype: Option<&Bound<'py, PyAny>>,
        copy: Option<bool>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let data = Self::data(slf)?;
        let np = slf.py().import("numpy")?;
        let kw = PyDict::new(slf.py());
        kw.set_item("dtype", dtype)?;
        kw.set_item("copy", copy)?;
        np.call_method("array", (data,), Some(&kw))
    }

    fn __repr__(&self) -> String {
        let v = &self.inner;
        let [x, y, z] = v.dims;
        let [sx, sy, sz] = v.spacing;
        format!(
            "<voxray.Volume '{}': {x}×{y}×{z} {}, spacing ({sx}, {sy}, {sz}){}>",
            v.name,
            numpy_name(v.scalar_type()),
            if v.orientation.is_some() {
                ", oriented"
            } else {
                ""
            }
        )
    }

    /// A 256×256 picture for notebooks: the sample's preset, a MIP of others.
    fn _repr_png_<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let py = slf.py();
        let options = PyDict::new(py);
        options.set_item("size", (256, 256))?;
        options.set_item("backend", "cpu")?;
        if !slf.borrow().sample {
            options.set_item("mode", "mip")?;
        }
        let image = crate::render::render(py, slf.borrow(), &options, None)?;
        crate::render::encode_png(py, &image, "fast").map(|b| b.into_any())
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        // Pickled as the constructor's arguments (the voxels as an array).
        let py = slf.py();
        let this = slf.borrow();
        let data = Self::data(slf)?.call_method0("copy")?;
        let o = this.inner.orientation;
        let args = (
            data,
            this.spacing(),
            o.map(|o| o.origin),
            o.map(|o| o.directions),
            this.inner.name.clone(),
        );
        PyTuple::new(
            py,
            [
                py.get_type::<PyVolume>().into_any(),
                args.into_pyobject(py)?.into_any(),
            ],
        )
    }
}

/// open(path, *, series=None, level=None, channel=None, time=None, dims=None,
///      type=None, spacing=None, endian="little", offset=0) -> Volume
///
/// Reads a volume in any format `voxray render` reads, with its reader
/// options under the command line's names.
#[pyfunction]
#[pyo3(signature = (path, *, series=None, level=None, channel=None, time=None, dims=None, r#type=None, spacing=None, endian=None, offset=None))]
#[allow(clippy::too_many_arguments)]
pub fn open(
    py: Python<'_>,
    path: PathBuf,
    series: Option<String>,
    level: Option<usize>,
    channel: Option<usize>,
    time: Option<usize>,
    dims: Option<&Bound<'_, PyAny>>,
    r#type: Option<&Bound<'_, PyAny>>,
    spacing: Option<&Bound<'_, PyAny>>,
    endian: Option<String>,
    offset: Option<u64>,
) -> PyResult<PyVolume> {
    let text_list = |v: Option<&Bound<'_, PyAny>>| -> PyResult<Option<String>> {
        let Some(v) = v else { return Ok(None) };
        if let Ok(s) = v.extract::<String>() {
            return Ok(Some(s));
        }
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        let parts: Vec<String> = items
            .iter()
            .map(|x| x.str().map(|s| s.to_string()))
            .collect::<PyResult<_>>()?;
        Ok(Some(parts.join(",")))
    };
    let scalar_type = match r#type {
        None => None,
        Some(t) => Some(match t.extract::<String>() {
            Ok(s) => s,
            // A numpy dtype or type (np.uint16): its name.
            Err(_) => py
                .import("numpy")?
                .call_method1("dtype", (t,))?
                .getattr("name")?
                .extract()?,
        }),
    };
    let big_endian = match endian.as_deref() {
        None | Some("little") => false,
        Some("big") => true,
        Some(e) => {
            return Err(value_error(format!(
                "--endian must be one of little, big, got '{e}'"
            )))
        }
    };
    let flags = ReaderFlags {
        dims: text_list(dims)?,
        scalar_type,
        spacing: text_list(spacing)?,
        big_endian,
        offset: offset.unwrap_or(0),
        series,
        level,
        channel,
        time,
    };
    let options = flags.read_options(&path).or_py()?;
    let volume = py
        .detach(|| voxray::formats::load_with(&path, &options, &|_, _| {}))
        .or_py()?;
    Ok(PyVolume::from_volume(volume, false))
}

/// sample() -> Volume
///
/// The bundled sample volume (a CT of a lobster, 301×324×56 uint8). Renders
/// of it start from its gallery preset, as `voxray render --sample` does.
#[pyfunction]
pub fn sample() -> PyVolume {
    PyVolume::from_volume(voxray::sample::lobster(), true)
}

/// _can_read(path) -> bool: whether voxray knows the format of `path` (by
/// its content, then its extension) without reader flags: what the napari
/// reader asks before it claims a path.
#[pyfunction]
pub fn _can_read(path: PathBuf) -> bool {
    matches!(voxray::formats::detect(&path), Ok(f) if f != voxray::formats::Format::Raw)
}
