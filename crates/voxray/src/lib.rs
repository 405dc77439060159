//! voxray: a fast and correct volume renderer for scalar 3-D data (CT and
//! MRI scans, microscopy stacks, simulation fields). This crate is the one to
//! embed: the data model ([`Volume`], [`RenderSettings`], [`Camera`], the
//! readers in [`formats`]) and both raycasters behind one [`Renderer`]
//! interface, chosen by [`Backend`].
//!
//! A volume made from a `Vec<f32>`, rendered on the CPU:
//!
//! ```
//! use voxray::{Backend, Camera, Mode, RenderSettings, View, Volume, VoxelData};
//! let n = 32;
//! let ball: Vec<f32> = (0..n * n * n)
//!     .map(|i| [i % n, i / n % n, i / (n * n)].iter().map(|&c| (c as f32 - 15.5).powi(2)).sum::<f32>())
//!     .map(|r2| (100.0 - r2).max(0.0))
//!     .collect();
//! let volume = Volume::new("ball", [n, n, n], [1.0; 3], VoxelData::F32(ball.into()))?;
//! let renderer = voxray::renderer(Backend::Cpu, volume.into())?;
//! let camera = Camera::for_volume(renderer.volume(), &View::default(), 1.0)?;
//! let frame = renderer.render(&RenderSettings::new(Mode::Mip), &camera, 64, 64)?;
//! assert!(frame.image.get(32, 32)[0] > 0.9 && frame.image.get(0, 0)[3] == 0.0);
//! # Ok::<(), voxray::Error>(())
//! ```

#![warn(missing_docs)]

use std::sync::Arc;

pub mod options;

pub use voxray_core::*;
pub use voxray_cpu::CpuRenderer;
/// Sort-last frames: a volume rendered in parts, the partials merged (`voxray_cpu::part`).
pub use voxray_cpu::part;
pub use voxray_gpu::{GpuContext, GpuOptions, GpuRenderer, Stage};

/// Which raycaster renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Backend {
    /// The CPU reference raycaster (rayon).
    Cpu,
    /// The GPU raycaster (wgpu: Vulkan, Metal, DX12 or GL; software drivers included).
    Gpu,
    /// The GPU when an adapter exists, else the CPU.
    #[default]
    Auto,
}

impl Backend {
    /// The backend named `s` (`cpu`, `gpu`, `auto`), in any case; None for any other word.
    pub fn parse(s: &str) -> Option<Backend> {
        Some(match s.to_ascii_lowercase().as_str() {
            "cpu" => Backend::Cpu,
            "gpu" => Backend::Gpu,
            "auto" => Backend::Auto,
            _ => return None,
        })
    }
}

/// What `choose` picked: the CPU, or a GPU context (shared by the renderers
/// made on it).
#[derive(Clone)]
pub enum Chosen {
    /// The CPU raycaster.
    Cpu,
    /// The GPU raycaster on this context.
    Gpu(Arc<GpuContext>),
}

impl Chosen {
    /// A renderer of `volume` on what was chosen (the GPU uploads it once).
    pub fn renderer(&self, volume: Arc<Volume>) -> Result<Box<dyn Renderer>> {
        Ok(match self {
            Chosen::Cpu => Box::new(CpuRenderer::new(volume)?),
            Chosen::Gpu(ctx) => Box::new(GpuRenderer::new(ctx.clone(), volume)?),
        })
    }

    /// `renderer`, mixing `channels` (channel 0 being `volume`) when given.
    pub fn renderer_with_channels(
        &self,
        volume: Arc<Volume>,
        channels: Option<Arc<voxray_core::channels::Channels>>,
    ) -> Result<Box<dyn Renderer>> {
        let Some(ch) = channels else {
            return self.renderer(volume);
        };
        Ok(match self {
            Chosen::Cpu => {
                let mut r = CpuRenderer::new(volume)?;
                r.set_channels(ch)?;
                Box::new(r)
            }
            Chosen::Gpu(ctx) => {
                let mut r = GpuRenderer::new(ctx.clone(), volume)?;
                r.set_channels(ch)?;
                Box::new(r)
            }
        })
    }
}

/// `Gpu` fails with the reason when there is no adapter; `Auto` falls back
/// to the CPU, and `note` hears which was chosen and why.
pub fn choose(backend: Backend, note: &dyn Fn(&str)) -> Result<Chosen> {
    match backend {
        Backend::Cpu => Ok(Chosen::Cpu),
        Backend::Gpu => Ok(Chosen::Gpu(Arc::new(GpuContext::new()?))),
        Backend::Auto => match GpuContext::new() {
            Ok(ctx) => {
                note(&format!("rendering on the GPU: {}", ctx.describe()));
                Ok(Chosen::Gpu(Arc::new(ctx)))
            }
            Err(e) => {
                note(&format!("rendering on the CPU ({e})"));
                Ok(Chosen::Cpu)
            }
        },
    }
}

/// A renderer of `volume` on `backend` (for several volumes on one GPU, keep
/// the `Chosen` of `choose` and make each renderer from it).
pub fn renderer(backend: Backend, volume: Arc<Volume>) -> Result<Box<dyn Renderer>> {
    choose(backend, &|_| {})?.renderer(volume)
}
