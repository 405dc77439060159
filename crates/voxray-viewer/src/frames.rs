//! Where the view's frames come from: the GPU raycaster drawing into a
//! texture that egui shows (no read-back), or the CPU raycaster on a
//! background thread whose last finished frame stays on screen. In the
//! browser (wasm32, one thread) the CPU renders in bands of rows, each a task
//! of its own, so that input and painting go on between them, and the GPU's
//! frame time is taken from the queue's completion callback, since a page
//! cannot wait for the GPU.

use crate::model::RendererKind;
#[cfg(not(target_arch = "wasm32"))]
use std::sync::mpsc;
use std::sync::Arc;
#[cfg(target_arch = "wasm32")]
use std::{
    cell::{Cell, RefCell},
    rc::Rc,
};
use voxray_core::bricks::LevelChoice;
use voxray_core::{Camera, Image, RenderSettings, Result, Volume};
use voxray_gpu::bricked::{BrickedGpuRenderer, BrickedGpuStats};
use voxray_gpu::{wgpu, GpuContext, GpuRenderer};
use web_time::Instant;

/// Everything a frame depends on: a frame is rendered again only when this changes.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameKey {
    pub generation: u64,
    pub renderer: RendererKind,
    pub settings: RenderSettings,
    pub camera: Camera,
    pub size: [u32; 2],
    /// Full quality (else the reduced one used while the view moves).
    pub full: bool,
}

/// What draws the GPU view: a dense volume's renderer, or a bricked one's
/// (levels by depth, bricks uploaded a few per frame and the view refined
/// over the next frames).
pub enum ViewRenderer {
    Dense(GpuRenderer),
    Bricked(BrickedGpuRenderer, LevelChoice),
}

/// Bricks uploaded per frame of a bricked view (beyond the coarsest
/// band's): about 10 MB of 64³ bricks, which lavapipe copies in a few
/// milliseconds, so a turn stays interactive while the view refines.
pub const UPLOADS_PER_FRAME: usize = 32;

pub struct GpuView {
    state: egui_wgpu::RenderState,
    /// Made once per viewer on eframe's device, shared with the renderers.
    ctx: Arc<GpuContext>,
    renderer: Option<ViewRenderer>,
    /// A bricked view's last frame: the bricks still pending, the levels drawn.
    bricked: Option<BrickedGpuStats>,
    texture: Option<wgpu::Texture>,
    texture_id: Option<egui::TextureId>,
    /// Frames submitted whose completion has not been seen yet (the web's
    /// way of timing them): (full quality, milliseconds once done).
    #[cfg(target_arch = "wasm32")]
    submitted: Arc<std::sync::Mutex<std::collections::VecDeque<(bool, Option<f32>)>>>,
}

impl GpuView {
    pub fn new(state: egui_wgpu::RenderState) -> Self {
        // The page's `?filter=shader` forces the shader's own trilinear
        // interpolation, the path of adapters whose float textures do not filter.
        #[cfg(target_arch = "wasm32")]
        let forced = crate::web::shader_filtering();
        #[cfg(not(target_arch = "wasm32"))]
        let forced = false;
        let ctx = Arc::new(if forced {
            GpuContext::from_device_with(
                &state.adapter,
                state.device.clone(),
                state.queue.clone(),
                true,
            )
            .unwrap_or_else(|_| {
                GpuContext::from_device(&state.adapter, state.device.clone(), state.queue.clone())
            })
        } else {
            GpuContext::from_device(&state.adapter, state.device.clone(), state.queue.clone())
        });
        #[cfg(target_arch = "wasm32")]
        crate::web::set_gpu(ctx.clone());
        GpuView {
            state,
            ctx,
            renderer: None,
            bricked: None,
            texture: None,
            texture_id: None,
            #[cfg(target_arch = "wasm32")]
            submitted: Default::default(),
        }
    }

    /// The context, for uploading a volume on another thread.
    pub fn context(&self) -> Arc<GpuContext> {
        self.ctx.clone()
    }

    /// The renderer of a volume uploaded with `context()`.
    pub fn set_renderer(&mut self, r: ViewRenderer) {
        self.renderer = Some(r);
        self.bricked = None;
    }

    pub fn clear_renderer(&mut self) {
        self.renderer = None;
        self.bricked = None;
    }

    /// A bricked view's last frame (None for a dense volume).
    pub fn bricked(&self) -> Option<&BrickedGpuStats> {
        self.bricked.as_ref()
    }

    pub fn ready(&self) -> bool {
        self.renderer.is_some()
    }

    pub fn describe(&self) -> String {
        self.ctx.describe()
    }

    pub fn texture_id(&self) -> Option<egui::TextureId> {
        self.texture_id
    }

