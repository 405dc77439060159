//! `voxray.study` and `voxray.gallery`: `voxray study` and `voxray gallery`
//! from Python, their results as Python objects.

use std::path::PathBuf;
use std::sync::Arc;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use voxray::Backend;
use voxray_study::{gallery as g, Config};

use crate::errors::{type_error, value_error, OrPy};
use crate::volume::PyVolume;

fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// An option's value, or a `TypeError` that names the option (and not
/// pyo3's "cannot be converted").
fn arg<'py, T>(v: &Bound<'py, PyAny>, name: &str, what: &str) -> PyResult<T>
where
    T: for<'a> FromPyObject<'a, 'py>,
{
    v.extract::<T>().map_err(|_| {
        let text = format!("{name} must be {what}, got {}", crate::volume::repr(v));
        // A number out of range (a negative size) is a bad value, not a bad type.
        if v.is_instance_of::<pyo3::types::PyInt>() && !v.is_instance_of::<pyo3::types::PyBool>() {
            value_error(text)
        } else {
            type_error(text)
        }
    })
}

/// _voxray.study(volume, out, options): `voxray study`'s work. Options:
/// quick, steps, native, frames, gpu (False: the CPU only), preset, and the
/// render options (mode, tf, window, ...; size follows native).
#[pyfunction]
pub fn study<'py>(
    py: Python<'py>,
    volume: PyRef<'py, PyVolume>,
    out: PathBuf,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyAny>> {
    let take = |k: &str| -> PyResult<Option<Bound<'py, PyAny>>> {
        let v = options.get_item(k)?;
        options.del_item(k).ok();
        Ok(v.filter(|v| !v.is_none()))
    };
    let quick = take("quick")?
        .map(|v| arg::<bool>(&v, "quick", "True or False"))
        .transpose()?
        .unwrap_or(false);
    let steps = take("steps")?
        .map(|v| arg::<Vec<f32>>(&v, "steps", "a list of step sizes"))
        .transpose()?;
    let native = take("native")?
        .map(|v| arg::<u32>(&v, "native", "a whole number of pixels"))
        .transpose()?;
    let frames = take("frames")?
        .map(|v| arg::<usize>(&v, "frames", "a whole number"))
        .transpose()?;
    let use_gpu = take("gpu")?
        .map(|v| arg::<bool>(&v, "gpu", "True or False"))
        .transpose()?
        .unwrap_or(true);
    let preset = take("preset")?
        .map(|v| arg::<String>(&v, "preset", "a preset's name"))
        .transpose()?;
    let p = crate::options::parse(
        py,
        options,
        Backend::Auto,
        &|k| !matches!(k, "size" | "camera" | "dtype"),
        "study",
    )?;
    let o = &p.options;
    let (mut base, mut view) = o.settings_over(None);
    view.validate().or_py()?;
    if out.is_file() {
        return Err(value_error(format!(
            "{}: --out must be a folder, and this is a file",
            out.display()
        )));
    }
    let v = volume.inner.clone();
    // A gallery preset gives the look when none is asked for, as `voxray study` does.
    let name = match &preset {
        Some(p) => Some(p.clone()),
        None if !o.given.has("tf") => Some(v.name.clone()),
        None => None,
    };
    let mut camera = None;
    let mut detail = None;
    if let Some(name) = name {
        let found = g::preset_for(&name).and_then(|p| {
            p.renders
                .into_iter()
                .find(|x| x.mode().ok() == Some(base.mode))
        });
        match found {
            Some(r) => {
                let (s, pv) = r.settings(&name).or_py()?;
                camera = Some(r.camera(&v).or_py()?);
                detail = Some(r.clone());
                base = voxray::RenderSettings {
                    step: base.step,
                    interpolation: base.interpolation,
                    ..s
                };
                view = pv;
            }
            None if preset.is_some() => {
                return Err(value_error(format!(
                    "no gallery preset '{name}' in {} mode",
                    base.mode.name()
                )))
            }
            None => {}
        }
    }
    let native = native.unwrap_or_else(|| Config::native_for(&v));
    let mut config = if quick {
        Config::quick(base, view, native)
    } else {
        Config::full(base, view, native)
    };
    if let Some(s) = steps {
        config.steps = s;
    }
    if let Some(f) = frames {
        config.frames = f;
    }
    config.detail = detail.and_then(|p| p.detail_rect(native));
    config.camera = camera;
    config.gpu = use_gpu && o.backend != Backend::Cpu;
    config.validate().or_py()?;
    let gpu = if config.gpu {
        match voxray::GpuContext::new() {
            Ok(c) => Some(Arc::new(c)),
            Err(e) if o.backend == Backend::Gpu => return Err(crate::errors::gpu(e)),
            Err(_) => None,
        }
    } else {
        None
    };
    std::fs::create_dir_all(&out)
        .map_err(|e| voxray::Error::io(&out, e))
        .or_py()?;
    let credit = (v.name == "lobster").then_some(voxray::sample::LOBSTER_CREDIT);
    let narrative = py
        .detach(|| -> voxray::Result<Vec<String>> {
            let study = voxray_study::run(&v, &config, gpu.as_ref(), &out, &|_, _, _| {})?;
            voxray_study::report::write(&study, &out, credit)
        })
        .or_py()?;
    let results_path = out.join("results.json");
    let text = std::fs::read_to_string(&results_path)
        .map_err(|e| voxray::Error::io(&results_path, e))
        .or_py()?;
    let results = json_loads(py, &text)?;
    let d = match results.cast::<PyDict>() {
        Ok(d) => d.clone(),
        Err(_) => {
            let d = PyDict::new(py);
            d.set_item("results", results)?;
            d
        }
    };
    d.set_item("report", out.join("report.html"))?;
    d.set_item("narrative", narrative)?;
    Ok(d.into_any())
}

