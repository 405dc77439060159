//! One interface for every renderer: a renderer holds its volume (and, on
//! the GPU, the uploaded copy) and renders frames of it, so the CLI, the
//! study, the gallery, the viewer and the Python package drive the CPU and
//! the GPU through the same calls.

use crate::{Camera, Image, RenderSettings, Result, Volume};
use std::sync::atomic::{AtomicBool, Ordering};

/// Counts from one frame, for benchmarks (the CPU's; the GPU reports none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Rays that met the box.
    pub rays: u64,
    /// Samples the rays span from entry to exit at this step (what a renderer
    /// without early termination or skipping would take).
    pub samples: u64,
    /// Samples actually read from the volume.
    pub evaluated: u64,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.rays += o.rays;
        self.samples += o.samples;
        self.evaluated += o.evaluated;
    }
}

/// One rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The rendered pixels.
    pub image: Image,
    /// The CPU's sample counts; None where the renderer does not count.
    pub stats: Option<Stats>,
}

/// What the CPU and GPU renderers both offer.
pub trait Renderer: Send + Sync {
    /// The volume this renderer renders.
    fn volume(&self) -> &Volume;
    /// One frame: `settings` resolved against the volume, seen through
    /// `camera`, `width`×`height` pixels (all checked by
    /// `RenderSettings::resolve_frame`).
    fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Frame>;
    /// The same with `progress(done, total)` called as work finishes (the
    /// CPU reports tiles; renderers that cannot report call it at the end).
    fn render_with_progress(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<Frame> {
        let frame = self.render(settings, camera, width, height)?;
        progress(1, 1);
        Ok(frame)
    }
    /// The same, giving up with `Error::Cancelled` once `cancel` is set
    /// (another thread sets it: a Ctrl-C, a newer frame). The CPU looks at it
    /// before each tile; renderers that cannot stop midway (a GPU frame is
    /// short) look before the frame.
    fn render_cancellable(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        if cancel.load(Ordering::Relaxed) {
            return Err(crate::Error::Cancelled);
        }
        self.render_with_progress(settings, camera, width, height, progress)
    }
    /// Which renderer, in words ("CPU, 2 threads", "GPU: llvmpipe (Vulkan)").
    fn describe(&self) -> String;
}
