//! Rendering: `voxray.render` (one call, one frame), `voxray.Renderer` (the
//! volume uploaded once), with the GIL released while the frame renders and
//! Ctrl-C giving it up between tiles.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBytes, PyDict, PyType};
use voxray::{Backend, Camera, Chosen, GpuContext, Image, RenderSettings, Renderer};

use crate::errors::{self, type_error, value_error, OrPy};
use crate::options::{self, OutType, Parsed};
use crate::volume::PyVolume;

/// The GPU, opened once per process and shared by every renderer (None:
/// there is none, and why).
static GPU: Mutex<Option<Result<Arc<GpuContext>, String>>> = Mutex::new(None);

fn gpu_context(py: Python<'_>) -> Result<Arc<GpuContext>, String> {
    let mut g = GPU.lock().unwrap_or_else(|e| e.into_inner());
    if g.is_none() {
        *g = Some(
            py.detach(GpuContext::new)
                .map(Arc::new)
                .map_err(|e| e.to_string()),
        );
    }
    g.clone().expect("set above")
}

/// What `backend` picks: the GPU fails with `RuntimeError` when there is
/// none; `auto` falls back to the CPU.
fn choose(py: Python<'_>, backend: Backend) -> PyResult<Chosen> {
    Ok(match backend {
        Backend::Cpu => Chosen::Cpu,
        Backend::Gpu => Chosen::Gpu(gpu_context(py).map_err(PyRuntimeError::new_err)?),
        Backend::Auto => match gpu_context(py) {
            Ok(ctx) => Chosen::Gpu(ctx),
            Err(_) => Chosen::Cpu,
        },
    })
}

/// A rayon pool of `n` workers, one per count for the process.
fn pool(n: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    static POOLS: Mutex<Option<HashMap<usize, Arc<rayon::ThreadPool>>>> = Mutex::new(None);
    let Some(n) = n else { return Ok(None) };
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    let pools = pools.get_or_insert_with(HashMap::new);
    if let Some(p) = pools.get(&n) {
        return Ok(Some(p.clone()));
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| value_error(format!("cannot start {n} threads: {e}")))?,
    );
    pools.insert(n, p.clone());
    Ok(Some(p))
}

/// Runs `f` on a thread of its own with the GIL released; meanwhile this
/// thread looks for signals (on the main thread: Ctrl-C) every 20 ms, and on
/// one sets the flag `f` watches (the CPU looks at it before each tile),
/// waits for `f` to give up and raises the signal's exception. A panic comes
/// back as `RuntimeError`, never as a `PanicException`.
pub fn detached<T: Send>(
    py: Python<'_>,
    pool: Option<Arc<rayon::ThreadPool>>,
    f: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    let cancel = &cancel;
    let (tx, rx) = sync_channel(1);
    let (result, interrupted) = std::thread::scope(|s| {
        s.spawn(move || {
            let run = || f(cancel);
            let r = std::panic::catch_unwind(AssertUnwindSafe(|| match &pool {
                Some(p) => p.install(run),
                None => run(),
            }));
            let _ = tx.send(r);
        });
        py.detach(move || {
            let mut interrupted = None;
            loop {
                match rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(r) => return (Some(r), interrupted),
                    Err(RecvTimeoutError::Disconnected) => return (None, interrupted),
                    Err(RecvTimeoutError::Timeout) => {
                        if interrupted.is_none() {
                            if let Err(e) = Python::attach(|py| py.check_signals()) {
                                cancel.store(true, Ordering::Relaxed);
                                interrupted = Some(e);
                            }
                        }
                    }
                }
            }
        })
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    match result {
        Some(Ok(v)) => Ok(v),
        Some(Err(p)) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(PyRuntimeError::new_err(format!(
                "voxray failed inside (a bug, please report it): {what}"
            )))
        }
        None => Err(PyRuntimeError::new_err("the render thread stopped")),
    }
}

