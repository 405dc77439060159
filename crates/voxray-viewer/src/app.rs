//! The viewer's state and its egui user interface.

use crate::files::{FileDialog, Purpose};
use crate::frames::{CpuWorker, FrameKey, GpuView, ViewRenderer, UPLOADS_PER_FRAME};
use crate::tfedit::{self, EditorState, Histogram};
use crate::trackball::{self, Spin, ViewCamera, SPIN_THRESHOLD};
use egui::{Key, PointerButton, Sense};
#[cfg(not(target_arch = "wasm32"))]
use std::path::Path;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use voxray_core::{
    Camera, Interpolation, Mode, Projection, RenderSettings, TransferFunction, Vec3, View, Volume,
};
use web_time::Instant;

/// Which raycaster draws the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RendererKind {
    /// The GPU raycaster, drawing into a texture on the window's wgpu device.
    Gpu,
    /// The CPU raycaster, off the UI thread (in a page: in bands between frames, or in
    /// web workers), its frames uploaded as a texture.
    Cpu,
}

/// What to open first.
pub enum Source {
    /// The bundled lobster.
    Sample,
    /// A file in any format `voxray_core::formats::load` reads, loaded in the background.
    File(PathBuf),
    /// A volume already in memory (raw files read with the CLI's flags).
    Volume(Volume),
    /// A volume read in bricks from its resolution pyramid (`voxray view
    /// --bricked`): drawn on the GPU from levels by depth, refined over frames.
    Bricked(Bricked),
}

/// A bricked volume to view: its levels, the bricks' edge, the memory the
/// bricks may take, and the level rule's quality (or a fixed level).
pub struct Bricked {
    /// Where the bricks come from (an OME-Zarr folder, a volume in memory).
    pub source: Arc<dyn voxray_core::bricks::BrickSource>,
    /// Cells per brick edge.
    pub edge: usize,
    /// The most bytes the bricks may take in memory.
    pub budget: usize,
    /// The level rule and its quality, or a fixed level.
    pub choice: voxray_core::bricks::LevelChoice,
}

/// How the viewer starts: the volume, the settings and view, the renderer,
/// the window, and a screenshot to take.
pub struct Options {
    /// The volume to open (default the bundled lobster).
    pub source: Source,
    /// Initial settings; a window given here is kept, else the sliders' defaults hold.
    pub settings: RenderSettings,
    /// The start view (the trackball turns it from there).
    pub view: View,
    /// The raycaster to start with (default the GPU; the CPU where there is no wgpu device).
    pub renderer: RendererKind,
    /// Inner size of the window in points.
    pub window_size: [f32; 2],
    /// Save the whole window here after the first full-quality frame, then quit.
    pub screenshot: Option<PathBuf>,
    /// Open the transfer-function editor at start.
    pub tf_editor: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            source: Source::Sample,
            settings: RenderSettings::default(),
            view: View::default(),
            renderer: RendererKind::Gpu,
            window_size: [1100.0, 720.0],
            screenshot: None,
            tf_editor: false,
        }
    }
}

/// The outcome of `--screenshot`, handed back to `run`.
pub type ShotResult = Arc<Mutex<Option<Result<(), String>>>>;

struct Loading {
    /// What is being read: a path, or in the browser a file's name or a URL.
    label: String,
    bytes: u64,
    started: Instant,
    rx: mpsc::Receiver<voxray_core::Result<Prepared>>,
    /// The reader's progress (done, total; total 0 while unknown), in its units.
    progress: Arc<(AtomicU64, AtomicU64)>,
}

/// A volume with what the viewer derives from it, made on the loading thread
/// so that a large file never holds the window: its histogram, the X-ray
/// line integral's reach, and its upload to the GPU.
pub(crate) struct Prepared {
    volume: Arc<Volume>,
    hist: Histogram,
    xray_max: f32,
    gpu: Option<voxray_core::Result<ViewRenderer>>,
    /// A bricked volume's level 0 (the volume above is its coarsest level).
    bricked: Option<[usize; 3]>,
}

impl Prepared {
    fn new(volume: Volume, view: &View, gpu: Option<Arc<voxray_gpu::GpuContext>>) -> Self {
        // The X-ray integral's range from a small render at the start view.
        let cam = ViewCamera::for_volume(&volume, view).camera(volume.box_size() * 0.5);
        let xray_max = voxray_cpu::CpuRenderer::new(&volume)
            .and_then(|r| r.line_integral_max(&RenderSettings::default(), &cam, 48, 48))
            .unwrap_or(1.0)
            .max(1e-6);
        let volume = Arc::new(volume);
        Prepared {
            hist: Histogram::of(&volume),
            gpu: gpu.map(|ctx| {
                voxray_gpu::GpuRenderer::new(ctx, volume.clone()).map(ViewRenderer::Dense)
            }),
            volume,
            xray_max,
            bricked: None,
        }
    }

    /// A bricked volume: its coarsest level in memory stands in for it
    /// where the viewer needs voxels at hand (the histogram, the value
    /// range, the X-ray integral's reach, the CPU renderer), stretched to
    /// level 0's box so that the camera frames the volume; the GPU draws
    /// the levels by depth.
    fn bricked(
        b: Bricked,
        view: &View,
        gpu: Option<Arc<voxray_gpu::GpuContext>>,
    ) -> voxray_core::Result<Self> {
        use voxray_core::bricks::BrickCache;
        let levels = b.source.levels().to_vec();
        let l0 = levels[0];
        let coarse = b.source.read_level(levels.len() - 1)?;
        let size = l0.box_size();
        let spacing = [0, 1, 2].map(|a| {
            let n = coarse.dims[a];
            if n > 1 {
                size.get(a) as f64 / (n - 1) as f64
            } else {
                coarse.spacing[a]
            }
        });
        let facts = voxray_core::bricks::facts_of(&*b.source)?;
        let proxy = Volume::new(b.source.name(), coarse.dims, spacing, coarse.data)?
            .with_statistics(facts.value_range, facts.threshold);
        let mut p = Prepared::new(proxy, view, None);
        p.bricked = Some(l0.dims);
        p.gpu = gpu.map(|ctx| {
            voxray_gpu::bricked::BrickedGpuRenderer::new(
                ctx,
                b.source.clone(),
                Arc::new(BrickCache::new(b.budget)),
                b.edge,
                Default::default(),
            )
            .map(|mut r| {
                r.set_upload_limit(Some(UPLOADS_PER_FRAME));
                ViewRenderer::Bricked(r, b.choice)
            })
        });
        if p.gpu.is_none() {
            return Err(voxray_core::Error::invalid(format!(
                "{}: a bricked view needs the GPU renderer (no wgpu device here)",
                b.source.name()
            )));
        }
        Ok(p)
    }
}

struct Shot {
    path: PathBuf,
    requested: bool,
    rx: Option<mpsc::Receiver<Arc<egui::ColorImage>>>,
    started: Instant,
    result: ShotResult,
}

/// Slider range of the window sliders.
const SLIDER_MAX: f32 = 1000.0;
/// How long after the last change the view counts as still moving.
const SETTLE: Duration = Duration::from_millis(250);