/// _voxray.gallery(volumes, out, options): `voxray gallery`'s work.
/// `volumes` are paths or Volumes; options: sample (add the lobster),
/// presets (a JSON file in gallery.json's format), presets_only, size.
#[pyfunction]
pub fn gallery<'py>(
    py: Python<'py>,
    volumes: &Bound<'py, PyList>,
    out: PathBuf,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut sample = false;
    let mut presets_file: Option<PathBuf> = None;
    let mut presets_only = false;
    let mut size = 512u32;
    for (k, v) in options.iter() {
        let k: String = k.extract()?;
        match k.as_str() {
            "sample" => sample = arg(&v, "sample", "True or False")?,
            "presets" => presets_file = arg(&v, "presets", "a path")?,
            "presets_only" => presets_only = arg(&v, "presets_only", "True or False")?,
            "size" => size = arg(&v, "size", "a whole number of pixels")?,
            _ => {
                return Err(type_error(format!(
                    "gallery() got an unexpected keyword argument '{k}'"
                )))
            }
        }
    }
    if !(16..=4096).contains(&size) {
        return Err(value_error(format!(
            "--size must be between 16 and 4096, got {size}"
        )));
    }
    let presets = match &presets_file {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| voxray::Error::io(p, e))
                .or_py()?;
            g::parse_presets(&text)
                .map_err(|e| voxray::Error::file(p, e))
                .or_py()?
        }
        None => g::presets(),
    };
    // Volumes with stored presets first, in the presets' order; then the rest by name.
    let mut list: Vec<(String, Arc<voxray::Volume>)> = Vec::new();
    for item in volumes.iter() {
        if let Ok(v) = item.cast::<PyVolume>() {
            let v = v.borrow();
            list.push((v.inner.name.clone(), v.inner.clone()));
        } else {
            let p: PathBuf = item
                .extract()
                .map_err(|_| type_error("gallery() takes paths or voxray.Volume objects"))?;
            let v = py.detach(|| voxray::formats::load(&p)).or_py()?;
            let input = p
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            list.push((input, Arc::new(v)));
        }
    }
    let order: Vec<String> = presets.iter().map(|p| p.volume.clone()).collect();
    list.sort_by_key(|(_, v)| {
        (
            order
                .iter()
                .position(|o| *o == v.name)
                .unwrap_or(usize::MAX),
            v.name.clone(),
        )
    });
    if presets_only {
        list.retain(|(_, v)| order.contains(&v.name));
    }
    std::fs::create_dir_all(&out)
        .map_err(|e| voxray::Error::io(&out, e))
        .or_py()?;
    let shots = py
        .detach(|| -> voxray::Result<Vec<g::Shot>> {
            let mut shots = Vec::new();
            if sample {
                let v = voxray::sample::lobster();
                shots.extend(g::render_volume(&v, "--sample", &presets, &out, size)?);
            }
            for (input, v) in &list {
                shots.extend(g::render_volume(v, input, &presets, &out, size)?);
            }
            Ok(shots)
        })
        .or_py()?;
    let mut credits = voxray::shared_data_dir()
        .as_deref()
        .map(g::credits)
        .unwrap_or_default();
    credits
        .entry("lobster".into())
        .or_insert_with(|| voxray::sample::LOBSTER_CREDIT.into());
    let index = out.join("index.html");
    std::fs::write(&index, g::sheet(&shots, &credits))
        .map_err(|e| voxray::Error::io(&index, e))
        .or_py()?;
    let text = serde_json::to_string_pretty(&shots).map_err(|e| value_error(e.to_string()))?;
    let json_path = out.join("gallery.json");
    std::fs::write(&json_path, format!("{text}\n"))
        .map_err(|e| voxray::Error::io(&json_path, e))
        .or_py()?;
    let d = PyDict::new(py);
    d.set_item("index", index)?;
    d.set_item("shots", json_loads(py, &text)?)?;
    Ok(d.into_any())
}