/// The frame a call asks for: settings (over the sample's preset for the
/// sample), camera and size, validated as the command line validates them.
fn frame_of(
    py: Python<'_>,
    v: &voxray::Volume,
    sample: bool,
    p: &Parsed,
) -> PyResult<(RenderSettings, Camera, u32, u32)> {
    let o = &p.options;
    let preset = if sample {
        voxray_study::gallery::sample_preset(o.given.has("mode").then_some(o.mode)).or_py()?
    } else {
        None
    };
    let (settings, view) = o.settings_over(preset);
    o.check(&settings, &view).or_py()?;
    let (w, h) = o.size;
    let camera = match p.camera {
        Some(c) => c,
        None => {
            if view.anatomical.is_some() && v.orientation.is_none() {
                let msg = format!(
                    "{} has no orientation: view= takes its axes as LPS (x left, y posterior, z superior)",
                    v.name
                );
                PyErr::warn(
                    py,
                    &py.get_type::<pyo3::exceptions::PyUserWarning>(),
                    &std::ffi::CString::new(msg).unwrap_or_default(),
                    1,
                )?;
            }
            Camera::for_volume(v, &view, w as f32 / h as f32).or_py()?
        }
    };
    // Every setting checked once, here, by core: what a renderer would refuse.
    settings.resolve_frame(v, &camera, w, h).or_py()?;
    Ok((settings, camera, w, h))
}

static IMAGE: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// A frame's pixels as the array will hold them.
pub enum Pixels {
    U8(Vec<u8>),
    F32(Vec<f32>),
}

/// What a render call hands back: the pixels, the size, and how long the
/// renderer itself took (for measuring what the call adds around it).
pub struct Rendered {
    pixels: Pixels,
    width: usize,
    height: usize,
    render_ms: f64,
    /// And how long the frame's conversion to the array's type took (uint8:
    /// the rounding `Image::to_rgba8` does for a Rust caller too).
    convert_ms: f64,
}

/// The frame's pixels for numpy: uint8 rounded as the command line's PNG
/// (`Image::to_rgba8`), or float32 as its .npy holds them.
fn pixels(image: Image, out: OutType) -> Pixels {
    match out {
        OutType::F32 => Pixels::F32(image.pixels.into_flattened()),
        OutType::U8 => {
            // A pass the compiler vectorises (to_u8 has no library call), split
            // over the render's workers: the bulk of what a call adds to the render.
            use rayon::prelude::*;
            let bytes: Vec<u8> = image
                .pixels
                .as_flattened()
                .par_iter()
                .with_min_len(1 << 16)
                .map(|&c| voxray::image::to_u8(c))
                .collect();
            Pixels::U8(bytes)
        }
    }
}

/// The frame as an (H, W, 4) array (a `voxray.Image`), not copied again.
fn to_array<'py>(py: Python<'py>, r: Rendered) -> PyResult<Bound<'py, PyAny>> {
    let flat = match r.pixels {
        Pixels::U8(v) => PyArray1::from_vec(py, v).into_any(),
        Pixels::F32(v) => PyArray1::from_vec(py, v).into_any(),
    };
    let shaped = flat.call_method1("reshape", ((r.height, r.width, 4),))?;
    let cls = IMAGE.import(py, "voxray._image", "Image")?;
    shaped.call_method1("view", (cls,))
}

fn render_on(
    py: Python<'_>,
    renderer: &dyn Renderer,
    on_gpu: bool,
    threads: Option<Arc<rayon::ThreadPool>>,
    (settings, camera, w, h): (RenderSettings, Camera, u32, u32),
    out: OutType,
) -> PyResult<Rendered> {
    let frame = detached(py, threads, |cancel| {
        let t = std::time::Instant::now();
        let f = renderer.render_cancellable(&settings, &camera, w, h, &|_, _| {}, cancel)?;
        let render_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = std::time::Instant::now();
        let pixels = pixels(f.image, out);
        Ok(Rendered {
            pixels,
            width: w as usize,
            height: h as usize,
            render_ms,
            convert_ms: t.elapsed().as_secs_f64() * 1e3,
        })
    })?;
    match frame {
        Ok(f) => Ok(f),
        Err(e) if on_gpu => Err(errors::gpu(e)),
        Err(e) => Err(errors::to_py(e)),
    }
}