    /// Renders into the view's texture; returns the milliseconds the GPU
    /// took (natively, where it waits for the frame), or None where the time
    /// comes later (`finished`, in the browser).
    pub fn render(
        &mut self,
        s: &RenderSettings,
        cam: &Camera,
        size: [u32; 2],
        full: bool,
    ) -> Result<Option<f32>> {
        let Some(r) = &self.renderer else {
            return Err(voxray_core::Error::invalid("the volume is not on the GPU"));
        };
        let max = self.ctx.limits.max_texture_dimension_2d;
        let size = size.map(|v| v.clamp(1, max));
        let stale = self
            .texture
            .as_ref()
            .is_none_or(|t| t.width() != size[0] || t.height() != size[1]);
        if stale {
            self.texture = Some(self.ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("view"),
                size: wgpu::Extent3d {
                    width: size[0],
                    height: size[1],
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: voxray_gpu::DISPLAY_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            }));
        }
        let texture = self.texture.as_ref().expect("made above");
        let start = Instant::now();
        match r {
            ViewRenderer::Dense(r) => r.render_to_texture(s, cam, texture)?,
            ViewRenderer::Bricked(r, choice) => {
                self.bricked = Some(r.render_to_texture(s, cam, texture, *choice)?);
            }
        }
        #[cfg(not(target_arch = "wasm32"))]
        let ms = {
            let _ = full;
            // Wait for the frame, so that the status line's time is the GPU's
            // (an Err, not a panic, when the device is lost).
            self.ctx.wait()?;
            Some(start.elapsed().as_secs_f32() * 1e3)
        };
        #[cfg(target_arch = "wasm32")]
        let ms = {
            // A page cannot block on the GPU: the queue says when the frame
            // is done (on WebGL2 during a later poll, on WebGPU through a promise).
            let list = self.submitted.clone();
            list.lock().unwrap().push_back((full, None));
            self.ctx.queue.on_submitted_work_done(move || {
                let ms = start.elapsed().as_secs_f32() * 1e3;
                // The queue completes in order: the oldest frame still
                // without a time is this one.
                if let Some(entry) = list.lock().unwrap().iter_mut().find(|e| e.1.is_none()) {
                    entry.1 = Some(ms);
                }
            });
            None
        };
        if stale {
            let view = texture.create_view(&Default::default());
            let mut er = self.state.renderer.write();
            match self.texture_id {
                Some(id) => er.update_egui_texture_from_wgpu_texture(
                    &self.state.device,
                    &view,
                    wgpu::FilterMode::Linear,
                    id,
                ),
                None => {
                    self.texture_id = Some(er.register_native_texture(
                        &self.state.device,
                        &view,
                        wgpu::FilterMode::Linear,
                    ))
                }
            }
        }
        Ok(ms)
    }

    /// The frames whose completion came since the last call, oldest first:
    /// (full quality, milliseconds from submission). Polls the device so
    /// that WebGL2's completions are seen.
    #[cfg(target_arch = "wasm32")]
    pub fn finished(&mut self) -> Vec<(bool, f32)> {
        let _ = self.ctx.device.poll(wgpu::PollType::Poll);
        let mut l = self.submitted.lock().unwrap();
        let mut out = Vec::new();
        while let Some(&(full, Some(ms))) = l.front() {
            out.push((full, ms));
            l.pop_front();
        }
        out
    }

    /// Whether a submitted frame's completion is still awaited.
    #[cfg(target_arch = "wasm32")]
    pub fn pending(&self) -> bool {
        !self.submitted.lock().unwrap().is_empty()
    }

    /// A full frame read back, for saving.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn render_image(&self, s: &RenderSettings, cam: &Camera, w: u32, h: u32) -> Result<Image> {
        match &self.renderer {
            Some(ViewRenderer::Dense(r)) => r.render(s, cam, w, h),
            Some(ViewRenderer::Bricked(r, choice)) => {
                // Until every brick is up: a saved frame is the converged one.
                loop {
                    let f = r.render(s, cam, w, h, *choice)?;
                    if f.pending == 0 {
                        return Ok(f.image);
                    }
                }
            }
            None => Err(voxray_core::Error::invalid("the volume is not on the GPU")),
        }
    }
}

struct Job {
    key: FrameKey,
    settings: RenderSettings,
    camera: Camera,
    size: [u32; 2],
}

pub struct Done {
    pub key: FrameKey,
    pub result: Result<Image>,
    pub ms: f32,
}

/// Renders one job (the worker thread's loop body).
#[cfg(not(target_arch = "wasm32"))]
fn run_job(renderer: &Result<voxray_cpu::CpuRenderer>, job: Job) -> Done {
    let start = Instant::now();
    let result = match renderer {
        Ok(renderer) => renderer
            .render(&job.settings, &job.camera, job.size[0], job.size[1])
            .map(|r| r.image),
        Err(e) => Err(voxray_core::Error::invalid(e.to_string())),
    };
    Done {
        key: job.key,
        result,
        ms: start.elapsed().as_secs_f32() * 1e3,
    }
}

