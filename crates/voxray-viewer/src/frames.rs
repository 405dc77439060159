//! Where the view's frames come from: the GPU raycaster drawing into a
//! texture that egui shows (no read-back), or the CPU raycaster on a
//! background thread whose last finished frame stays on screen.

use crate::app::RendererKind;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Instant;
use voxray_core::{Camera, Image, RenderSettings, Result, Volume};
use voxray_gpu::{wgpu, GpuContext, GpuRenderer};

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

pub struct GpuView {
    state: egui_wgpu::RenderState,
    /// Made once per viewer on eframe's device, shared with the renderers.
    ctx: Arc<GpuContext>,
    renderer: Option<GpuRenderer>,
    texture: Option<wgpu::Texture>,
    texture_id: Option<egui::TextureId>,
}

impl GpuView {
    pub fn new(state: egui_wgpu::RenderState) -> Self {
        let ctx = Arc::new(GpuContext::from_device(
            &state.adapter,
            state.device.clone(),
            state.queue.clone(),
        ));
        GpuView {
            state,
            ctx,
            renderer: None,
            texture: None,
            texture_id: None,
        }
    }

    /// The context, for uploading a volume on another thread.
    pub fn context(&self) -> Arc<GpuContext> {
        self.ctx.clone()
    }

    /// The renderer of a volume uploaded with `context()`.
    pub fn set_renderer(&mut self, r: GpuRenderer) {
        self.renderer = Some(r);
    }

    pub fn clear_renderer(&mut self) {
        self.renderer = None;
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

    /// Renders into the view's texture; returns the milliseconds the GPU took.
    pub fn render(&mut self, s: &RenderSettings, cam: &Camera, size: [u32; 2]) -> Result<f32> {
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
        r.render_to_texture(s, cam, texture)?;
        // Wait for the frame, so that the status line's time is the GPU's
        // (an Err, not a panic, when the device is lost).
        self.ctx.wait()?;
        let ms = start.elapsed().as_secs_f32() * 1e3;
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

    /// A full frame read back, for saving.
    pub fn render_image(&self, s: &RenderSettings, cam: &Camera, w: u32, h: u32) -> Result<Image> {
        match &self.renderer {
            Some(r) => r.render(s, cam, w, h),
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

/// The CPU raycaster on its own thread: one frame at a time; while it works,
/// only the newest request waits.
pub struct CpuWorker {
    ctx: egui::Context,
    tx: mpsc::Sender<Job>,
    rx: mpsc::Receiver<Done>,
    busy: bool,
    /// The key of the job in flight, and of the newest waiting one.
    in_flight: Option<FrameKey>,
    pending: Option<Job>,
    last_full: Option<Image>,
}

impl CpuWorker {
    pub fn new(volume: Arc<Volume>, ctx: egui::Context) -> Self {
        let (tx, jobs) = mpsc::channel::<Job>();
        let (done, rx) = mpsc::channel();
        let repaint = ctx.clone();
        std::thread::spawn(move || {
            let renderer = voxray_cpu::CpuRenderer::new(volume);
            for job in jobs {
                let start = Instant::now();
                let result = match &renderer {
                    Ok(renderer) => renderer
                        .render(&job.settings, &job.camera, job.size[0], job.size[1])
                        .map(|r| r.image),
                    Err(e) => Err(voxray_core::Error::invalid(e.to_string())),
                };
                let ms = start.elapsed().as_secs_f32() * 1e3;
                if done
                    .send(Done {
                        key: job.key,
                        result,
                        ms,
                    })
                    .is_err()
                {
                    break;
                }
                repaint.request_repaint();
            }
        });
        CpuWorker {
            ctx,
            tx,
            rx,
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
        if self.busy {
            self.pending = Some(job);
        } else {
            self.send(job);
        }
    }

    fn send(&mut self, job: Job) {
        self.in_flight = Some(job.key.clone());
        self.busy = self.tx.send(job).is_ok();
    }

    /// A finished frame, if one came.
    pub fn poll(&mut self) -> Option<Done> {
        let done = self.rx.try_recv().ok()?;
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

    pub fn last_full(&self) -> Option<Image> {
        self.last_full.clone()
    }
}