/// _voxray.render(volume, options) — `voxray.render`'s work: `options`
/// holds the arguments given (name → value).
/// The channels beyond the first that `voxray.render(channels=, labels=,
/// channel_tf=, channel_window=, hide_label=, label_opacity=)` gave: their
/// volumes packed with `main` (None without any), and how each is drawn
/// (into `options.channels`), by the command line's rules and messages.
fn channels_of(
    py: Python<'_>,
    main: &voxray::Volume,
    d: &Bound<'_, PyDict>,
    options: &mut voxray::options::RenderOptions,
) -> PyResult<Option<Arc<voxray::channels::Channels>>> {
    use voxray::channels::{Channel, Channels, LabelVolume};
    let volume_of = |v: Bound<'_, PyAny>, what: &str| -> PyResult<voxray::Volume> {
        let v: PyRef<'_, PyVolume> = v
            .extract()
            .map_err(|_| type_error(format!("{what} takes voxray.Volume objects, 3-D arrays or paths")))?;
        Ok((*v.inner).clone())
    };
    let mut extra = Vec::new();
    if let Some(list) = d.get_item("channels")? {
        for item in list.try_iter()? {
            extra.push(Channel::Intensity(volume_of(item?, "channels=")?));
        }
    }
    let intensities = extra.len();
    let labels = match d.get_item("labels")? {
        Some(l) => {
            let v = volume_of(l, "labels=")?;
            extra.push(Channel::Labels(LabelVolume::from_volume(&v).or_py()?));
            true
        }
        None => false,
    };
    let tfs = match d.get_item("channel_tf")? {
        Some(l) => l
            .try_iter()?
            .map(|t| crate::tf::tf_of(py, &t?))
            .collect::<PyResult<Vec<_>>>()?,
        None => Vec::new(),
    };
    let windows = match d.get_item("channel_window")? {
        Some(l) => l
            .try_iter()?
            .map(|w| options::range(&w?, "channel_window"))
            .collect::<PyResult<Vec<_>>>()?,
        None => Vec::new(),
    };
    let hidden: Vec<i64> = match d.get_item("hide_label")? {
        Some(l) => match l.extract::<i64>() {
            Ok(n) => vec![n],
            Err(_) => l
                .extract()
                .map_err(|_| type_error("--hide-label takes whole numbers (one, or a list)"))?,
        },
        None => Vec::new(),
    };
    let label_opacity = match d.get_item("label_opacity")? {
        Some(a) => Some(
            a.extract::<f32>()
                .map_err(|_| type_error("--label-opacity takes a number"))?,
        ),
        None => None,
    };
    options.channels =
        voxray::options::channel_settings(tfs, windows, hidden, label_opacity, intensities, labels).or_py()?;
    if extra.is_empty() {
        return Ok(None);
    }
    Ok(Some(Arc::new(Channels::new(main, extra).or_py()?)))
}

#[pyfunction]
#[pyo3(signature = (volume, options, channels=None))]
pub fn render<'py>(
    py: Python<'py>,
    volume: PyRef<'py, PyVolume>,
    options: &Bound<'py, PyDict>,
    channels: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut p = options::parse(py, options, Backend::Auto, &|_| true, "render")?;
    let extra = match channels {
        Some(d) => channels_of(py, &volume.inner, d, &mut p.options)?,
        None => None,
    };
    let frame = frame_of(py, &volume.inner, volume.sample, &p)?;
    if let Some(ch) = &extra {
        // What cannot be mixed is a settings error (ValueError) on either
        // renderer, found before the frame.
        let r = frame.0.resolve(&volume.inner).or_py()?;
        voxray::channels::resolve(&frame.0, &r, ch).or_py()?;
    }
    let threads = pool(p.options.threads)?;
    let chosen = choose(py, p.options.backend)?;
    let on_gpu = matches!(chosen, Chosen::Gpu(_));
    let v = volume.inner.clone();
    drop(volume);
    let renderer = py.detach(|| chosen.renderer_with_channels(v, extra)).map_err(|e| {
        if on_gpu {
            errors::gpu(e)
        } else {
            errors::to_py(e)
        }
    })?;
    let r = render_on(py, renderer.as_ref(), on_gpu, threads, frame, p.out)?;
    to_array(py, r)
}

/// Renderer(volume, backend="auto", threads=None)
///
/// Renders one volume again and again: the volume is uploaded (GPU) or its
/// empty-space blocks built (CPU) once, so each `render(...)` costs only the
/// frame. `backend` is "cpu", "gpu" (RuntimeError without an adapter) or
/// "auto" (the GPU when there is one).
#[pyclass(name = "Renderer", module = "voxray", frozen)]
pub struct PyRenderer {
    renderer: Box<dyn Renderer>,
    volume: Py<PyVolume>,
    on_gpu: bool,
    threads: Option<usize>,
    /// How long the last frame took in the renderer, and its conversion to
    /// the array's type (f64 bits).
    last_ms: std::sync::atomic::AtomicU64,
    last_convert_ms: std::sync::atomic::AtomicU64,
}

