//! The page's CPU renderer on every core: web workers (web/worker.js), each
//! running its own instance of the page's WebAssembly with its own copy of
//! the volume, render bands of rows of a frame (`CpuRenderer::render_rows`);
//! the page assembles them and finishes the frame. Nothing is shared between
//! them: shared memory would need cross-origin isolation headers, which a
//! plain static server (`python3 -m http.server`) does not send. The voxels
//! go to each worker once per volume, the bands come back as float pixels.
//!
//! The `worker_*` functions are the workers' side (worker.js calls them);
//! `Pool` is the page's.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::Arc;
use voxray_core::{Camera, Image, Projection, RenderSettings, ScalarType, Vec3, Volume, VoxelData};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;

/// Volumes up to this many bytes of voxels go to the workers (each holds a
/// copy); larger ones render on the page's own thread, in bands.
pub const MAX_SHARED_BYTES: usize = 256 << 20;

/// Bands per worker in a frame: rows differ in cost (the volume fills some
/// of them), so workers that finish early take more.
const BANDS_PER_WORKER: u32 = 4;

// ------------------------------------------------------------ the workers' side

thread_local! {
    /// A worker's volume: its number (the page's) and its renderer.
    static WORKER: RefCell<Option<(u64, voxray_cpu::CpuRenderer)>> = const { RefCell::new(None) };
}

/// What the page sends with a volume.
#[derive(serde::Serialize, serde::Deserialize)]
struct VolumeMeta {
    id: u64,
    name: String,
    dims: [usize; 3],
    spacing: [f64; 3],
    scalar_type: String,
}

/// A frame's job, as a band of it is asked for.
#[derive(serde::Serialize, serde::Deserialize)]
struct FrameJob {
    volume: u64,
    settings: RenderSettings,
    camera: [f32; 13],
    orthographic: bool,
    width: u32,
    height: u32,
}

fn camera_fields(c: &Camera) -> ([f32; 13], bool) {
    let v = |v: Vec3| [v.x, v.y, v.z];
    let [a, b, cc, d] = [v(c.eye), v(c.forward), v(c.right), v(c.up)];
    (
        [
            a[0],
            a[1],
            a[2],
            b[0],
            b[1],
            b[2],
            cc[0],
            cc[1],
            cc[2],
            d[0],
            d[1],
            d[2],
            c.half_height,
        ],
        c.projection == Projection::Orthographic,
    )
}

fn camera_from(f: &[f32; 13], orthographic: bool) -> Camera {
    let v = |i: usize| Vec3::new(f[i], f[i + 1], f[i + 2]);
    Camera {
        eye: v(0),
        forward: v(3),
        right: v(6),
        up: v(9),
        projection: if orthographic {
            Projection::Orthographic
        } else {
            Projection::Perspective
        },
        half_height: f[12],
    }
}

/// A worker takes a volume: `meta` (JSON) and its voxels as little-endian bytes.
#[wasm_bindgen]
pub fn worker_volume(meta: String, voxels: Vec<u8>) -> Result<(), JsValue> {
    let m: VolumeMeta = serde_json::from_str(&meta).map_err(|e| e.to_string())?;
    let ty = ScalarType::parse(&m.scalar_type).ok_or("unknown scalar type")?;
    let data = VoxelData::from_byte_vec(ty, voxels, false);
    let volume = Volume::new(m.name, m.dims, m.spacing, data).map_err(|e| e.to_string())?;
    let renderer = voxray_cpu::CpuRenderer::new(Arc::new(volume)).map_err(|e| e.to_string())?;
    WORKER.with(|w| *w.borrow_mut() = Some((m.id, renderer)));
    Ok(())
}

/// A worker renders rows `y0..y1` of a frame (`job`, JSON): RGBA floats,
/// row by row, not finished (X-ray is windowed over the whole frame).
#[wasm_bindgen]
pub fn worker_band(job: String, y0: u32, y1: u32) -> Result<Vec<f32>, JsValue> {
    let job: FrameJob = serde_json::from_str(&job).map_err(|e| e.to_string())?;
    let camera = camera_from(&job.camera, job.orthographic);
    WORKER.with(|w| {
        let w = w.borrow();
        let Some((_, r)) = w.as_ref().filter(|(id, _)| *id == job.volume) else {
            return Err(JsValue::from_str("the worker does not have this volume"));
        };
        let band = r
            .render_rows(&job.settings, &camera, job.width, job.height, y0..y1)
            .map_err(|e| e.to_string())?;
        Ok(band.image.pixels.iter().flatten().copied().collect())
    })
}

// ------------------------------------------------------------ the page's side