/// The viewer: an eframe app holding the volume, the settings its controls
/// edit, the trackball camera, and the GPU or CPU renderer that draws the view.
pub struct ViewerApp {
    volume: Arc<Volume>,
    /// Counts volumes loaded, so frames of an old one are never shown as new.
    generation: u64,
    hist: Histogram,
    /// Everything but the window, the transfer function and the isovalue,
    /// which the sliders and the editor hold.
    settings: RenderSettings,
    tf: TransferFunction,
    /// Colour X-ray, MIP and MinIP through the transfer function.
    colorize: bool,
    /// Min/Max slider positions (0..=1000) per mode.
    window_sliders: [(f32, f32); 5],
    iso_value: f32,
    /// The X-ray line integral's range at the default view (0 to 1.5× its maximum).
    xray_range: (f32, f32),
    initial_view: View,
    cam: ViewCamera,
    renderer: RendererKind,
    gpu: Option<GpuView>,
    gpu_error: Option<String>,
    cpu: CpuWorker,
    cpu_texture: Option<egui::TextureHandle>,
    /// The frame on screen and the one wanted.
    shown: Option<FrameKey>,
    frame_ms: f32,
    frames: u64,
    /// Full-quality frames finished so far (in the browser: seen completed).
    full_frames: u64,
    /// When the first full-quality frame was finished (seconds from the start).
    first_full_s: Option<f64>,
    started: Instant,
    /// The view's rectangle in points at the last frame, and points per pixel.
    view_rect: egui::Rect,
    pixels_per_point: f32,
    /// Where the step slider's rail is (points; the web tests click it).
    step_rect: egui::Rect,
    /// Where some menus and their items were at the last frame they were
    /// drawn (points; the web tests click them, as a page has no widget tree).
    widget_rects: std::collections::BTreeMap<&'static str, egui::Rect>,
    // Interaction.
    /// egui's clock (seconds) at the last change, and now: the input's time,
    /// so that tests, which step the clock, see the same settling as people.
    last_change: f64,
    now: f64,
    drag_last: Option<egui::Pos2>,
    /// Recent rotation steps of a drag: (time, world axis, degrees).
    drag_history: Vec<(f64, Vec3, f32)>,
    /// egui's clock at the previous `interact`: whether a drag's last step
    /// came in the frame just before its release.
    previous_interact: f64,
    spin: Option<Spin>,
    // Files and messages.
    loading: Option<Loading>,
    error: Option<String>,
    message: Option<String>,
    /// The file chooser and its folder (natively; a page has its file input).
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    dialog: Option<FileDialog>,
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    last_dir: PathBuf,
    tf_state: EditorState,
    show_tf: bool,
    shot: Option<Shot>,
    /// Frames of the UI painted since the last full-quality frame arrived.
    painted_since_full: u32,
    /// A bricked volume's level 0 (`self.volume` is its coarsest level).
    bricked: Option<[usize; 3]>,
    window_size: [f32; 2],
    /// Share of the view's pixels per axis while it moves, adapted so that a
    /// moving frame takes about `MOVING_FRAME_MS`.
    interactive_scale: f32,
}

/// What a frame may take while the view moves (about 10 frames per second
/// with the UI's own time on top).
const MOVING_FRAME_MS: f32 = 70.0;

fn mode_index(m: Mode) -> usize {
    match m {
        Mode::Xray => 0,
        Mode::Mip => 1,
        Mode::Minip => 2,
        Mode::Composite => 3,
        Mode::Iso => 4,
    }
}

/// The modes in menu and key order (keys 0–4).
pub const MODES: [(Mode, &str); 5] = [
    (Mode::Xray, "X-ray"),
    (Mode::Mip, "MIP"),
    (Mode::Minip, "MinIP"),
    (Mode::Composite, "Compositing"),
    (Mode::Iso, "Isosurface"),
];

impl ViewerApp {
    /// The app in eframe's creation context (its wgpu render state, when there
    /// is one, draws the GPU view).
    pub fn new(cc: &eframe::CreationContext<'_>, options: Options) -> Self {
        Self::with_render_state(&cc.egui_ctx, cc.wgpu_render_state.clone(), options)
    }

    /// As `new`, from the parts of a creation context (tests build it so).
    pub fn with_render_state(
        ctx: &egui::Context,
        render_state: Option<egui_wgpu::RenderState>,
        options: Options,
    ) -> Self {
        if options.screenshot.is_some() {
            // The editor must be inside the main window to be in its screenshot.
            ctx.set_embed_viewports(true);
        }
        let (gpu, gpu_error) = match render_state {
            Some(rs) => (Some(GpuView::new(rs)), None),
            None => (
                None,
                Some("no wgpu device: the GPU renderer is unavailable".to_string()),
            ),
        };
        let gpu_ctx = gpu.as_ref().map(|g| g.context());
        let mut start_error = None;
        let (first, loading) = match options.source {
            Source::Sample => (
                Prepared::new(voxray_core::sample::lobster(), &options.view, gpu_ctx),
                None,
            ),
            Source::Volume(v) => (Prepared::new(v, &options.view, gpu_ctx), None),
            Source::File(p) => (
                Prepared::new(voxray_core::sample::lobster(), &options.view, gpu_ctx),
                Some(p),
            ),
            Source::Bricked(b) => match Prepared::bricked(b, &options.view, gpu_ctx.clone()) {
                Ok(p) => (p, None),
                Err(e) => {
                    start_error = Some(e.to_string());
                    (
                        Prepared::new(voxray_core::sample::lobster(), &options.view, gpu_ctx),
                        None,
                    )
                }
            },
        };
        let volume = first.volume.clone();
        let mut app = ViewerApp {
            cpu: CpuWorker::new(volume.clone(), ctx.clone()),
            volume: volume.clone(),
            generation: 0,
            hist: Histogram::default(),
            tf: TransferFunction::resolve("grey").expect("grey preset"),
            colorize: false,
            window_sliders: [(0.0, SLIDER_MAX); 5],
            iso_value: 0.0,
            xray_range: (0.0, 1.0),
            initial_view: options.view,
            cam: ViewCamera::for_volume(&volume, &options.view),
            renderer: if gpu.is_some() {
                options.renderer
            } else {
                RendererKind::Cpu
            },
            gpu,
            gpu_error,
            cpu_texture: None,
            shown: None,
            frame_ms: 0.0,
            frames: 0,
            full_frames: 0,
            first_full_s: None,
            started: Instant::now(),
            view_rect: egui::Rect::NOTHING,
            pixels_per_point: 1.0,
            step_rect: egui::Rect::NOTHING,
            widget_rects: Default::default(),
            last_change: f64::NEG_INFINITY,
            now: 0.0,
            drag_last: None,
            drag_history: Vec::new(),
            spin: None,
            previous_interact: 0.0,
            loading: None,
            error: None,
            message: None,
            dialog: None,
            last_dir: std::env::current_dir().unwrap_or_else(|_| PathBuf::from(".")),
            tf_state: EditorState::default(),
            show_tf: options.tf_editor,
            shot: options.screenshot.map(|path| Shot {
                path,
                requested: false,
                rx: None,
                started: Instant::now(),
                result: Arc::new(Mutex::new(None)),
            }),
            painted_since_full: 0,
            bricked: None,
            window_size: options.window_size,
            interactive_scale: 0.5,
            settings: options.settings.clone(),
        };
        app.adopt_volume(first);
        app.apply_start_settings(&options.settings);
        if start_error.is_some() {
            app.error = start_error;
        }
        if let Some(p) = loading {
            #[cfg(not(target_arch = "wasm32"))]
            app.open(&p, ctx);
            #[cfg(target_arch = "wasm32")]
            {
                app.error = Some(format!(
                    "{}: a page cannot open a path; drop the file on the page or use File ▸ Open…",
                    p.display()
                ));
            }
        }
        app
    }