#[pymethods]
impl PyRenderer {
    #[new]
    #[pyo3(signature = (volume, backend=None, threads=None))]
    fn new(
        py: Python<'_>,
        volume: Bound<'_, PyVolume>,
        backend: Option<&Bound<'_, PyAny>>,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let d = PyDict::new(py);
        d.set_item("backend", backend)?;
        d.set_item("threads", threads)?;
        let p = options::parse(py, &d, Backend::Auto, &|_| true, "Renderer")?;
        voxray::options::check_threads(&p.options.given, p.options.backend).or_py()?;
        let chosen = choose(py, p.options.backend)?;
        let on_gpu = matches!(chosen, Chosen::Gpu(_));
        let v = volume.borrow().inner.clone();
        let renderer = py.detach(|| chosen.renderer(v)).map_err(|e| {
            if on_gpu {
                errors::gpu(e)
            } else {
                errors::to_py(e)
            }
        })?;
        Ok(PyRenderer {
            renderer,
            volume: volume.unbind(),
            on_gpu,
            threads: p.options.threads,
            last_ms: Default::default(),
            last_convert_ms: Default::default(),
        })
    }

    /// _render(options) — `Renderer.render`'s work.
    fn _render<'py>(
        &self,
        py: Python<'py>,
        options: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = options::parse(
            py,
            options,
            Backend::Auto,
            &|k| k != "backend" && k != "threads",
            "Renderer.render",
        )?;
        // The renderer renders the volume it was made with (a refreshed
        // volume needs a new renderer); the checks look at the same one.
        let sample = self.volume.bind(py).borrow().sample;
        let frame = frame_of(py, self.renderer.volume(), sample, &p)?;
        let threads = pool(self.threads)?;
        let r = render_on(
            py,
            self.renderer.as_ref(),
            self.on_gpu,
            threads,
            frame,
            p.out,
        )?;
        self.last_ms
            .store(r.render_ms.to_bits(), std::sync::atomic::Ordering::Relaxed);
        self.last_convert_ms
            .store(r.convert_ms.to_bits(), std::sync::atomic::Ordering::Relaxed);
        to_array(py, r)
    }

    /// _time_rust(options, frames) -> list[float]: milliseconds per frame of
    /// the Rust render alone (`Renderer::render`, no Python in the loop),
    /// for measuring what the Python call adds.
    fn _time_rust(
        &self,
        py: Python<'_>,
        options: &Bound<'_, PyDict>,
        frames: usize,
    ) -> PyResult<Vec<f64>> {
        let p = options::parse(
            py,
            options,
            Backend::Auto,
            &|k| k != "backend" && k != "threads",
            "_time_rust",
        )?;
        let sample = self.volume.bind(py).borrow().sample;
        let (settings, camera, w, h) = frame_of(py, self.renderer.volume(), sample, &p)?;
        let renderer = self.renderer.as_ref();
        let pool = pool(self.threads)?;
        let times = py.detach(|| -> voxray::Result<Vec<f64>> {
            let run = || {
                (0..frames)
                    .map(|_| {
                        let t = std::time::Instant::now();
                        renderer.render(&settings, &camera, w, h)?;
                        Ok(t.elapsed().as_secs_f64() * 1e3)
                    })
                    .collect()
            };
            match &pool {
                Some(p) => p.install(run),
                None => run(),
            }
        });
        times.map_err(|e| {
            if self.on_gpu {
                errors::gpu(e)
            } else {
                errors::to_py(e)
            }
        })
    }

    /// Milliseconds the last `render` spent in the renderer itself (the
    /// rest of the call is what Python adds).
    #[getter]
    fn _last_render_ms(&self) -> f64 {
        f64::from_bits(self.last_ms.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Milliseconds the last `render` spent turning the frame into the
    /// array's type (0 for float32, the renderer's own output).
    #[getter]
    fn _last_convert_ms(&self) -> f64 {
        f64::from_bits(
            self.last_convert_ms
                .load(std::sync::atomic::Ordering::Relaxed),
        )
    }

    /// The volume it renders.
    #[getter]
    fn volume(&self, py: Python<'_>) -> Py<PyVolume> {
        self.volume.clone_ref(py)
    }

    /// "cpu" or "gpu".
    #[getter]
    fn backend(&self) -> &'static str {
        if self.on_gpu {
            "gpu"
        } else {
            "cpu"
        }
    }

    /// Which renderer, in words ("CPU, 2 threads", "GPU: llvmpipe (Vulkan)").
    fn describe(&self) -> String {
        self.renderer.describe()
    }

    fn __repr__(&self) -> String {
        format!(
            "<voxray.Renderer of '{}' on {}>",
            self.renderer.volume().name,
            self.renderer.describe()
        )
    }
}

