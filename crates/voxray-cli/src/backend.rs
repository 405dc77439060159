//! Choosing the renderer: `--backend cpu|gpu|auto` (the library's
//! `voxray::choose`, saying on stderr what `auto` chose unless quiet).

use crate::args::Backend;
use voxray_core::Result;

pub use voxray::Chosen;

/// `gpu` fails with the reason when there is no adapter; `auto` falls back
/// to the CPU and says so (and which adapter it uses) on stderr.
pub fn choose(backend: Backend, quiet: bool) -> Result<Chosen> {
    let backend = match backend {
        Backend::Cpu => voxray::Backend::Cpu,
        Backend::Gpu => voxray::Backend::Gpu,
        Backend::Auto => voxray::Backend::Auto,
    };
    voxray::choose(backend, &|note| {
        if !quiet {
            eprintln!("voxray: {note}");
        }
    })
}
