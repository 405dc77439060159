//! `voxray.TransferFunction`: colour and opacity over the window.

use numpy::PyArray1;
use pyo3::exceptions::PyImportError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyType};
use voxray::tf::{self, ColorPoint, OpacityPoint};
use voxray::TransferFunction;

use crate::errors::{type_error, value_error, OrPy};
use crate::volume::repr;

/// A transfer function: colour points (x, r, g, b) and opacity points
/// (x, alpha, midpoint, sharpness), x in [0, 1] over the render's window
/// (as ParaView rescales its points onto the data range). Opacity is per
/// unit step. Made from a preset, a ParaView colour-map JSON, points, or a
/// matplotlib colormap.
#[pyclass(name = "TransferFunction", module = "voxray", frozen, eq)]
#[derive(PartialEq)]
pub struct PyTransferFunction {
    pub inner: TransferFunction,
}

fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A transfer function from what `tf=` takes: a preset name, a ParaView
/// JSON file (`file.json` or `file.json:PresetName`), a matplotlib colormap
/// name (when matplotlib is installed), a `TransferFunction`, or a ParaView
/// preset as a dict.
pub fn tf_of(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<TransferFunction> {
    if let Ok(t) = v.cast::<PyTransferFunction>() {
        return Ok(t.get().inner.clone());
    }
    if let Ok(s) = v.extract::<String>() {
        return match TransferFunction::resolve(&s) {
            Ok(t) => Ok(t),
            Err(e @ voxray::Error::Invalid(_)) => match matplotlib_tf(py, &s, None) {
                Ok(Some(t)) => Ok(t),
                _ => Err(crate::errors::to_py(e)),
            },
            Err(e) => Err(crate::errors::to_py(e)),
        };
    }
    if v.is_instance_of::<PyDict>() || v.is_instance_of::<PyList>() {
        return from_json_value(py, v, None);
    }
    if let Ok(p) = v.extract::<std::path::PathBuf>() {
        return TransferFunction::load_paraview(&p, None).or_py();
    }
    Err(type_error(format!(
        "--tf must be a preset name, a ParaView JSON file, a voxray.TransferFunction or a ParaView preset dict, got {}",
        repr(v)
    )))
}

fn from_json_value(
    py: Python<'_>,
    v: &Bound<'_, PyAny>,
    name: Option<&str>,
) -> PyResult<TransferFunction> {
    let text: String = py.import("json")?.call_method1("dumps", (v,))?.extract()?;
    TransferFunction::parse_paraview(&text, name)
        .map_err(|m| value_error(format!("not a ParaView colour map: {m}")))
}

/// The matplotlib colormap `name` sampled at `n` points with a linear
/// opacity ramp; None when matplotlib is not installed or has no such map.
fn matplotlib_tf(
    py: Python<'_>,
    name: &str,
    n: Option<usize>,
) -> PyResult<Option<TransferFunction>> {
    let Ok(mpl) = py.import("matplotlib") else {
        return Ok(None);
    };
    let maps = mpl.getattr("colormaps")?;
    if !maps.contains(name)? {
        return Ok(None);
    }
    let cmap = maps.get_item(name)?;
    cmap_tf(py, &cmap, name, n).map(Some)
}

fn cmap_tf(
    py: Python<'_>,
    cmap: &Bound<'_, PyAny>,
    name: &str,
    n: Option<usize>,
) -> PyResult<TransferFunction> {
    let n = n.unwrap_or(32).clamp(2, 256);
    let xs: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
    let rgba: Vec<Vec<f64>> = cmap
        .call1((PyArray1::from_vec(py, xs.clone()),))?
        .call_method0("tolist")?
        .extract()?;
    let colors = xs
        .iter()
        .zip(&rgba)
        .map(|(&x, c)| ColorPoint {
            x: x as f32,
            rgb: [c[0] as f32, c[1] as f32, c[2] as f32],
        })
        .collect();
    Ok(TransferFunction {
        name: name.to_string(),
        colors,
        opacity: vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(1.0, 1.0)],
    })
}