/// encode_png(image, compression="default") -> bytes
///
/// An (H, W, 3) or (H, W, 4) image (uint8, or float in [0, 1] rounded as
/// the command line rounds) as PNG bytes; compression "fast", "default" or
/// "best".
#[pyfunction]
#[pyo3(signature = (image, compression="default"))]
pub fn encode_png<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    compression: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let np = py.import("numpy")?;
    let a = np.call_method1("asarray", (image,))?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    let (h, w, c) = match shape[..] {
        [h, w, c @ (3 | 4)] => (h, w, c),
        _ => {
            return Err(value_error(format!(
                "an image is (H, W, 3) or (H, W, 4), got shape {shape:?}"
            )))
        }
    };
    let kind: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
    let bytes: Vec<u8> = if kind == "f" {
        let f = a.call_method1("astype", ("float32",))?;
        let f = np.call_method1("ascontiguousarray", (f,))?;
        let arr = f
            .cast::<numpy::PyArrayDyn<f32>>()
            .map_err(|e| type_error(e.to_string()))?;
        arr.readonly()
            .as_slice()
            .map_err(|e| value_error(e.to_string()))?
            .iter()
            .map(|&v| voxray::image::to_u8(v))
            .collect()
    } else if kind == "u"
        && a.getattr("dtype")?
            .getattr("itemsize")?
            .extract::<usize>()?
            == 1
    {
        let u = np.call_method1("ascontiguousarray", (&a,))?;
        let arr = u
            .cast::<numpy::PyArrayDyn<u8>>()
            .map_err(|e| type_error(e.to_string()))?;
        arr.readonly()
            .as_slice()
            .map_err(|e| value_error(e.to_string()))?
            .to_vec()
    } else {
        return Err(type_error(format!(
            "an image is uint8 or float, got {}",
            a.getattr("dtype")?.str()?
        )));
    };
    let level = match compression {
        "fast" => png::Compression::Fast,
        "default" => png::Compression::Default,
        "best" => png::Compression::Best,
        _ => {
            return Err(value_error(format!(
                "compression must be fast, default or best, got '{compression}'"
            )))
        }
    };
    let out = py.detach(|| -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(if c == 4 {
            png::ColorType::Rgba
        } else {
            png::ColorType::Rgb
        });
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(level);
        enc.write_header()?.write_image_data(&bytes)?;
        Ok(out)
    });
    let out = out.map_err(|e| PyRuntimeError::new_err(format!("PNG encoding failed: {e}")))?;
    Ok(PyBytes::new(py, &out))
}

/// sample_preset(mode=None) -> dict | None
///
/// The bundled sample's gallery preset for `mode` (None: the README
/// picture), as `render` options: what renders of `sample()` start from.
#[pyfunction]
#[pyo3(signature = (mode=None))]
pub fn sample_preset<'py>(
    py: Python<'py>,
    mode: Option<&str>,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let mode = mode.map(voxray::options::parse_mode).transpose().or_py()?;
    let Some((s, v)) = voxray_study::gallery::sample_preset(mode).or_py()? else {
        return Ok(None);
    };
    let d = PyDict::new(py);
    d.set_item("mode", s.mode.name())?;
    d.set_item("interp", s.interpolation.name())?;
    d.set_item("step", s.step)?;
    d.set_item("window", s.window)?;
    d.set_item("clip_range", s.clip_range)?;
    d.set_item(
        "tf",
        s.transfer_function
            .map(|inner| crate::tf::PyTransferFunction { inner }),
    )?;
    d.set_item("iso", s.iso_value)?;
    d.set_item("iso_color", s.iso_color)?;
    d.set_item("background", s.background)?;
    d.set_item("shade", s.shade)?;
    d.set_item("preintegrated", s.preintegrated)?;
    d.set_item("cap", s.cap)?;
    d.set_item("ambient", s.phong.ambient)?;
    d.set_item("diffuse", s.phong.diffuse)?;
    d.set_item("specular", s.phong.specular)?;
    d.set_item("shininess", s.phong.shininess)?;
    d.set_item("alpha_exponent", s.alpha_exponent)?;
    d.set_item("azimuth", v.azimuth)?;
    d.set_item("elevation", v.elevation)?;
    d.set_item("zoom", v.zoom)?;
    d.set_item("fov", v.fov)?;
    d.set_item(
        "projection",
        match v.projection {
            voxray::Projection::Perspective => "perspective",
            voxray::Projection::Orthographic => "ortho",
        },
    )?;
    Ok(Some(d))
}
