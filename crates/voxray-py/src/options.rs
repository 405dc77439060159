//! Python arguments onto `voxray::options::RenderOptions`, the command
//! line's own mapping: every option under its command-line name (`interp`,
//! `clip_range`, `iso_color`, …), given either as the command line writes it
//! (`window="0:100"`, `size="640x480"`, `background="1,1,1"`,
//! `opacity_correction="off"`) or as Python values (`window=(0, 100)`,
//! `size=(640, 480)`, `background=(1, 1, 1)`, `opacity_correction=False`).
//! Errors are the command line's. Nothing is validated here that core
//! validates (`RenderSettings::resolve_frame`, `View::validate`).

use pyo3::prelude::*;
use pyo3::types::PyDict;
use voxray::options::{self as opt, Given, RenderOptions};
use voxray::{Backend, Camera, Mode};

use crate::errors::{type_error, value_error, OrPy};
use crate::volume::repr;

/// The image's element type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutType {
    U8,
    F32,
}

/// What a render call was given: the options, a camera in place of the
/// orbit view, and the output type.
pub struct Parsed {
    pub options: RenderOptions,
    pub camera: Option<Camera>,
    pub out: OutType,
}

/// Options that take the place of `camera=` (the orbit view's).
const VIEW_OPTIONS: [&str; 6] = ["azimuth", "elevation", "zoom", "view", "projection", "fov"];

fn number(v: &Bound<'_, PyAny>, id: &str) -> PyResult<f32> {
    if let Ok(s) = v.extract::<String>() {
        // As the command line takes it.
        return s
            .trim()
            .parse::<f32>()
            .map_err(|_| value_error(format!("{} must be a number, got '{s}'", opt::flag(id))));
    }
    v.extract::<f64>().map(|x| x as f32).map_err(|_| {
        type_error(format!(
            "{} must be a number, got {}",
            opt::flag(id),
            repr(v)
        ))
    })
}

fn text(v: &Bound<'_, PyAny>, id: &str) -> PyResult<String> {
    v.extract::<String>().map_err(|_| {
        type_error(format!(
            "{} must be a string, got {}",
            opt::flag(id),
            repr(v)
        ))
    })
}

fn numbers(v: &Bound<'_, PyAny>, id: &str, n: usize) -> PyResult<Vec<f64>> {
    let bad = || {
        type_error(format!(
            "{} must be {n} numbers (or text as the command line takes it), got {}",
            opt::flag(id),
            repr(v)
        ))
    };
    let items: Vec<f64> = v.extract().map_err(|_| bad())?;
    if items.len() != n {
        return Err(value_error(format!(
            "{} needs {n} numbers, got {}",
            opt::flag(id),
            repr(v)
        )));
    }
    Ok(items)
}

pub(crate) fn range(v: &Bound<'_, PyAny>, id: &str) -> PyResult<(f32, f32)> {
    let what = opt::flag(id);
    if let Ok(s) = v.extract::<String>() {
        return opt::parse_range(&s, &what).or_py();
    }
    let n = numbers(v, id, 2)?;
    opt::check_range(
        (n[0] as f32, n[1] as f32),
        &what,
        &format!("{}:{}", n[0], n[1]),
    )
    .or_py()
}

/// One plane ("NX,NY,NZ,D" or four numbers) or a list of them.
fn clip_planes(v: &Bound<'_, PyAny>) -> PyResult<Vec<[f32; 4]>> {
    let one = |p: &Bound<'_, PyAny>| -> PyResult<[f32; 4]> {
        if let Ok(s) = p.extract::<String>() {
            return opt::parse_clip_plane(&s).or_py();
        }
        let n = numbers(p, "clip_plane", 4)?;
        let q = [n[0] as f32, n[1] as f32, n[2] as f32, n[3] as f32];
        opt::check_clip_plane(q, &format!("{},{},{},{}", n[0], n[1], n[2], n[3])).or_py()
    };
    if v.extract::<String>().is_ok() || v.extract::<Vec<f64>>().is_ok() {
        return Ok(vec![one(v)?]);
    }
    let items: Vec<Bound<'_, PyAny>> = v.extract().map_err(|_| {
        type_error(format!(
            "--clip-plane must be (nx, ny, nz, d), \"NX,NY,NZ,D\" or a list of them, got {}",
            repr(v)
        ))
    })?;
    items.iter().map(one).collect()
}