/// What a band of a CPU frame may take in the browser: the page handles
/// input and paints between bands (a frame at rest takes up to a second
/// there, single-threaded).
#[cfg(target_arch = "wasm32")]
const BAND_MS: f64 = 30.0;

/// Renders one job in bands of rows (`render_rows`), yielding to the page
/// between them; None when a newer job (`current` past `seq`) took over.
/// The milliseconds are the rendering's own, without the waits between.
#[cfg(target_arch = "wasm32")]
async fn run_job_in_bands(
    renderer: &Result<voxray_cpu::CpuRenderer>,
    job: &Job,
    current: &Cell<u64>,
    seq: u64,
    rows_per_ms: &Cell<f64>,
) -> Option<(Result<Image>, f32)> {
    let r = match renderer {
        Ok(r) => r,
        Err(e) => return Some((Err(voxray_core::Error::invalid(e.to_string())), 0.0)),
    };
    let [w, h] = job.size;
    let mut pixels = Vec::with_capacity(w as usize * h as usize);
    let mut ms = 0.0;
    let mut y = 0;
    while y < h {
        let rows = ((rows_per_ms.get() * BAND_MS) as u32).clamp(1, h - y);
        let start = Instant::now();
        match r.render_rows(&job.settings, &job.camera, w, h, y..y + rows) {
            Ok(part) => pixels.extend(part.image.pixels),
            Err(e) => return Some((Err(e), ms as f32)),
        }
        let took = start.elapsed().as_secs_f64() * 1e3;
        ms += took;
        // The next band's height from this one's speed (settings and the
        // view's content change it from frame to frame).
        rows_per_ms.set(rows as f64 / took.max(0.1));
        y += rows;
        if y < h {
            crate::web::next_task().await;
            if current.get() != seq {
                return None;
            }
        }
    }
    let mut image = Image::new(w, h);
    image.pixels = pixels;
    let result = r
        .finish_bands(&job.settings, &job.camera, &mut image)
        .map(|()| image);
    Some((result, ms as f32))
}

/// The CPU raycaster on its own thread: one frame at a time; while it works,
/// only the newest request waits. In the browser (no threads) it renders in
/// bands between the page's other work, single-threaded (rayon runs its
/// work on the calling thread there), and a newer request abandons a
/// full-quality frame in progress (the view moved on).
pub struct CpuWorker {
    ctx: egui::Context,
    #[cfg(not(target_arch = "wasm32"))]
    tx: mpsc::Sender<Job>,
    #[cfg(not(target_arch = "wasm32"))]
    rx: mpsc::Receiver<Done>,
    #[cfg(target_arch = "wasm32")]
    renderer: Rc<Result<voxray_cpu::CpuRenderer>>,
    /// The volume, for the page's workers (`crate::workers`).
    #[cfg(target_arch = "wasm32")]
    volume: Arc<Volume>,
    /// The frame the page's rendering task finished.
    #[cfg(target_arch = "wasm32")]
    done: Rc<RefCell<Option<Done>>>,
    /// The number of the newest job; a task whose number it no longer is stops.
    #[cfg(target_arch = "wasm32")]
    current: Rc<Cell<u64>>,
    #[cfg(target_arch = "wasm32")]
    rows_per_ms: Rc<Cell<f64>>,
    busy: bool,
    /// The key of the job in flight, and of the newest waiting one.
    in_flight: Option<FrameKey>,
    pending: Option<Job>,
    last_full: Option<Image>,
}

impl CpuWorker {
    pub fn new(
        volume: Arc<Volume>,
        channels: Option<Arc<voxray_core::channels::Channels>>,
        ctx: egui::Context,
    ) -> Self {
        // Several channels: the renderer mixes them (`set_channels`).
        let make = move |volume: Arc<Volume>| {
            voxray_cpu::CpuRenderer::new(volume).and_then(|mut r| {
                if let Some(c) = channels {
                    r.set_channels(c)?;
                }
                Ok(r)
            })
        };
        #[cfg(not(target_arch = "wasm32"))]
        let (tx, rx) = {
            let (tx, jobs) = mpsc::channel::<Job>();
            let (done, rx) = mpsc::channel();
            let repaint = ctx.clone();
            std::thread::spawn(move || {
                let renderer = make(volume);
                for job in jobs {
                    if done.send(run_job(&renderer, job)).is_err() {
                        break;
                    }
                    repaint.request_repaint();
                }
            });
            (tx, rx)
        };
        CpuWorker {
            ctx,
            #[cfg(not(target_arch = "wasm32"))]
            tx,
            #[cfg(not(target_arch = "wasm32"))]
            rx,
            #[cfg(target_arch = "wasm32")]
            renderer: Rc::new(make(volume.clone())),
            #[cfg(target_arch = "wasm32")]
            volume,
            #[cfg(target_arch = "wasm32")]
            done: Default::default(),
            #[cfg(target_arch = "wasm32")]
            current: Default::default(),
            // A first band of a few rows; then as fast as they go.
            #[cfg(target_arch = "wasm32")]
            rows_per_ms: Rc::new(Cell::new(0.5)),
            busy: false,
            in_flight: None,
            pending: None,
            last_full: None,
        }
    }