/// A frame being rendered by the pool.
struct Frame {
    seq: u64,
    job: String,
    width: u32,
    bands: VecDeque<(u32, u32)>,
    remaining: usize,
    pixels: Vec<[f32; 4]>,
    error: Option<String>,
    started: f64,
}

#[derive(Default)]
struct State {
    idle: Vec<bool>,
    frame: Option<Frame>,
    /// Set when a worker failed to start or run (its script, its module):
    /// the pool is not used again.
    broken: Option<String>,
    /// Resolves the waiting `render` (a band came, an error, or a newer frame).
    wake: Option<js_sys::Function>,
}

/// The page's workers.
pub struct Pool {
    workers: Vec<web_sys::Worker>,
    state: Rc<RefCell<State>>,
    /// The volume the workers hold: its number, and the volume while it lives.
    volume: RefCell<(u64, std::sync::Weak<Volume>)>,
    next_volume: Cell<u64>,
    seq: Cell<u64>,
}

fn now_ms() -> f64 {
    js_sys::Date::now()
}

impl Pool {
    /// Starts `n` workers on the page's compiled module (`module`, a
    /// `WebAssembly.Module`); None where workers cannot be made.
    pub fn start(n: usize, module: &JsValue) -> Option<Rc<Pool>> {
        if n < 2 || !module.is_instance_of::<js_sys::WebAssembly::Module>() {
            return None;
        }
        let options = web_sys::WorkerOptions::new();
        options.set_type(web_sys::WorkerType::Module);
        let state = Rc::new(RefCell::new(State {
            idle: vec![true; n],
            ..State::default()
        }));
        let mut workers = Vec::new();
        for i in 0..n {
            let w = web_sys::Worker::new_with_options("./worker.js", &options).ok()?;
            let st = state.clone();
            let on_message = Closure::<dyn FnMut(web_sys::MessageEvent)>::new(
                move |e: web_sys::MessageEvent| Pool::on_message(&st, i, e.data()),
            );
            w.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
            let st = state.clone();
            let on_error = Closure::<dyn FnMut(web_sys::Event)>::new(move |e: web_sys::Event| {
                let text = e
                    .dyn_ref::<web_sys::ErrorEvent>()
                    .map(|e| e.message())
                    .unwrap_or_else(|| "it could not start".into());
                let mut st = st.borrow_mut();
                st.broken = Some(format!("a CPU worker failed: {text}"));
                if let Some(wake) = st.wake.take() {
                    let _ = wake.call0(&JsValue::NULL);
                }
            });
            w.set_onerror(Some(on_error.as_ref().unchecked_ref()));
            // The handlers live as long as the page.
            on_message.forget();
            on_error.forget();
            let init = js_sys::Object::new();
            js_sys::Reflect::set(&init, &"module".into(), module).ok()?;
            w.post_message(&init).ok()?;
            workers.push(w);
        }
        Some(Rc::new(Pool {
            workers,
            state,
            volume: RefCell::new((0, std::sync::Weak::new())),
            next_volume: Cell::new(1),
            seq: Cell::new(0),
        }))
    }

    /// How many workers render.
    pub fn workers(&self) -> usize {
        self.workers.len()
    }

    fn on_message(state: &Rc<RefCell<State>>, worker: usize, data: JsValue) {
        let get = |k: &str| js_sys::Reflect::get(&data, &k.into()).unwrap_or(JsValue::UNDEFINED);
        let mut st = state.borrow_mut();
        st.idle[worker] = true;
        let seq = get("seq").as_f64().map(|s| s as u64);
        if let (Some(f), Some(seq)) = (st.frame.as_mut(), seq) {
            if f.seq == seq {
                if let Some(err) = get("error").as_string() {
                    f.error = Some(err);
                } else if let Ok(px) = get("pixels").dyn_into::<js_sys::Float32Array>() {
                    let y0 = get("y0").as_f64().unwrap_or(0.0) as usize;
                    let start = y0 * f.width as usize;
                    let n = px.length() as usize / 4;
                    let mut flat = vec![0f32; px.length() as usize];
                    px.copy_to(&mut flat);
                    for (i, p) in flat.chunks_exact(4).enumerate().take(n) {
                        if let Some(slot) = f.pixels.get_mut(start + i) {
                            *slot = [p[0], p[1], p[2], p[3]];
                        }
                    }
                    f.remaining = f.remaining.saturating_sub(1);
                }
            }
        }
        // A worker is free (whatever it did): the waiting `render` hands it
        // the next band, or finishes.
        if let Some(wake) = st.wake.take() {
            let _ = wake.call0(&JsValue::NULL);
        }
    }