/// "X0:X1,Y0:Y1,Z0:Z1" or ((x0, x1), (y0, y1), (z0, z1)), voxel indices.
fn crop(v: &Bound<'_, PyAny>) -> PyResult<[[f32; 2]; 3]> {
    if let Ok(s) = v.extract::<String>() {
        return opt::parse_crop(&s).or_py();
    }
    let bad = || {
        type_error(format!(
            "--crop must be ((x0, x1), (y0, y1), (z0, z1)) or \"X0:X1,Y0:Y1,Z0:Z1\", got {}",
            repr(v)
        ))
    };
    let r: Vec<Vec<f64>> = v.extract().map_err(|_| bad())?;
    if r.len() != 3 || r.iter().any(|a| a.len() != 2) {
        return Err(bad());
    }
    let c = [0, 1, 2].map(|a| [r[a][0] as f32, r[a][1] as f32]);
    let text = format!("{}:{},{}:{},{}:{}", r[0][0], r[0][1], r[1][0], r[1][1], r[2][0], r[2][1]);
    opt::check_crop(c, &text).or_py()
}

fn color(v: &Bound<'_, PyAny>, id: &str) -> PyResult<[f32; 3]> {
    let what = opt::flag(id);
    if let Ok(s) = v.extract::<String>() {
        return opt::parse_color(&s, &what).or_py();
    }
    let n = numbers(v, id, 3)?;
    opt::check_color(
        [n[0] as f32, n[1] as f32, n[2] as f32],
        &what,
        &format!("{},{},{}", n[0], n[1], n[2]),
    )
    .or_py()
}

fn size(v: &Bound<'_, PyAny>) -> PyResult<(u32, u32)> {
    if let Ok(s) = v.extract::<String>() {
        return opt::parse_size(&s).or_py();
    }
    let wh: Vec<i64> = v.extract().map_err(|_| {
        type_error(format!(
            "--size must be (width, height) or 'WxH', got {}",
            repr(v)
        ))
    })?;
    if wh.len() != 2 {
        return Err(value_error(format!(
            "--size must be (width, height) or 'WxH', got {}",
            repr(v)
        )));
    }
    opt::check_size((wh[0], wh[1]), &format!("{}x{}", wh[0], wh[1])).or_py()
}

fn whole(v: &Bound<'_, PyAny>, id: &str) -> PyResult<i128> {
    if let Ok(s) = v.extract::<String>() {
        return s.trim().parse::<i128>().map_err(|_| {
            value_error(format!(
                "{} must be a whole number, got '{s}'",
                opt::flag(id)
            ))
        });
    }
    if v.is_instance_of::<pyo3::types::PyBool>() {
        return Err(type_error(format!(
            "{} must be a whole number, got {}",
            opt::flag(id),
            repr(v)
        )));
    }
    v.extract::<i128>().map_err(|_| {
        type_error(format!(
            "{} must be a whole number, got {}",
            opt::flag(id),
            repr(v)
        ))
    })
}

fn switch(v: &Bound<'_, PyAny>, id: &str) -> PyResult<bool> {
    if let Ok(s) = v.extract::<String>() {
        return opt::parse_on_off(&s, &opt::flag(id)).or_py();
    }
    v.extract::<bool>().map_err(|_| {
        type_error(format!(
            "{} must be True or False (or 'on' or 'off'), got {}",
            opt::flag(id),
            repr(v)
        ))
    })
}

