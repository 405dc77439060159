//! Choosing the renderer: `--backend cpu|gpu|auto`.

use crate::args::Backend;
use voxray_core::Result;
use voxray_gpu::GpuContext;

pub enum Chosen {
    Cpu,
    Gpu(GpuContext),
}

/// `gpu` fails with the reason when there is no adapter; `auto` falls back
/// to the CPU and says so (and which adapter it uses) on stderr.
pub fn choose(backend: Backend, quiet: bool) -> Result<Chosen> {
    match backend {
        Backend::Cpu => Ok(Chosen::Cpu),
        Backend::Gpu => Ok(Chosen::Gpu(GpuContext::new()?)),
        Backend::Auto => match GpuContext::new() {
            Ok(ctx) => {
                if !quiet {
                    eprintln!("voxray: rendering on the GPU: {}", ctx.describe());
                }
                Ok(Chosen::Gpu(ctx))
            }
            Err(e) => {
                if !quiet {
                    eprintln!("voxray: rendering on the CPU ({e})");
                }
                Ok(Chosen::Cpu)
            }
        },
    }
}
