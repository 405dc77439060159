//! The viewer app: a `ViewModel` (what is shown and how), the `Motion` of
//! the pointer, the renderers that draw frames, and the UI around them, each
//! part in its own file: `panels` (menus, controls, status line), `view` (the
//! frames), `shots` (saving pictures), `state` (what tests read), here the
//! app itself, opening files and its dialogs.

mod panels;
mod shots;
mod state;
mod view;

use crate::cut::CutHandles;
use crate::picking::Picker;
use crate::files::{FileDialog, Purpose};
use crate::frames::{CpuWorker, FrameKey, GpuView};
pub use crate::loading::{Bricked, Source};
use crate::loading::{Loading, Prepared};
use crate::model::ViewModel;
pub use crate::model::{RendererKind, MODES};
use crate::motion::Motion;
use crate::tfedit::{self, EditorState};
use egui::Key;
#[cfg(not(target_arch = "wasm32"))]
use std::path::Path;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use voxray_core::{Camera, RenderSettings, TransferFunction, View, Volume};
use web_time::Instant;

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
    /// Channels beyond the first volume's (`voxray view --channel`, `--labels`),
    /// on its grid, channel 0 being it: mixed in one ray, shown and hidden
    /// in the Channels panel. For the first volume only.
    pub channels: Option<Arc<voxray_core::channels::Channels>>,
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
            channels: None,
        }
    }
}

/// The outcome of `--screenshot`, handed back to `run`.
pub type ShotResult = Arc<Mutex<Option<Result<(), String>>>>;