/// The output type from `dtype=`: "uint8" (the default) or "float32", as a
/// name or a numpy type.
fn out_type(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<OutType> {
    let name: String = match v.extract::<String>() {
        Ok(s) => s,
        Err(_) => py
            .import("numpy")?
            .call_method1("dtype", (v,))
            .and_then(|d| d.getattr("name"))
            .and_then(|n| n.extract())
            .map_err(|_| {
                type_error(format!(
                    "dtype must be \"uint8\" or \"float32\", got {}",
                    repr(v)
                ))
            })?,
    };
    match name.as_str() {
        "uint8" | "u8" => Ok(OutType::U8),
        "float32" | "f32" | "float" => Ok(OutType::F32),
        _ => Err(value_error(format!(
            "dtype must be \"uint8\" or \"float32\" (the command line's .npy), got '{name}'"
        ))),
    }
}

/// The options in `d` (name → value, the values not None), over the
/// command line's defaults with `backend` as the default backend.
/// `allowed` limits the names (a `Renderer` takes its backend and threads
/// when it is made).
pub fn parse(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    backend: Backend,
    allowed: &dyn Fn(&str) -> bool,
    caller: &str,
) -> PyResult<Parsed> {
    let mut o = RenderOptions {
        backend,
        ..RenderOptions::default()
    };
    let mut given = Given::default();
    let mut camera = None;
    let mut out = OutType::U8;
    let mut interp_name = None;
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        if v.is_none() {
            continue;
        }
        if !allowed(&key) {
            return Err(type_error(format!(
                "{caller}() got an unexpected keyword argument '{key}'"
            )));
        }
        let id = match key.as_str() {
            "interpolation" => "interp",
            k => k,
        };
        match id {
            "mode" => o.mode = opt::parse_mode(&text(&v, id)?).or_py()?,
            "interp" => {
                if interp_name.replace(key.clone()).is_some() {
                    return Err(type_error(
                        "give interp (the command line's name) or interpolation, not both",
                    ));
                }
                o.interp = opt::parse_interp(&text(&v, id)?).or_py()?
            }
            "step" => o.step = number(&v, id)?,
            "window" => o.window = Some(range(&v, id)?),
            "clip_range" => o.clip_range = Some(range(&v, id)?),
            "clip_plane" => o.clip_planes = clip_planes(&v)?,
            "crop" => o.crop = Some(crop(&v)?),
            "tf" => o.tf = Some(crate::tf::tf_of(py, &v)?),
            "iso" => o.iso = Some(number(&v, id)?),
            "iso_color" => o.iso_color = Some(color(&v, id)?),
            "size" => o.size = size(&v)?,
            "projection" => o.projection = opt::parse_projection(&text(&v, id)?).or_py()?,
            "fov" => o.fov = number(&v, id)?,
            "zoom" => o.zoom = number(&v, id)?,
            "azimuth" => o.azimuth = number(&v, id)?,
            "elevation" => o.elevation = number(&v, id)?,
            "view" => o.view = Some(opt::parse_view(&text(&v, id)?).or_py()?),
            "background" => o.background = color(&v, id)?,
            "shade" => {
                o.shade = v.extract::<bool>().map_err(|_| {
                    type_error(format!("--shade must be True or False, got {}", repr(&v)))
                })?;
                // `--shade` is a switch: only turning it on is giving it.
                if !o.shade {
                    continue;
                }
            }
            "preintegrated" => {
                o.preintegrated = v.extract::<bool>().map_err(|_| {
                    type_error(format!(
                        "--preintegrated must be True or False, got {}",
                        repr(&v)
                    ))
                })?;
                // A switch, as `--shade`.
                if !o.preintegrated {
                    continue;
                }
            }
            "cap" => {
                o.cap = v.extract::<bool>().map_err(|_| {
                    type_error(format!("--cap must be True or False, got {}", repr(&v)))
                })?;
                // A switch, as `--shade`.
                if !o.cap {
                    continue;
                }
            }
            "ambient" => o.phong.ambient = number(&v, id)?,
            "diffuse" => o.phong.diffuse = number(&v, id)?,
            "specular" => o.phong.specular = number(&v, id)?,
            "shininess" => o.phong.shininess = number(&v, id)?,
            "opacity_correction" => o.opacity_correction = switch(&v, id)?,
            "alpha_exponent" => o.alpha_exponent = number(&v, id)?,
            "early_termination" => o.early_termination = number(&v, id)?,
            "jitter" => {
                let n = whole(&v, id)?;
                o.jitter = Some(u64::try_from(n).map_err(|_| {
                    value_error(format!(
                        "--jitter must be a seed from 0 to 2^64 - 1, got {n}"
                    ))
                })?)
            }
            "backend" => o.backend = opt::parse_backend(&text(&v, id)?).or_py()?,
            "threads" => {
                let n = whole(&v, id)?;
                let n = usize::try_from(n.max(0)).unwrap_or(usize::MAX);
                opt::check_thread_count(n).or_py()?;
                o.threads = Some(n);
            }
            "camera" => {
                let c = v.cast::<crate::camera::PyCamera>().map_err(|_| {
                    type_error(format!("camera must be a voxray.Camera, got {}", repr(&v)))
                })?;
                camera = Some(c.get().inner);
                continue;
            }
            "dtype" => {
                out = out_type(py, &v)?;
                continue;
            }
            _ => {
                return Err(type_error(format!(
                    "{caller}() got an unexpected keyword argument '{key}'"
                )))
            }
        }
        given.insert(id);
    }
    if camera.is_some() {
        let clash = given.among(&VIEW_OPTIONS);
        if !clash.is_empty() {
            return Err(value_error(format!(
                "camera= places the view itself, so {} would do nothing",
                clash.join(", ")
            )));
        }
    }
    o.given = given;
    Ok(Parsed {
        options: o,
        camera,
        out,
    })
}

/// option_acts(name, mode, shade=False) -> bool
///
/// Whether the render option `name` acts in `mode` (with `shade` for
/// composite): the command line's rule, by which an option given where it
/// would do nothing is refused.
#[pyfunction]
#[pyo3(signature = (name, mode, shade=false))]
pub fn option_acts(name: &str, mode: &str, shade: bool) -> PyResult<bool> {
    let mode: Mode = opt::parse_mode(mode).or_py()?;
    Ok(opt::acts(name, mode, shade))
}

/// render_options() -> list[str]
///
/// The names of `voxray render`'s options, in `--help`'s order.
#[pyfunction]
pub fn render_options() -> Vec<&'static str> {
    opt::RENDER_OPTIONS.to_vec()
}
