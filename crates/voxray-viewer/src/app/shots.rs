//! Pictures of the view: File ▸ Save image and the S key (a full-quality
//! frame at the view's size; in the browser a download of the pixels on
//! screen), and `--screenshot` (the whole window after the first
//! full-quality frame, then quit).

use super::{ShotResult, ViewerApp};
#[cfg(not(target_arch = "wasm32"))]
use crate::model::RendererKind;
#[cfg(not(target_arch = "wasm32"))]
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;
use web_time::Instant;

/// A `--screenshot` on its way.
pub(super) struct Shot {
    pub(super) path: std::path::PathBuf,
    pub(super) requested: bool,
    pub(super) rx: Option<mpsc::Receiver<Arc<egui::ColorImage>>>,
    pub(super) started: Instant,
    pub(super) result: ShotResult,
}


impl Shot {
    pub(super) fn new(path: std::path::PathBuf) -> Self {
        Shot {
            path,
            requested: false,
            rx: None,
            started: Instant::now(),
            result: Arc::new(std::sync::Mutex::new(None)),
        }
    }
}

/// Frames of a turntable the viewer exports (`voxray_core::animation`).
#[cfg(not(target_arch = "wasm32"))]
pub const TURNTABLE_FRAMES: usize = 72;

/// A turntable on its way: the frames' cameras, the next one, and where
/// they go. One frame is rendered per UI frame, so the window stays alive and
/// the status line shows the progress.
#[cfg(not(target_arch = "wasm32"))]
pub(super) struct TurntableExport {
    writer: voxray_core::animation::Writer,
    cameras: Vec<voxray_core::Camera>,
    next: usize,
    settings: voxray_core::RenderSettings,
    size: [u32; 2],
    /// The CPU's renderer (the GPU view's draws otherwise).
    cpu: Option<voxray_cpu::CpuRenderer>,
    path: PathBuf,
}

#[cfg(not(target_arch = "wasm32"))]
impl TurntableExport {
    pub(super) fn progress(&self) -> (usize, usize) {
        (self.next, self.cameras.len())
    }
}

impl ViewerApp {
    /// Starts exporting a turntable of the current view to `path`: a full
    /// turn about the screen's vertical axis through the volume's centre,
    /// `TURNTABLE_FRAMES` frames at the view's size and full quality.
    #[cfg(not(target_arch = "wasm32"))]
    pub(super) fn start_turntable(&mut self, path: &Path, size: [u32; 2]) {
        let cam = self.model.camera();
        let centre = self.model.centre();
        let n = TURNTABLE_FRAMES;
        let cameras = (0..n)
            .map(|i| cam.rotate_about(centre, cam.up, 360.0 * i as f32 / n as f32))
            .collect();
        let cpu = match (self.model.renderer, &self.gpu) {
            (RendererKind::Gpu, Some(g)) if g.ready() => None,
            _ => match voxray_cpu::CpuRenderer::new(self.model.volume.clone()) {
                Ok(r) => Some(r),
                Err(e) => {
                    self.error = Some(e.to_string());
                    return;
                }
            },
        };
        match voxray_core::animation::Writer::create(path, size[0], size[1], n, 24.0) {
            Ok(writer) => {
                self.turntable = Some(TurntableExport {
                    writer,
                    cameras,
                    next: 0,
                    settings: self.model.settings(),
                    size,
                    cpu,
                    path: path.to_path_buf(),
                });
                self.error = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Renders and writes the turntable's next frame, if one is on its way.
    #[cfg(not(target_arch = "wasm32"))]
    pub(super) fn turntable_step(&mut self, ctx: &egui::Context) {
        let Some(t) = &mut self.turntable else { return };
        let cam = t.cameras[t.next];
        let [w, h] = t.size;
        let frame = match (&t.cpu, &self.gpu) {
            (Some(r), _) => r.render(&t.settings, &cam, w, h).map(|f| f.image),
            (None, Some(g)) => g.render_image(&t.settings, &cam, w, h),
            (None, None) => Err(voxray_core::Error::invalid("no renderer for the turntable")),
        };
        let pushed = frame.and_then(|img| t.writer.push(&img));
        t.next += 1;
        let done = t.next == t.cameras.len();
        match pushed {
            Err(e) => {
                self.error = Some(format!("turntable: {e}"));
                self.turntable = None;
            }
            Ok(()) if done => {
                let t = self.turntable.take().expect("a turntable");
                let path = t.path.clone();
                match t.writer.finish() {
                    Ok(files) => {
                        self.message = Some(match files.as_slice() {
                            [one] => format!("exported {}", one.display()),
                            many => format!("exported {} frames as {} …", many.len(), many[0].display()),
                        })
                    }
                    Err(e) => self.error = Some(format!("{}: {e}", path.display())),
                }
            }
            Ok(()) => ctx.request_repaint(),
        }
    }

    /// Saves a full-quality frame of the current view at `size` pixels.
    #[cfg(not(target_arch = "wasm32"))]
    pub(super) fn save_image(&mut self, path: &Path, size: [u32; 2]) {
        let s = self.model.settings();
        let cam = self.model.camera();
        let result = match (self.model.renderer, &self.gpu) {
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
    pub(super) fn download_image(&mut self, ctx: &egui::Context) {
        let name = format!("{}-{}.png", self.model.volume.name, self.model.settings.mode.name());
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
            self.model.volume.name,
            self.model.settings.mode.name()
        ));
    }

    /// `<volume>-<mode>-N.png` in the last folder used, the first N not taken.
    #[cfg(not(target_arch = "wasm32"))]
    pub(super) fn quick_save_path(&self) -> PathBuf {
        let stem = format!("{}-{}", self.model.volume.name, self.model.settings.mode.name());
        (1..)
            .map(|n| self.last_dir.join(format!("{stem}-{n}.png")))
            .find(|p| !p.exists())
            .expect("a free name")
    }

    pub(super) fn screenshot(&mut self, ui: &egui::Ui) {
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