    /// Hands the current frame's next bands to idle workers.
    fn dispatch(&self) {
        let mut st = self.state.borrow_mut();
        let State { idle, frame, .. } = &mut *st;
        let Some(f) = frame.as_mut() else { return };
        for (i, w) in self.workers.iter().enumerate() {
            if !idle[i] {
                continue;
            }
            let Some((y0, y1)) = f.bands.pop_front() else {
                break;
            };
            let msg = js_sys::Object::new();
            let set = |k: &str, v: JsValue| {
                let _ = js_sys::Reflect::set(&msg, &k.into(), &v);
            };
            set("seq", (f.seq as f64).into());
            set("job", f.job.as_str().into());
            set("y0", y0.into());
            set("y1", y1.into());
            if w.post_message(&msg).is_ok() {
                idle[i] = false;
            } else {
                f.error = Some("a worker did not take its band".into());
            }
        }
    }

    /// Whether a worker has failed (then the page renders on its own thread).
    pub fn broken(&self) -> Option<String> {
        self.state.borrow().broken.clone()
    }

    /// Sends `volume` to every worker unless they have it.
    fn share(&self, volume: &Arc<Volume>) {
        if self
            .volume
            .borrow()
            .1
            .upgrade()
            .is_some_and(|v| Arc::ptr_eq(&v, volume))
        {
            return;
        }
        let id = self.next_volume.get();
        self.next_volume.set(id + 1);
        let meta = serde_json::to_string(&VolumeMeta {
            id,
            name: volume.name.clone(),
            dims: volume.dims,
            spacing: volume.spacing,
            scalar_type: volume.scalar_type().short_name().to_string(),
        })
        .unwrap_or_default();
        let bytes = volume.data.to_le_bytes();
        for w in &self.workers {
            let msg = js_sys::Object::new();
            let voxels = js_sys::Uint8Array::from(bytes.as_slice());
            let _ = js_sys::Reflect::set(&msg, &"meta".into(), &meta.as_str().into());
            let _ = js_sys::Reflect::set(&msg, &"voxels".into(), &voxels);
            // The copy's buffer moves to the worker (not copied again).
            let transfer = js_sys::Array::of1(&voxels.buffer());
            let _ = w.post_message_with_transfer(&msg, &transfer);
        }
        *self.volume.borrow_mut() = (id, Arc::downgrade(volume));
    }

    /// Renders a frame on the workers: the image (not finished: see
    /// `CpuRenderer::finish_bands`) and the milliseconds of wall time it
    /// took, or None when a newer `render` took over before it was done.
    pub async fn render(
        &self,
        volume: &Arc<Volume>,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Option<voxray_core::Result<(Image, f64)>> {
        self.share(volume);
        let seq = self.seq.get() + 1;
        self.seq.set(seq);
        let (fields, orthographic) = camera_fields(camera);
        let job = serde_json::to_string(&FrameJob {
            volume: self.volume.borrow().0,
            settings: settings.clone(),
            camera: fields,
            orthographic,
            width,
            height,
        })
        .unwrap_or_default();
        let count = (self.workers.len() as u32 * BANDS_PER_WORKER).clamp(1, height.max(1));
        let rows = height.div_ceil(count).max(1);
        let bands: VecDeque<(u32, u32)> = (0..height)
            .step_by(rows as usize)
            .map(|y| (y, (y + rows).min(height)))
            .collect();
        {
            let mut st = self.state.borrow_mut();
            // A frame still waiting learns that it is no longer wanted.
            if let Some(wake) = st.wake.take() {
                let _ = wake.call0(&JsValue::NULL);
            }
            st.frame = Some(Frame {
                seq,
                job,
                width,
                remaining: bands.len(),
                bands,
                pixels: vec![[0.0; 4]; width as usize * height as usize],
                error: None,
                started: now_ms(),
            });
        }
        loop {
            self.dispatch();
            {
                let mut st = self.state.borrow_mut();
                if let Some(e) = &st.broken {
                    return Some(Err(voxray_core::Error::invalid(e.clone())));
                }
                match st.frame.as_ref() {
                    Some(f) if f.seq == seq && f.remaining > 0 && f.error.is_none() => {}
                    Some(f) if f.seq == seq => break,
                    _ => return None,
                }
                let promise = js_sys::Promise::new(&mut |resolve, _| st.wake = Some(resolve));
                drop(st);
                let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
            }
            if self.seq.get() != seq {
                return None;
            }
        }
        let f = self.state.borrow_mut().frame.take()?;
        if let Some(e) = f.error {
            return Some(Err(voxray_core::Error::invalid(format!("CPU worker: {e}"))));
        }
        let mut image = Image::new(width, height);
        image.pixels = f.pixels;
        Some(Ok((image, now_ms() - f.started)))
    }
}