/// The viewer: an eframe app holding the view model, the pointer's motion,
/// and the GPU or CPU renderer that draws the view.
pub struct ViewerApp {
    model: ViewModel,
    motion: Motion,
    /// The clip plane's and crop box's handles over the view.
    cut_handles: CutHandles,
    /// The pick under the pointer and the pinned markers.
    picker: Picker,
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
    shot: Option<shots::Shot>,
    /// A turntable being exported, a frame per UI frame.
    #[cfg(not(target_arch = "wasm32"))]
    turntable: Option<shots::TurntableExport>,
    /// Frames of the UI painted since the last full-quality frame arrived.
    painted_since_full: u32,
    window_size: [f32; 2],
    /// Share of the view's pixels per axis while it moves, adapted so that a
    /// moving frame takes about `MOVING_FRAME_MS`.
    interactive_scale: f32,
}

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
            Source::Volume(v) => (
                Prepared::new(v, &options.view, gpu_ctx).with_channels(options.channels.clone()),
                None,
            ),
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
        let renderer = if gpu.is_some() {
            options.renderer
        } else {
            RendererKind::Cpu
        };
        let mut app = ViewerApp {
            cpu: CpuWorker::new(volume.clone(), None, ctx.clone()),
            model: ViewModel::new(volume, options.view, options.settings.clone(), renderer),
            motion: Motion::default(),
            cut_handles: CutHandles::default(),
            picker: Picker::default(),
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
            loading: None,
            error: None,
            message: None,
            dialog: None,
            last_dir: std::env::current_dir().unwrap_or_else(|_| PathBuf::from(".")),
            tf_state: EditorState::default(),
            show_tf: options.tf_editor,
            shot: options.screenshot.map(shots::Shot::new),
            #[cfg(not(target_arch = "wasm32"))]
            turntable: None,
            painted_since_full: 0,
            window_size: options.window_size,
            interactive_scale: 0.5,
        };
        app.adopt_volume(first);
        app.model.apply_start_settings(&options.settings);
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

    /// Makes a prepared volume the current one: its renderers, the model's
    /// sliders at their defaults, the histogram.
    fn adopt_volume(&mut self, p: Prepared) {
        let volume = p.volume;
        self.cpu = CpuWorker::new(volume.clone(), p.channels.clone(), self.cpu.ctx());
        self.cpu_texture = None;
        self.shown = None;
        self.model.adopt(volume, p.hist, p.xray_max, p.bricked);
        self.model.set_channels(p.channels);
        self.picker = Picker::default();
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
                self.model.renderer = RendererKind::Cpu;
            }
            _ => {}
        }
        self.motion.spin = None;
    }

    /// The view model: what is shown and with which settings.
    pub fn model(&self) -> &ViewModel {
        &self.model
    }
    /// The current mode's window in data units.
    pub fn window(&self) -> (f32, f32) {
        self.model.window()
    }
    /// The settings a full-quality frame is rendered with now.
    pub fn settings(&self) -> RenderSettings {
        self.model.settings()
    }
    /// The camera the view is rendered with now.
    pub fn camera(&self) -> Camera {
        self.model.camera()
    }
    /// The transfer function the editor holds (composite, iso, and colourised modes).
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.model.tf
    }
    /// The raycaster drawing the view.
    pub fn renderer(&self) -> RendererKind {
        self.model.renderer
    }
    /// Whether the volume keeps turning after a fast release (`Spin`).
    pub fn spinning(&self) -> bool {
        self.motion.spin.is_some()
    }
    /// The volume shown (the previous one while a new one loads).
    pub fn volume(&self) -> &Volume {
        &self.model.volume
    }
    /// The error on show (a file that could not be read, a failed frame), if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
    /// A turntable export's progress: (frames written, frames), while one runs.
    pub fn turntable_progress(&self) -> Option<(usize, usize)> {
        #[cfg(not(target_arch = "wasm32"))]
        return self.turntable.as_ref().map(|t| t.progress());
        #[cfg(target_arch = "wasm32")]
        None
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
    /// What lies under the pointer (`voxray_cpu::pick`), while it hovers the view.
    pub fn hover_pick(&self) -> Option<&voxray_cpu::pick::Pick> {
        self.picker.hover()
    }
    /// The markers pinned by clicks, oldest first.
    pub fn markers(&self) -> &[voxray_cpu::pick::Pick] {
        self.picker.markers()
    }
    /// Where the cut's handles were drawn at the last frame (points), by
    /// name ("clip plane", "clip plane normal", "crop x min", ...).
    pub fn cut_handles(&self) -> Vec<(&'static str, egui::Pos2)> {
        self.cut_handles.shown()
    }

    fn moving(&self) -> bool {
        self.motion.moving(&self.model)
    }

    fn reset_view(&mut self) {
        self.model.reset_view();
        self.motion.spin = None;
    }

    fn toggle_spin(&mut self) {
        self.motion.toggle_spin(&mut self.model);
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

    /// Reads a volume away from the UI (`Loading::start`); the current one
    /// stays until it is read.
    fn spawn_load(
        &mut self,
        label: String,
        bytes: u64,
        ctx: &egui::Context,
        load: impl FnOnce(voxray_core::formats::Progress) -> voxray_core::Result<Volume>
            + Send
            + 'static,
    ) {
        let gpu = self.gpu.as_ref().map(|g| g.context());
        self.loading = Some(Loading::start(label, bytes, ctx, self.model.initial_view, gpu, load));
        self.error = None;
    }

    fn poll_loading(&mut self) {
        let Some(l) = &self.loading else { return };
        match l.poll() {
            Some(Ok(p)) => {
                self.loading = None;
                self.message = Some(format!("opened {}", p.volume.name));
                self.adopt_volume(p);
            }
            Some(Err(e)) => {
                self.loading = None;
                self.error = Some(e);
            }
            None => {}
        }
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
            // The menu has no such item in a page (`voxray render --turntable` makes one).
            Purpose::SaveTurntable => {}
            Purpose::SaveTransferFunction => {
                let w = self.model.window();
                let json = self.model.tf.to_paraview_json((w.0 as f64, w.1 as f64));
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
                self.model.set_mode(MODES[i].0);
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

    fn tf_editor(&mut self, ctx: &egui::Context) {
        if !self.show_tf {
            return;
        }
        let window = self.model.window();
        let mut changed = false;
        let mut request = None;
        let mut close = false;
        let mut body = |ui: &mut egui::Ui| {
            let (c, r) = tfedit::editor(ui, &mut self.model.tf, &self.model.hist, window, &mut self.tf_state);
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
            self.model.touch();
        }
        match request {
            Some(tfedit::Request::Load) => self.ask(Purpose::LoadTransferFunction, "", ctx),
            Some(tfedit::Request::Save) => {
                let name = format!("{}.json", self.model.tf.name.replace(' ', "_"));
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
            Purpose::SaveTurntable => self.start_turntable(&path, view_size),
            Purpose::LoadTransferFunction => match TransferFunction::load_paraview(&path, None) {
                Ok(tf) => {
                    self.model.tf = tf;
                    self.tf_state.selected_color = None;
                    self.message = Some(format!("loaded {}", path.display()));
                    self.model.touch();
                }
                Err(e) => self.error = Some(e.to_string()),
            },
            Purpose::SaveTransferFunction => {
                let w = self.model.window();
                match self.model.tf.save_paraview(&path, (w.0 as f64, w.1 as f64)) {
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
                            self.model.tf = tf;
                            self.tf_state.selected_color = None;
                            self.message = Some(format!("loaded {name}"));
                            self.model.touch();
                        }
                        Err(e) => self.error = Some(format!("{name}: {e}")),
                    }
                }
                crate::web::Event::Failed(e) => self.error = Some(e),
                crate::web::Event::Message(m) => self.message = Some(m),
            }
        }
    }

}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.model.now = ui.input(|i| i.time);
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
        self.turntable_step(&ctx);
        #[cfg(not(target_arch = "wasm32"))]
        self.dialogs(&ctx, view_size);
        self.painted_since_full = self.painted_since_full.saturating_add(1);
        self.screenshot(ui);
        #[cfg(target_arch = "wasm32")]
        crate::web::publish_state(self.state_json());
    }
}