    /// Where `run` finds the screenshot's outcome.
    #[cfg(not(target_arch = "wasm32"))]
    pub(crate) fn shot_result(&self) -> Option<ShotResult> {
        self.shot.as_ref().map(|s| s.result.clone())
    }

    /// Makes a prepared volume the current one: its renderers, the sliders'
    /// ranges at their defaults, the histogram. The transfer function and
    /// the other settings stay as the user left them.
    fn adopt_volume(&mut self, p: Prepared) {
        self.generation += 1;
        self.bricked = p.bricked;
        let volume = p.volume;
        self.volume = volume.clone();
        self.hist = p.hist;
        self.cpu = CpuWorker::new(volume.clone(), self.cpu.ctx());
        self.cpu_texture = None;
        self.shown = None;
        let (lo, hi) = (volume.value_range().0 as f32, volume.value_range().1 as f32);
        self.iso_value = 0.5 * (lo + hi);
        self.xray_range = (0.0, 1.5 * p.xray_max);
        self.window_sliders = [(0.0, SLIDER_MAX); 5];
        // X-ray's default window reaches the largest line integral, as the CLI's does.
        self.window_sliders[0] = (0.0, (SLIDER_MAX / 1.5).round());
        match (&mut self.gpu, p.gpu) {
            (Some(g), Some(Ok(r))) => {
                g.set_renderer(r);
                self.gpu_error = None;
            }
            (Some(g), Some(Err(e))) => {
                g.clear_renderer();
                // The GPU crate's advice is the CLI's; here the CPU takes over.
                self.gpu_error = Some(
                    e.to_string()
                        .replace("; use --backend cpu", ": the CPU renderer draws it"),
                );
                self.renderer = RendererKind::Cpu;
            }
            _ => {}
        }
        self.cam = ViewCamera::for_volume(&volume, &self.initial_view);
        self.spin = None;
        self.touch();
    }

    /// The start's transfer function, window and isovalue (the CLI's options),
    /// applied once to the first volume.
    fn apply_start_settings(&mut self, initial: &RenderSettings) {
        if let Some(tf) = &initial.transfer_function {
            self.tf = tf.clone();
            self.colorize = !matches!(initial.mode, Mode::Composite | Mode::Iso);
        }
        let (lo, hi) = (
            self.volume.value_range().0 as f32,
            self.volume.value_range().1 as f32,
        );
        if let Some(v) = initial.iso_value {
            self.iso_value = v.clamp(lo, hi);
        }
        if let Some((wlo, whi)) = initial.window {
            let i = mode_index(initial.mode);
            let (rlo, rhi) = self.mode_range(initial.mode);
            let to = |v: f32| {
                ((v - rlo) / (rhi - rlo) * SLIDER_MAX)
                    .round()
                    .clamp(0.0, SLIDER_MAX)
            };
            self.window_sliders[i] = (to(wlo), to(whi));
        }
    }

    /// The value range the Min/Max sliders span in `mode`.
    fn mode_range(&self, mode: Mode) -> (f32, f32) {
        if mode == Mode::Xray {
            self.xray_range
        } else {
            let (lo, hi) = self.volume.value_range();
            (lo as f32, hi as f32)
        }
    }

    /// The current mode's window in data units.
    pub fn window(&self) -> (f32, f32) {
        let (lo, hi) = self.mode_range(self.settings.mode);
        let (a, b) = self.window_sliders[mode_index(self.settings.mode)];
        (
            lo + (hi - lo) * a / SLIDER_MAX,
            lo + (hi - lo) * b / SLIDER_MAX,
        )
    }

    /// The settings a full-quality frame is rendered with now.
    pub fn settings(&self) -> RenderSettings {
        let mode = self.settings.mode;
        let (a, b) = self.window();
        let mut s = self.settings.clone();
        // An empty window would hide everything; keep it a sliver wide.
        s.window = Some(if b > a {
            (a, b)
        } else {
            (a, a + (b - a).abs().max(1e-6))
        });
        s.transfer_function = match mode {
            Mode::Composite | Mode::Iso => Some(self.tf.clone()),
            _ if self.colorize => Some(self.tf.clone()),
            _ => None,
        };
        s.iso_value = Some(self.iso_value);
        s
    }