    pub fn ctx(&self) -> egui::Context {
        self.ctx.clone()
    }

    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Asks for a frame unless it is the one in flight.
    pub fn request(
        &mut self,
        key: FrameKey,
        settings: RenderSettings,
        camera: Camera,
        size: [u32; 2],
    ) {
        if self.in_flight.as_ref() == Some(&key) {
            return;
        }
        let job = Job {
            key,
            settings,
            camera,
            size,
        };
        // In the browser a full-quality frame takes long and blocks nothing
        // else of this worker's: a newer request starts at once.
        #[cfg(target_arch = "wasm32")]
        if self.busy && self.in_flight.as_ref().is_some_and(|k| k.full) {
            self.send(job);
            return;
        }
        if self.busy {
            self.pending = Some(job);
        } else {
            self.send(job);
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn send(&mut self, job: Job) {
        self.in_flight = Some(job.key.clone());
        self.busy = self.tx.send(job).is_ok();
    }

    /// In the browser: a task of the page renders it in bands (and gives
    /// up when a newer job comes); `poll` hands the frame over.
    #[cfg(target_arch = "wasm32")]
    fn send(&mut self, job: Job) {
        self.in_flight = Some(job.key.clone());
        self.busy = true;
        let seq = self.current.get() + 1;
        self.current.set(seq);
        let (renderer, done, current, rate, ctx) = (
            self.renderer.clone(),
            self.done.clone(),
            self.current.clone(),
            self.rows_per_ms.clone(),
            self.ctx.clone(),
        );
        let pool = self.pool();
        let volume = self.volume.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let mut outcome = None;
            if let (Some(pool), Ok(r)) = (pool, &*renderer) {
                let [w, h] = job.size;
                match pool.render(&volume, &job.settings, &job.camera, w, h).await {
                    Some(Ok((mut image, ms))) => {
                        let result = r
                            .finish_bands(&job.settings, &job.camera, &mut image)
                            .map(|()| image);
                        outcome = Some((result, ms as f32));
                    }
                    Some(Err(e)) => {
                        // The workers failed: this thread renders from now on (`pool`).
                        web_sys::console::warn_1(&format!("voxray: {e}").into());
                    }
                    // A newer frame of this worker's took over; or another
                    // user of the pool did (the benchmark): render it here.
                    None if current.get() != seq => return,
                    None => {}
                }
            }
            if outcome.is_none() {
                outcome = run_job_in_bands(&renderer, &job, &current, seq, &rate).await;
            }
            if let Some((result, ms)) = outcome {
                *done.borrow_mut() = Some(Done {
                    key: job.key,
                    result,
                    ms,
                });
                ctx.request_repaint();
            }
        });
    }

    /// The page's workers, where there are several and the volume is small
    /// enough to copy to each, and they have not failed.
    #[cfg(target_arch = "wasm32")]
    fn pool(&self) -> Option<Rc<crate::workers::Pool>> {
        let bytes = self.volume.voxel_count() * self.volume.scalar_type().size();
        crate::web::pool()
            .filter(|p| p.broken().is_none() && bytes <= crate::workers::MAX_SHARED_BYTES)
    }

    /// How many threads render its frames (the status line).
    pub fn threads(&self) -> usize {
        #[cfg(target_arch = "wasm32")]
        {
            self.pool().map_or(1, |p| p.workers())
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            rayon::current_num_threads()
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn receive(&mut self) -> Option<Done> {
        self.rx.try_recv().ok()
    }

    #[cfg(target_arch = "wasm32")]
    fn receive(&mut self) -> Option<Done> {
        self.done.borrow_mut().take()
    }

    /// A finished frame, if one came.
    pub fn poll(&mut self) -> Option<Done> {
        let done = self.receive()?;
        self.busy = false;
        self.in_flight = None;
        if let Some(job) = self.pending.take() {
            self.send(job);
        }
        if done.key.full {
            if let Ok(img) = &done.result {
                self.last_full = Some(img.clone());
            }
        }
        Some(done)
    }

    #[cfg(not(target_arch = "wasm32"))]
    pub fn last_full(&self) -> Option<Image> {
        self.last_full.clone()
    }
}