fn unknown_preset(name: &str) -> PyErr {
    value_error(format!(
        "unknown transfer function preset '{name}' ({})",
        tf::preset_names().join(", ")
    ))
}

#[pymethods]
impl PyTransferFunction {
    /// TransferFunction(spec): what `tf=` takes (a preset name, a ParaView
    /// JSON file, a matplotlib colormap name, a ParaView preset dict).
    #[new]
    fn new(py: Python<'_>, spec: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(PyTransferFunction {
            inner: tf_of(py, spec)?,
        })
    }

    /// A built-in preset (`presets()` lists them).
    #[classmethod]
    fn preset(_cls: &Bound<'_, PyType>, name: &str) -> PyResult<Self> {
        tf::preset(name)
            .map(|inner| PyTransferFunction { inner })
            .ok_or_else(|| unknown_preset(name))
    }

    /// The built-in presets' names, as `voxray tf list` shows them.
    #[staticmethod]
    fn presets() -> Vec<&'static str> {
        tf::preset_names()
    }

    /// A preset's one-line description.
    #[staticmethod]
    fn describe(name: &str) -> PyResult<&'static str> {
        tf::preset_description(name).ok_or_else(|| unknown_preset(name))
    }

    /// From ParaView colour-map JSON: a file path, or the parsed JSON (a
    /// preset dict or a list of them); `name` picks a preset in a list.
    /// Positions are rescaled from the file's own range onto [0, 1].
    #[classmethod]
    #[pyo3(signature = (source, name=None))]
    fn from_paraview(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        source: &Bound<'_, PyAny>,
        name: Option<&str>,
    ) -> PyResult<Self> {
        let inner = if source.is_instance_of::<PyDict>() || source.is_instance_of::<PyList>() {
            from_json_value(py, source, name)?
        } else if let Ok(p) = source.extract::<std::path::PathBuf>() {
            TransferFunction::load_paraview(&p, name).or_py()?
        } else {
            return Err(type_error(format!(
                "from_paraview takes a path or a ParaView preset (dict or list), got {}",
                repr(source)
            )));
        };
        Ok(PyTransferFunction { inner })
    }

    /// The ParaView colour-map preset (a dict, as in a ParaView JSON file's
    /// list) with positions in data units over `window`; written to `path`
    /// (as a list of one preset, as ParaView writes them) when given.
    #[pyo3(signature = (path=None, window=(0.0, 1.0)))]
    fn to_paraview<'py>(
        &self,
        py: Python<'py>,
        path: Option<std::path::PathBuf>,
        window: (f64, f64),
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Some(p) = &path {
            self.inner.save_paraview(p, window).or_py()?;
        }
        let list = json_loads(py, &self.inner.to_paraview_json(window))?;
        list.get_item(0)
    }

    /// From points: `colors` as (x, r, g, b), `opacity` as (x, alpha) or
    /// (x, alpha, midpoint, sharpness); x in [0, 1] over the window, or in
    /// data units over `window` when it is given.
    #[classmethod]
    #[pyo3(signature = (colors, opacity, window=None, name="custom"))]
    fn from_points(
        _cls: &Bound<'_, PyType>,
        colors: Vec<Vec<f32>>,
        opacity: Vec<Vec<f32>>,
        window: Option<(f32, f32)>,
        name: &str,
    ) -> PyResult<Self> {
        let (lo, hi) = window.unwrap_or((0.0, 1.0));
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(value_error(format!(
                "window must be MIN:MAX with MIN < MAX, got {lo}:{hi}"
            )));
        }
        let n = |x: f32| (x - lo) / (hi - lo);
        let mut cs = Vec::new();
        for c in &colors {
            let [x, r, g, b] = c[..] else {
                return Err(value_error(format!(
                    "a colour point is (x, r, g, b), got {c:?}"
                )));
            };
            cs.push(ColorPoint {
                x: n(x),
                rgb: [r, g, b],
            });
        }
        let mut os = Vec::new();
        for o in &opacity {
            let p = match o[..] {
                [x, a] => OpacityPoint::new(n(x), a),
                [x, a, m, s] => OpacityPoint {
                    x: n(x),
                    alpha: a,
                    midpoint: m.clamp(0.0, 1.0),
                    sharpness: s.clamp(0.0, 1.0),
                },
                _ => {
                    return Err(value_error(format!(
                    "an opacity point is (x, alpha) or (x, alpha, midpoint, sharpness), got {o:?}"
                )))
                }
            };
            os.push(p);
        }
        if cs.is_empty() || os.is_empty() {
            return Err(value_error(
                "a transfer function needs at least one colour point and one opacity point",
            ));
        }
        let all = cs
            .iter()
            .flat_map(|c| [c.x, c.rgb[0], c.rgb[1], c.rgb[2]])
            .chain(os.iter().flat_map(|o| [o.x, o.alpha]));
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err(value_error("transfer-function points must be finite"));
        }
        let mut inner = TransferFunction {
            name: name.to_string(),
            colors: cs,
            opacity: os,
        };
        inner.sort();
        Ok(PyTransferFunction { inner })
    }

    /// From a matplotlib colormap (a name or a Colormap), sampled at `n`
    /// points, with a linear opacity ramp. Needs matplotlib.
    #[classmethod]
    #[pyo3(signature = (cmap, n=32))]
    fn from_matplotlib(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        cmap: &Bound<'_, PyAny>,
        n: usize,
    ) -> PyResult<Self> {
        let mpl = py.import("matplotlib").map_err(|_| {
            PyImportError::new_err(
                "TransferFunction.from_matplotlib needs matplotlib (pip install matplotlib)",
            )
        })?;
        let inner = if cmap.is_instance_of::<PyString>() {
            let name: String = cmap.extract()?;
            let maps = mpl.getattr("colormaps")?;
            if !maps.contains(&name)? {
                return Err(value_error(format!("matplotlib has no colormap '{name}'")));
            }
            cmap_tf(py, &maps.get_item(&name)?, &name, Some(n))?
        } else {
            let name: String = cmap
                .getattr("name")
                .and_then(|n| n.extract())
                .unwrap_or_else(|_| "matplotlib".into());
            cmap_tf(py, cmap, &name, Some(n))?
        };
        Ok(PyTransferFunction { inner })
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// The colour points, (x, r, g, b), sorted by x.
    #[getter]
    fn colors(&self) -> Vec<(f32, f32, f32, f32)> {
        self.inner
            .colors
            .iter()
            .map(|c| (c.x, c.rgb[0], c.rgb[1], c.rgb[2]))
            .collect()
    }

    /// The opacity points, (x, alpha, midpoint, sharpness), sorted by x.
    #[getter]
    fn opacity(&self) -> Vec<(f32, f32, f32, f32)> {
        self.inner
            .opacity
            .iter()
            .map(|o| (o.x, o.alpha, o.midpoint, o.sharpness))
            .collect()
    }

    /// The 256-entry RGBA table the renderers interpolate (float32, 256×4),
    /// before the alpha exponent and opacity correction.
    fn table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f32> = self.inner.bake().into_iter().flatten().collect();
        PyArray1::from_vec(py, flat).call_method1("reshape", ((256, 4),))
    }

    /// The picture `voxray tf show` draws, for notebooks.
    fn _repr_png_<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (512usize, 160usize);
        let rgb = self.inner.draw(w as u32, h as u32);
        let a = PyArray1::from_vec(py, rgb).call_method1("reshape", ((h, w, 3),))?;
        crate::render::encode_png(py, &a, "default").map(|b| b.into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "<voxray.TransferFunction '{}': {} colour points, {} opacity points>",
            self.inner.name,
            self.inner.colors.len(),
            self.inner.opacity.len()
        )
    }
}
