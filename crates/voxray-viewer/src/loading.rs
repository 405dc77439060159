//! Loading volumes away from the UI: what to open, and a volume with what
//! the viewer derives from it (histogram, X-ray reach, GPU upload), made on a
//! loading thread (in the browser, a later task of the page) so that a large
//! file never holds the window.

use crate::frames::{ViewRenderer, UPLOADS_PER_FRAME};
use crate::tfedit::Histogram;
use crate::trackball::ViewCamera;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use voxray_core::{RenderSettings, View, Volume};
use web_time::Instant;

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

/// A volume with what the viewer derives from it, made on the loading thread
/// so that a large file never holds the window: its histogram, the X-ray
/// line integral's reach, and its upload to the GPU.
pub(crate) struct Prepared {
    pub(crate) volume: Arc<Volume>,
    pub(crate) hist: Histogram,
    pub(crate) xray_max: f32,
    pub(crate) gpu: Option<voxray_core::Result<ViewRenderer>>,
    /// A bricked volume's level 0 (the volume above is its coarsest level).
    pub(crate) bricked: Option<[usize; 3]>,
    /// Several channels on the volume's grid, mixed by both renderers.
    pub(crate) channels: Option<Arc<voxray_core::channels::Channels>>,
}

impl Prepared {
    pub(crate) fn new(volume: Volume, view: &View, gpu: Option<Arc<voxray_gpu::GpuContext>>) -> Self {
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
            channels: None,
        }
    }

    /// The same volume with `channels` (channel 0 being it) mixed in.
    pub(crate) fn with_channels(mut self, channels: Option<Arc<voxray_core::channels::Channels>>) -> Self {
        if let (Some(ch), Some(Ok(ViewRenderer::Dense(r)))) = (&channels, &mut self.gpu) {
            if let Err(e) = r.set_channels(ch.clone()) {
                self.gpu = Some(Err(e));
            }
        }
        self.channels = channels;
        self
    }

    /// A bricked volume: its coarsest level in memory stands in for it
    /// where the viewer needs voxels at hand (the histogram, the value
    /// range, the X-ray integral's reach, the CPU renderer), stretched to
    /// level 0's box so that the camera frames the volume; the GPU draws
    /// the levels by depth.
    pub(crate) fn bricked(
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

/// A volume being read in the background.
pub(crate) struct Loading {
    /// What is being read: a path, or in the browser a file's name or a URL.
    pub(crate) label: String,
    pub(crate) bytes: u64,
    pub(crate) started: Instant,
    rx: mpsc::Receiver<voxray_core::Result<Prepared>>,
    /// The reader's progress (done, total; total 0 while unknown), in its units.
    progress: Arc<(AtomicU64, AtomicU64)>,
}

impl Loading {
    /// Runs `load` and prepares its volume for `view` (and the GPU, when
    /// given) away from the UI: on a thread natively; in the browser as a
    /// later task of the page (after this frame, so that the status line
    /// says what is loading).
    pub(crate) fn start(
        label: String,
        bytes: u64,
        ctx: &egui::Context,
        view: View,
        gpu: Option<Arc<voxray_gpu::GpuContext>>,
        load: impl FnOnce(voxray_core::formats::Progress) -> voxray_core::Result<Volume>
            + Send
            + 'static,
    ) -> Self {
        let (tx, rx) = mpsc::channel();
        let repaint = ctx.clone();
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
        ctx.request_repaint();
        Loading {
            label,
            bytes,
            started: Instant::now(),
            rx,
            progress,
        }
    }

    /// The prepared volume or the error, once the loader is done.
    pub(crate) fn poll(&self) -> Option<Result<Prepared, String>> {
        match self.rx.try_recv() {
            Ok(Ok(p)) => Some(Ok(p)),
            Ok(Err(e)) => Some(Err(e.to_string())),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(format!(
                "{}: the loader stopped unexpectedly",
                self.label
            ))),
        }
    }

    /// The reader's progress: (done, total), total 0 while unknown.
    pub(crate) fn progress(&self) -> (u64, u64) {
        (
            self.progress.0.load(Ordering::Relaxed),
            self.progress.1.load(Ordering::Relaxed),
        )
    }
}