    /// The camera the view is rendered with now.
    pub fn camera(&self) -> Camera {
        self.cam.camera(self.volume.box_size() * 0.5)
    }
    /// The transfer function the editor holds (composite, iso, and colourised modes).
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }
    /// The raycaster drawing the view.
    pub fn renderer(&self) -> RendererKind {
        self.renderer
    }
    /// Whether the volume keeps turning after a fast release (`Spin`).
    pub fn spinning(&self) -> bool {
        self.spin.is_some()
    }
    /// The volume shown (the previous one while a new one loads).
    pub fn volume(&self) -> &Volume {
        &self.volume
    }
    /// The error on show (a file that could not be read, a failed frame), if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
    /// Whether a volume is being read in the background.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }
    /// A bricked view's last frame: the levels drawn (near to far) and the
    /// bricks still pending (None for a dense volume).
    pub fn bricks(&self) -> Option<(Vec<usize>, usize)> {
        self.gpu
            .as_ref()
            .and_then(|g| g.bricked())
            .map(|b| (b.bands.iter().map(|b| b.level).collect(), b.pending))
    }
    /// Milliseconds the last frame took to render.
    pub fn frame_ms(&self) -> f32 {
        self.frame_ms
    }
    /// Frames rendered and shown so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn touch(&mut self) {
        self.last_change = self.now;
    }

    fn moving(&self) -> bool {
        self.drag_last.is_some()
            || self.spin.is_some()
            || self.now - self.last_change < SETTLE.as_secs_f64()
    }

    /// Starts loading `path` in the background; the current volume stays until it is read.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open(&mut self, path: &Path, ctx: &egui::Context) {
        let p = path.to_path_buf();
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        self.spawn_load(path.display().to_string(), bytes, ctx, move |progress| {
            let options = voxray_core::formats::ReadOptions::default();
            voxray_core::formats::load_with(&p, &options, progress)
        });
        if let Some(dir) = path.parent() {
            if dir.is_dir() {
                self.last_dir = dir.to_path_buf();
            }
        }
    }

    /// Starts reading a volume file whose bytes are in memory (a file the
    /// page was given, or fetched), named `name` (its format is found from
    /// its first bytes, then its name: `crate::bytes::load_bytes`). The
    /// current volume stays until it is read.
    pub fn open_bytes(&mut self, name: &str, bytes: Vec<u8>, ctx: &egui::Context) {
        let n = name.to_string();
        self.spawn_load(name.to_string(), bytes.len() as u64, ctx, move |_| {
            crate::bytes::load_bytes(&n, bytes)
        });
    }

    /// Runs `load` and prepares its volume away from the UI: on a thread
    /// natively; in the browser as a later task of the page (after this
    /// frame, so that the status line says what is loading).
    fn spawn_load(
        &mut self,
        label: String,
        bytes: u64,
        ctx: &egui::Context,
        load: impl FnOnce(voxray_core::formats::Progress) -> voxray_core::Result<Volume>
            + Send
            + 'static,
    ) {
        let (tx, rx) = mpsc::channel();
        let repaint = ctx.clone();
        let view = self.initial_view;
        let gpu = self.gpu.as_ref().map(|g| g.context());
        let progress = Arc::new((AtomicU64::new(0), AtomicU64::new(0)));
        let report = progress.clone();
        let ping = ctx.clone();
        let work = move || {
            let on_progress = |done: u64, total: u64| {
                report.0.store(done, Ordering::Relaxed);
                report.1.store(total, Ordering::Relaxed);
                ping.request_repaint();
            };
            // A volume no renderer can take (a 2-D image, say) is refused
            // here, so the current one stays.
            let loaded = load(&on_progress).and_then(|v| {
                voxray_core::settings::check_volume(&v)?;
                Ok(Prepared::new(v, &view, gpu))
            });
            let _ = tx.send(loaded);
            repaint.request_repaint();
        };
        #[cfg(not(target_arch = "wasm32"))]
        std::thread::spawn(work);
        #[cfg(target_arch = "wasm32")]
        crate::web::later(work);
        self.loading = Some(Loading {
            label,
            bytes,
            started: Instant::now(),
            rx,
            progress,
        });
        self.error = None;
        ctx.request_repaint();
    }

    fn poll_loading(&mut self) {
        let Some(l) = &self.loading else { return };
        match l.rx.try_recv() {
            Ok(Ok(p)) => {
                self.loading = None;
                self.message = Some(format!("opened {}", p.volume.name));
                self.adopt_volume(p);
            }
            Ok(Err(e)) => {
                self.loading = None;
                self.error = Some(e.to_string());
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => {
                let p = l.label.clone();
                self.loading = None;
                self.error = Some(format!("{p}: the loader stopped unexpectedly"));
            }
        }
    }

    fn set_mode(&mut self, m: Mode) {
        if self.settings.mode != m {
            self.settings.mode = m;
            self.touch();
        }
    }

    fn reset_view(&mut self) {
        self.cam = ViewCamera::for_volume(&self.volume, &self.initial_view);
        self.spin = None;
        self.touch();
    }

    fn toggle_spin(&mut self) {
        self.spin = match self.spin {
            Some(_) => None,
            // Start about the screen's vertical axis.
            None => Some(Spin {
                axis: self.cam.base.up,
                speed: 45.0,
            }),
        };
        self.touch();
    }

    /// Saves a full-quality frame of the current view at `size` pixels.
    #[cfg(not(target_arch = "wasm32"))]
    fn save_image(&mut self, path: &Path, size: [u32; 2]) {
        let s = self.settings();
        let cam = self.camera();
        let result = match (self.renderer, &self.gpu) {
            (RendererKind::Gpu, Some(g)) => g.render_image(&s, &cam, size[0], size[1]),
            _ => match self.cpu.last_full() {
                Some(img) => Ok(img),
                None => Err(voxray_core::Error::invalid(
                    "no finished CPU frame yet; wait for it",
                )),
            },
        };
        match result.and_then(|img| img.save_png(path)) {
            Ok(()) => self.message = Some(format!("saved {}", path.display())),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// In the browser: downloads the view as `<volume>-<mode>.png`, the
    /// pixels on screen (a page cannot wait for a GPU read-back, so the
    /// canvas is captured and the view cut out of it).
    #[cfg(target_arch = "wasm32")]
    fn download_image(&mut self, ctx: &egui::Context) {
        let name = format!("{}-{}.png", self.volume.name, self.settings.mode.name());
        let rect = self.view_rect;
        let ppp = self.pixels_per_point;
        let repaint = ctx.clone();
        ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
            egui::ScreenshotCallback::new(move |img| {
                crate::web::download_view(&name, &img, rect, ppp);
                repaint.request_repaint();
            }),
        ));
        self.message = Some(format!(
            "saving {}-{}.png",
            self.volume.name,
            self.settings.mode.name()
        ));
    }

    /// A file chooser for `purpose`: natively the egui dialog; in the browser
    /// the page's file input (to open) or a download (to save).
    fn ask(&mut self, purpose: Purpose, name: &str, ctx: &egui::Context) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let _ = ctx;
            self.dialog = Some(FileDialog::new(purpose, &self.last_dir, name));
        }
        #[cfg(target_arch = "wasm32")]
        match purpose {
            Purpose::OpenVolume | Purpose::LoadTransferFunction => crate::web::pick_file(purpose),
            Purpose::SaveImage => self.download_image(ctx),
            Purpose::SaveTransferFunction => {
                let w = self.window();
                let json = self.tf.to_paraview_json((w.0 as f64, w.1 as f64));
                crate::web::download(name, "application/json", json.as_bytes());
                self.message = Some(format!("saved {name}"));
            }
        }
    }

    fn handle_keys(&mut self, ui: &egui::Ui, view_size: [u32; 2]) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        let keys = [Key::Num0, Key::Num1, Key::Num2, Key::Num3, Key::Num4];
        for (i, k) in keys.iter().enumerate() {
            if ui.input(|inp| inp.key_pressed(*k)) {
                self.set_mode(MODES[i].0);
            }
        }
        if ui.input(|i| i.key_pressed(Key::R)) {
            self.reset_view();
        }
        if ui.input(|i| i.key_pressed(Key::Space)) {
            self.toggle_spin();
        }
        if ui.input(|i| i.key_pressed(Key::S)) {
            #[cfg(not(target_arch = "wasm32"))]
            {
                let path = self.quick_save_path();
                self.save_image(&path, view_size);
            }
            #[cfg(target_arch = "wasm32")]
            {
                let _ = view_size;
                self.download_image(ui.ctx());
            }
        }
    }

    /// `<volume>-<mode>-N.png` in the last folder used, the first N not taken.
    #[cfg(not(target_arch = "wasm32"))]
    fn quick_save_path(&self) -> PathBuf {
        let stem = format!("{}-{}", self.volume.name, self.settings.mode.name());
        (1..)
            .map(|n| self.last_dir.join(format!("{stem}-{n}.png")))
            .find(|p| !p.exists())
            .expect("a free name")
    }

    fn menus(&mut self, ui: &mut egui::Ui) {
        // Only what is drawn this frame: a menu's items while it is open.
        self.widget_rects.clear();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                let ctx = ui.ctx().clone();
                if ui.button("Open…").clicked() {
                    self.ask(Purpose::OpenVolume, "", &ctx);
                    ui.close();
                }
                if ui.button("Save image…").clicked() {
                    let name = format!("{}-{}.png", self.volume.name, self.settings.mode.name());
                    self.ask(Purpose::SaveImage, &name, &ctx);
                    ui.close();
                }
                if ui.button("Load transfer function…").clicked() {
                    self.ask(Purpose::LoadTransferFunction, "", &ctx);
                    ui.close();
                }
                if ui.button("Save transfer function…").clicked() {
                    let name = format!("{}.json", self.tf.name.replace(' ', "_"));
                    self.ask(Purpose::SaveTransferFunction, &name, &ctx);
                    ui.close();
                }
                // A page is closed by its browser.
                #[cfg(not(target_arch = "wasm32"))]
                {
                    ui.separator();
                    if ui.button("Quit").clicked() {
                        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                }
            });
            ui.menu_button("Volume rendering", |ui| {
                for (i, (m, label)) in MODES.iter().enumerate() {
                    let r = ui.radio(self.settings.mode == *m, format!("{label}    {i}"));
                    // The accessible name is the label alone (tests and screen readers).
                    r.widget_info(|| {
                        egui::WidgetInfo::labeled(egui::Role::RadioButton, true, *label)
                    });
                    if r.clicked() {
                        self.set_mode(*m);
                        ui.close();
                    }
                }
            });
            let menu = ui.menu_button("Interpolation", |ui| {
                for (m, label) in [
                    (Interpolation::Nearest, "Nearest Neighbor"),
                    (Interpolation::Linear, "Linear"),
                ] {
                    let r = ui.radio(self.settings.interpolation == m, label);
                    self.widget_rects.insert(label, r.rect);
                    if r.clicked() {
                        self.settings.interpolation = m;
                        self.touch();
                        ui.close();
                    }
                }
            });
            self.widget_rects
                .insert("Interpolation", menu.response.rect);
            let menu = ui.menu_button("Renderer", |ui| {
                let gpu_ok = self.gpu.as_ref().is_some_and(|g| g.ready());
                let r = ui.add_enabled(
                    gpu_ok,
                    egui::RadioButton::new(self.renderer == RendererKind::Gpu, "GPU"),
                );
                self.widget_rects.insert("GPU", r.rect);
                if r.clicked() {
                    self.renderer = RendererKind::Gpu;
                    self.touch();
                    ui.close();
                }
                let r = ui.radio(self.renderer == RendererKind::Cpu, "CPU");
                self.widget_rects.insert("CPU", r.rect);
                if r.clicked() {
                    self.renderer = RendererKind::Cpu;
                    self.touch();
                    ui.close();
                }
            });
            self.widget_rects.insert("Renderer", menu.response.rect);
            ui.menu_button("View", |ui| {
                if ui
                    .checkbox(&mut self.show_tf, "Transfer function editor")
                    .clicked()
                {
                    ui.close();
                }
                if ui.button("Reset view    R").clicked() {
                    self.reset_view();
                    ui.close();
                }
                if ui.button("Start/stop spin    Space").clicked() {
                    self.toggle_spin();
                    ui.close();
                }
                let mut ortho = self.cam.base.projection == Projection::Orthographic;
                if ui.checkbox(&mut ortho, "Orthographic").changed() {
                    self.initial_view.projection = if ortho {
                        Projection::Orthographic
                    } else {
                        Projection::Perspective
                    };
                    let keep = self.cam;
                    let fresh = ViewCamera::for_volume(&self.volume, &self.initial_view);
                    self.cam = ViewCamera {
                        base: Camera {
                            projection: fresh.base.projection,
                            half_height: fresh.base.half_height,
                            ..keep.base
                        },
                        ..keep
                    };
                    self.touch();
                }
            });
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        let before = self.settings();
        let mode = self.settings.mode;
        ui.heading(MODES[mode_index(mode)].1);
        let step = ui.add(
            egui::Slider::new(&mut self.settings.step, 0.1..=5.0)
                .step_by(0.1)
                .text("Ray step size"),
        );
        // The rail: the first slider_width points of the widget.
        self.step_rect = egui::Rect::from_min_size(
            step.rect.min,
            egui::vec2(ui.spacing().slider_width, step.rect.height()),
        );
        let (rlo, rhi) = self.mode_range(mode);
        let data = |v: f32| rlo + (rhi - rlo) * v / SLIDER_MAX;
        let i = mode_index(mode);
        let (mut a, mut b) = self.window_sliders[i];
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(&mut a, 0.0..=SLIDER_MAX)
                    .step_by(1.0)
                    .text("Min"),
            );
            ui.label(format!("= {:.5}", data(a)));
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::Slider::new(&mut b, 0.0..=SLIDER_MAX)
                    .step_by(1.0)
                    .text("Max"),
            );
            ui.label(format!("= {:.5}", data(b)));
        });
        self.window_sliders[i] = (a, b);
        let (lo, hi) = (
            self.volume.value_range().0 as f32,
            self.volume.value_range().1 as f32,
        );
        if mode == Mode::Iso {
            ui.add(egui::Slider::new(&mut self.iso_value, lo..=hi.max(lo + 1e-6)).text("Isovalue"));
        }
        if mode == Mode::Composite {
            ui.add(
                egui::Slider::new(&mut self.settings.alpha_exponent, 0.1..=10.0)
                    .logarithmic(true)
                    .text("Alpha exponent"),
            );
            ui.checkbox(&mut self.settings.opacity_correction, "Opacity correction");
            ui.checkbox(&mut self.settings.shade, "Shading");
        }
        if matches!(mode, Mode::Xray | Mode::Mip | Mode::Minip) {
            ui.checkbox(&mut self.colorize, "Colour by transfer function");
        }
        let mut jitter = self.settings.jitter.is_some();
        if ui.checkbox(&mut jitter, "Jitter").changed() {
            self.settings.jitter = jitter.then_some(1);
        }
        if (mode == Mode::Composite && self.settings.shade) || mode == Mode::Iso {
            ui.separator();
            ui.label("Phong");
            let p = &mut self.settings.phong;
            ui.add(egui::Slider::new(&mut p.ambient, 0.0..=1.0).text("Ambient"));
            ui.add(egui::Slider::new(&mut p.diffuse, 0.0..=1.0).text("Diffuse"));
            ui.add(egui::Slider::new(&mut p.specular, 0.0..=1.0).text("Specular"));
            ui.add(egui::Slider::new(&mut p.shininess, 1.0..=128.0).text("Shininess"));
        }
        ui.separator();
        ui.horizontal(|ui| {
            ui.label("Background");
            ui.color_edit_button_rgb(&mut self.settings.background);
        });
        if ui.button("Transfer function…").clicked() {
            self.show_tf = true;
        }
        if self.settings() != before {
            self.touch();
        }
    }

    fn status(&self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            let v = &self.volume;
            match self.bricked {
                Some([x, y, z]) => {
                    ui.label(format!("{} · {x}×{y}×{z} · bricked", v.name));
                }
                None => {
                    let [x, y, z] = v.dims;
                    let [sx, sy, sz] = v.spacing;
                    ui.label(format!("{} · {x}×{y}×{z} · spacing {sx}×{sy}×{sz}", v.name));
                }
            }
            ui.separator();
            let who = match (self.renderer, &self.gpu) {
                (RendererKind::Gpu, Some(g)) => format!("GPU: {}", g.describe()),
                _ if cfg!(target_arch = "wasm32") => match self.cpu.threads() {
                    1 => "CPU: 1 thread (WebAssembly)".to_string(),
                    n => format!("CPU: {n} web workers (WebAssembly)"),
                },
                _ => format!("CPU: {} threads", self.cpu.threads()),
            };
            ui.label(who);
            ui.separator();
            ui.label(format!("{:.1} ms per frame", self.frame_ms));
            if let Some(st) = self.gpu.as_ref().and_then(|g| g.bricked()) {
                if self.renderer == RendererKind::Gpu {
                    ui.separator();
                    let levels: Vec<String> =
                        st.bands.iter().map(|b| b.level.to_string()).collect();
                    ui.label(format!("level {}", levels.join("/")));
                    if st.pending > 0 {
                        ui.spinner();
                        ui.label(format!("{} bricks pending", st.pending));
                    } else {
                        ui.label(format!("{} bricks", st.resident));
                    }
                }
            }
            if let Some(l) = &self.loading {
                ui.separator();
                let (done, total) = (
                    l.progress.0.load(Ordering::Relaxed),
                    l.progress.1.load(Ordering::Relaxed),
                );
                if total > 0 {
                    // The reader says how far it is: a real progress bar.
                    ui.add(
                        egui::ProgressBar::new((done as f32 / total as f32).clamp(0.0, 1.0))
                            .desired_width(120.0)
                            .show_percentage(),
                    );
                } else {
                    ui.spinner();
                }
                ui.label(format!(
                    "loading {} ({:.1} MB) … {:.1} s",
                    l.label,
                    l.bytes as f64 / 1e6,
                    l.started.elapsed().as_secs_f32()
                ));
            }
            if self.renderer == RendererKind::Cpu && self.cpu.busy() {
                ui.separator();
                ui.spinner();
                ui.label("rendering on the CPU…");
            }
            if let Some(e) = &self.error {
                ui.separator();
                ui.colored_label(egui::Color32::from_rgb(255, 110, 100), e);
            } else if let Some(m) = &self.message {
                ui.separator();
                ui.label(m);
            }
            if let Some(e) = &self.gpu_error {
                ui.separator();
                ui.colored_label(egui::Color32::from_rgb(255, 190, 90), e);
            }
        });
    }

    /// Turns, zooms and pans from the pointer over the view.
    fn interact(&mut self, ui: &egui::Ui, resp: &egui::Response) {
        let rect = resp.rect;
        let now = ui.input(|i| i.time);
        let shift = ui.input(|i| i.modifiers.shift);
        if resp.is_pointer_button_down_on() && ui.input(|i| i.pointer.any_pressed()) {
            // Any click stops a spin.
            self.spin = None;
        }
        let centre = self.volume.box_size() * 0.5;
        if let Some(pos) = resp.interact_pointer_pos() {
            let delta = resp.drag_delta();
            if resp.dragged_by(PointerButton::Primary) && !shift {
                let prev = self.drag_last.unwrap_or(pos - delta);
                let (w, h) = (rect.width(), rect.height());
                let a = trackball::sphere_point(prev.x - rect.left(), prev.y - rect.top(), w, h);
                let b = trackball::sphere_point(pos.x - rect.left(), pos.y - rect.top(), w, h);
                if let Some((axis, deg)) = trackball::arc(a, b) {
                    let world = self.cam.to_world(axis);
                    self.cam.turn(centre, world, deg);
                    self.drag_history.push((now, world, deg));
                    self.touch();
                }
                self.drag_last = Some(pos);
            } else if resp.dragged_by(PointerButton::Secondary) {
                if delta.y != 0.0 {
                    self.cam.zoom_by((-delta.y * 0.01).exp());
                    self.touch();
                }
                self.drag_last = Some(pos);
            } else if resp.dragged_by(PointerButton::Middle)
                || (resp.dragged_by(PointerButton::Primary) && shift)
            {
                if delta != egui::Vec2::ZERO {
                    self.cam.pan(centre, delta.x, delta.y, rect.height());
                    self.touch();
                }
                self.drag_last = Some(pos);
            }
        }
        if resp.drag_stopped() {
            // A fast release leaves the volume spinning at the release speed:
            // the pointer moved within the last 0.1 s, or (where frames come
            // slower than that: the page's CPU renderer, a software GPU) in
            // the frame just before, if that was at most 0.35 s ago.
            let moved_last_frame = self
                .drag_history
                .last()
                .is_some_and(|(t, _, _)| *t == self.previous_interact && now - t <= 0.35);
            let since = match self.drag_history.last() {
                Some((t, _, _)) if moved_last_frame => t - 0.1,
                _ => now - 0.1,
            };
            let recent: Vec<_> = self
                .drag_history
                .iter()
                .filter(|(t, _, _)| *t >= since)
                .collect();
            if let (Some(first), Some(last)) = (recent.first(), recent.last()) {
                let span = (now - first.0).max(1.0 / 60.0) as f32;
                let deg: f32 = recent.iter().map(|(_, _, d)| d).sum();
                let speed = deg / span;
                if speed > SPIN_THRESHOLD {
                    self.spin = Some(Spin {
                        axis: last.1,
                        speed,
                    });
                }
            }
            self.drag_history.clear();
            self.drag_last = None;
            self.touch();
        }
        if !resp.dragged() && self.drag_last.is_some() && !ui.input(|i| i.pointer.any_down()) {
            self.drag_last = None;
            self.drag_history.clear();
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.cam.zoom_by((scroll * 0.0015).exp());
                self.touch();
            }
        }
        self.previous_interact = now;
        if let Some(s) = self.spin {
            let dt = ui.input(|i| i.stable_dt).min(0.1);
            self.cam.turn(centre, s.axis, s.speed * dt);
            self.touch();
            ui.ctx().request_repaint();
        }
    }

    /// Renders the view if what it shows has changed, and draws the frame.
    fn view(&mut self, ui: &mut egui::Ui) -> [u32; 2] {
        let (resp, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
        resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Volume view"));
        self.interact(ui, &resp);
        let rect = resp.rect;
        let ppp = ui.ctx().pixels_per_point();
        self.view_rect = rect;
        self.pixels_per_point = ppp;
        let full = [
            ((rect.width() * ppp).round() as u32).max(1),
            ((rect.height() * ppp).round() as u32).max(1),
        ];
        let moving = self.moving();
        // While the view moves: fewer pixels and a longer step keep it
        // interactive; the full-quality frame follows when it stops.
        let scale = if moving { self.interactive_scale } else { 1.0 };
        let size = full.map(|v| ((v as f32 * scale).round() as u32).max(1));
        let mut settings = self.settings();
        if moving {
            settings.step = (settings.step * 2.0).min(5.0);
        }
        let key = FrameKey {
            generation: self.generation,
            renderer: self.renderer,
            settings: settings.clone(),
            camera: self.camera(),
            size,
            full: !moving,
        };
        let camera = key.camera;
        match self.renderer {
            RendererKind::Gpu => {
                if self.shown.as_ref() != Some(&key) {
                    if let Some(g) = &mut self.gpu {
                        match g.render(&settings, &camera, size, key.full) {
                            Ok(ms) => {
                                // A bricked view with bricks still pending is
                                // drawn again; only the converged frame counts
                                // as the full-quality one.
                                let converged = g.bricked().is_none_or(|b| b.pending == 0);
                                // Natively the time is known now; in the
                                // browser it comes with the frame's completion.
                                match ms {
                                    Some(ms) => {
                                        self.frame_ms = ms;
                                        if key.full {
                                            if converged {
                                                self.count_full();
                                            }
                                        } else {
                                            self.adapt_scale(ms);
                                        }
                                    }
                                    // Come back to see the completion (`gpu_completions`).
                                    None => {
                                        ui.ctx().request_repaint_after(Duration::from_millis(5))
                                    }
                                }
                                self.frames += 1;
                                if !converged {
                                    // Bricks are still coming: the same view is drawn
                                    // again next frame, with more of them.
                                    ui.ctx().request_repaint();
                                } else {
                                    if key.full {
                                        self.painted_since_full = 0;
                                    }
                                    self.shown = Some(key);
                                }
                            }
                            Err(e) => {
                                self.error = Some(e.to_string());
                                self.shown = Some(key);
                            }
                        }
                    }
                }
                if let Some(id) = self.gpu.as_ref().and_then(|g| g.texture_id()) {
                    painter.image(
                        id,
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        egui::Color32::WHITE,
                    );
                }
            }
            RendererKind::Cpu => {
                if let Some(done) = self.cpu.poll() {
                    match done.result {
                        Ok(img) => {
                            let rgb = img.to_rgb8();
                            let ci = egui::ColorImage::from_rgb(
                                [img.width as usize, img.height as usize],
                                &rgb,
                            );
                            match &mut self.cpu_texture {
                                Some(t) => t.set(ci, egui::TextureOptions::LINEAR),
                                None => {
                                    self.cpu_texture = Some(ui.ctx().load_texture(
                                        "cpu frame",
                                        ci,
                                        egui::TextureOptions::LINEAR,
                                    ))
                                }
                            }
                            self.frame_ms = done.ms;
                            if done.key.full {
                                self.count_full();
                            } else {
                                self.adapt_scale(done.ms);
                            }
                            self.frames += 1;
                            if done.key.full {
                                self.painted_since_full = 0;
                            }
                            self.shown = Some(done.key);
                        }
                        Err(e) => self.error = Some(e.to_string()),
                    }
                }
                if self.shown.as_ref() != Some(&key) {
                    self.cpu.request(key, settings, camera, size);
                }
                if let Some(t) = &self.cpu_texture {
                    painter.image(
                        t.id(),
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        egui::Color32::WHITE,
                    );
                }
            }
        }
        if moving {
            ui.ctx().request_repaint_after(Duration::from_millis(30));
        }
        full
    }

    /// A full-quality frame is finished.
    fn count_full(&mut self) {
        self.full_frames += 1;
        if self.first_full_s.is_none() {
            self.first_full_s = Some(self.started.elapsed().as_secs_f64());
            #[cfg(target_arch = "wasm32")]
            crate::web::first_full_frame();
        }
    }

    /// In the browser: the GPU frames whose completion came since the last UI frame.
    #[cfg(target_arch = "wasm32")]
    fn gpu_completions(&mut self, ctx: &egui::Context) {
        let Some(g) = &mut self.gpu else { return };
        let done = g.finished();
        let pending = g.pending();
        for (full, ms) in done {
            self.frame_ms = ms;
            if full {
                self.count_full();
            } else {
                self.adapt_scale(ms);
            }
        }
        if pending {
            ctx.request_repaint_after(Duration::from_millis(5));
        }
    }

    /// What the page's tests read (`window.voxray_state()` in the browser):
    /// the settings, the frames, the messages and where the view is.
    pub fn state_json(&self) -> serde_json::Value {
        let s = self.settings();
        let cam = self.camera();
        let v = &self.volume;
        let r = self.view_rect;
        serde_json::json!({
            "mode": s.mode.name(),
            "mode_index": mode_index(s.mode),
            "step": s.step,
            "interpolation": s.interpolation.name(),
            "window": s.window.map(|(a, b)| [a, b]),
            "iso_value": s.iso_value,
            "shade": s.shade,
            "transfer_function": self.tf.name,
            "renderer": match self.renderer { RendererKind::Gpu => "gpu", RendererKind::Cpu => "cpu" },
            "gpu": self.gpu.as_ref().map(|g| g.describe()),
            "gpu_filter": self.gpu.as_ref().map(|g| {
                let c = g.context();
                if c.hw_filter { "texture unit" } else { "shader" }
            }),
            "gpu_texture_blocks": self.gpu.as_ref().map(|g| g.context().texture_blocks),
            "gpu_ready": self.gpu.as_ref().is_some_and(|g| g.ready()),
            "cpu_threads": self.cpu.threads(),
            "gpu_error": self.gpu_error,
            "volume": { "name": v.name, "dims": v.dims, "spacing": v.spacing },
            "frames": self.frames,
            "full_frames": self.full_frames,
            "shown_full": self.shown.as_ref().is_some_and(|k| k.full),
            // The last frame's pixels: smaller than the view's while it moves.
            "shown_size": self.shown.as_ref().map(|k| k.size),
            "interactive_scale": self.interactive_scale,
            "first_full_s": self.first_full_s,
            "frame_ms": self.frame_ms,
            "moving": self.moving(),
            "bricks_pending": self.bricks().map(|b| b.1),
            "spinning": self.spin.is_some(),
            "loading": self.loading.as_ref().map(|l| l.label.clone()),
            "error": self.error,
            "message": self.message,
            "tf_editor": self.show_tf,
            "camera": {
                "eye": [cam.eye.x, cam.eye.y, cam.eye.z],
                "forward": [cam.forward.x, cam.forward.y, cam.forward.z],
                "up": [cam.up.x, cam.up.y, cam.up.z],
                "half_height": cam.half_height,
            },
            "view": {
                "x": r.left(), "y": r.top(), "width": r.width(), "height": r.height(),
                "pixels_per_point": self.pixels_per_point,
            },
            "step_slider": {
                "x": self.step_rect.left(), "y": self.step_rect.top(),
                "width": self.step_rect.width(), "height": self.step_rect.height(),
            },
            "widgets": self.widget_rects.iter().map(|(k, r)| {
                (k.to_string(), serde_json::json!({
                    "x": r.left(), "y": r.top(), "width": r.width(), "height": r.height(),
                }))
            }).collect::<serde_json::Map<_, _>>(),
        })
    }

    /// Cost goes with the pixel count: scale each axis by the square root of
    /// the time ratio, damped, within limits that keep the picture readable.
    fn adapt_scale(&mut self, ms: f32) {
        if ms > 0.0 {
            let ideal = self.interactive_scale * (MOVING_FRAME_MS / ms).sqrt();
            self.interactive_scale = (0.5 * (self.interactive_scale + ideal)).clamp(0.15, 0.75);
        }
    }

    fn tf_editor(&mut self, ctx: &egui::Context) {
        if !self.show_tf {
            return;
        }
        let window = self.window();
        let mut changed = false;
        let mut request = None;
        let mut close = false;
        let mut body = |ui: &mut egui::Ui| {
            let (c, r) = tfedit::editor(ui, &mut self.tf, &self.hist, window, &mut self.tf_state);
            changed |= c;
            request = request.or(r);
        };
        if ctx.embed_viewports() {
            // No second native window here (tests, --screenshot): a window
            // inside the main one, at the lower left, over the controls' free space.
            let [_, h] = self.window_size;
            egui::Window::new("Transfer function")
                .default_size([520.0, 300.0])
                .default_pos([8.0, (h - 370.0).max(30.0)])
                .collapsible(false)
                .show(ctx, |ui| {
                    body(ui);
                    close |= ui.button("Close").clicked();
                });
        } else {
            let builder = egui::ViewportBuilder::default()
                .with_title("voxray: transfer function")
                .with_inner_size([560.0, 330.0]);
            ctx.show_viewport_immediate(
                egui::ViewportId::from_hash_of("transfer function"),
                builder,
                |ui, _class| {
                    egui::CentralPanel::default().show(ui, |ui| body(ui));
                    close |= ui.input(|i| i.viewport().close_requested());
                },
            );
        }
        if close {
            self.show_tf = false;
        }
        if changed {
            self.touch();
        }
        match request {
            Some(tfedit::Request::Load) => self.ask(Purpose::LoadTransferFunction, "", ctx),
            Some(tfedit::Request::Save) => {
                let name = format!("{}.json", self.tf.name.replace(' ', "_"));
                self.ask(Purpose::SaveTransferFunction, &name, ctx)
            }
            None => {}
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn dialogs(&mut self, ctx: &egui::Context, view_size: [u32; 2]) {
        let Some(d) = &mut self.dialog else { return };
        let mut open = true;
        let purpose = d.purpose;
        let chosen = d.show(ctx, &mut open);
        if !open {
            self.dialog = None;
        }
        let Some(path) = chosen else { return };
        if let Some(dir) = path.parent() {
            if dir.is_dir() {
                self.last_dir = dir.to_path_buf();
            }
        }
        match purpose {
            Purpose::OpenVolume => self.open(&path, ctx),
            Purpose::SaveImage => self.save_image(&path, view_size),
            Purpose::LoadTransferFunction => match TransferFunction::load_paraview(&path, None) {
                Ok(tf) => {
                    self.tf = tf;
                    self.tf_state.selected_color = None;
                    self.message = Some(format!("loaded {}", path.display()));
                    self.touch();
                }
                Err(e) => self.error = Some(e.to_string()),
            },
            Purpose::SaveTransferFunction => {
                let w = self.window();
                match self.tf.save_paraview(&path, (w.0 as f64, w.1 as f64)) {
                    Ok(()) => self.message = Some(format!("saved {}", path.display())),
                    Err(e) => self.error = Some(e.to_string()),
                }
            }
        }
    }

    /// In the browser: files read, fetched or failed since the last frame.
    #[cfg(target_arch = "wasm32")]
    fn web_events(&mut self, ctx: &egui::Context) {
        for event in crate::web::take_events() {
            match event {
                crate::web::Event::Reading(label) => {
                    self.error = None;
                    self.message = Some(format!("reading {label} …"));
                }
                crate::web::Event::Volume { name, bytes } => self.open_bytes(&name, bytes, ctx),
                crate::web::Event::TransferFunction { name, text } => {
                    match TransferFunction::parse_paraview(&text, None) {
                        Ok(tf) => {
                            self.tf = tf;
                            self.tf_state.selected_color = None;
                            self.message = Some(format!("loaded {name}"));
                            self.touch();
                        }
                        Err(e) => self.error = Some(format!("{name}: {e}")),
                    }
                }
                crate::web::Event::Failed(e) => self.error = Some(e),
                crate::web::Event::Message(m) => self.message = Some(m),
            }
        }
    }

    fn screenshot(&mut self, ui: &egui::Ui) {
        let full_on_screen = self.shown.as_ref().is_some_and(|k| k.full) && self.loading.is_none();
        let settled = self.painted_since_full >= 2 && !self.moving();
        let Some(shot) = &mut self.shot else { return };
        if !shot.requested {
            if shot.started.elapsed() > Duration::from_secs(120) {
                *shot.result.lock().unwrap() =
                    Some(Err("no full-quality frame within 120 s".into()));
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            } else if full_on_screen && settled {
                shot.requested = true;
                let (tx, rx) = mpsc::channel();
                shot.rx = Some(rx);
                let repaint = ui.ctx().clone();
                ui.ctx()
                    .send_viewport_cmd(egui::ViewportCommand::Screenshot(
                        egui::ScreenshotCallback::new(move |img| {
                            let _ = tx.send(img);
                            repaint.request_repaint();
                        }),
                    ));
            }
            ui.ctx().request_repaint();
            return;
        }
        let image = shot.rx.as_ref().and_then(|rx| rx.try_recv().ok());
        if let Some(img) = image {
            let [w, h] = img.size;
            let rgba: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
            let r = voxray_core::image::write_png_rgba8(&shot.path, w as u32, h as u32, &rgba)
                .map_err(|e| e.to_string());
            *shot.result.lock().unwrap() = Some(r);
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        } else {
            ui.ctx().request_repaint();
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.now = ui.input(|i| i.time);
        self.poll_loading();
        // Files dropped on the window open like File ▸ Open.
        #[cfg(not(target_arch = "wasm32"))]
        {
            let dropped: Vec<PathBuf> = ui.input(|i| {
                i.raw
                    .dropped_files
                    .iter()
                    .map(|f| f.path().to_path_buf())
                    .collect()
            });
            if let Some(p) = dropped.first() {
                self.open(p, &ui.ctx().clone());
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            // The page reads a dropped file asynchronously: it arrives as a web event.
            let dropped = ui.input(|i| i.raw.dropped_files.clone());
            match dropped.as_slice() {
                [] => {}
                [one] => crate::web::read_dropped(one.clone()),
                many => {
                    self.error = Some(format!(
                        "{} files dropped: the page opens one file at a time (a DICOM series or an OME-Zarr folder cannot be opened in a page: make one file of it with voxray convert)",
                        many.len()
                    ))
                }
            }
            let ctx = ui.ctx().clone();
            self.web_events(&ctx);
            self.gpu_completions(&ctx);
        }
        let mut view_size = [512, 512];
        egui::Panel::top("menu").show(ui, |ui| self.menus(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status(ui));
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(290.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::CentralPanel::default()
            .frame(egui::Frame::NONE)
            .show(ui, |ui| view_size = self.view(ui));
        self.handle_keys(ui, view_size);
        let ctx = ui.ctx().clone();
        self.tf_editor(&ctx);
        #[cfg(not(target_arch = "wasm32"))]
        self.dialogs(&ctx, view_size);
        self.painted_since_full = self.painted_since_full.saturating_add(1);
        self.screenshot(ui);
        #[cfg(target_arch = "wasm32")]
        crate::web::publish_state(self.state_json());
    }
}
