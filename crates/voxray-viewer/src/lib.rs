//! voxray-viewer: explore a volume by hand. An eframe/egui window whose view
//! is drawn by the GPU raycaster into a texture (or by the CPU raycaster on
//! a background thread), with menus and sliders for every rendering setting,
//! a transfer-function editor in its own viewport, and a virtual trackball.
//! `voxray view` runs it; the tests drive it through egui_kittest. The same
//! app compiles to WebAssembly (`web`, built by scripts/build-web.sh): a page
//! on WebGPU or WebGL2, with the CPU renderer single-threaded beside it.

#![warn(missing_docs)]

pub mod app;
pub mod bytes;
pub mod cut;
mod files;
mod frames;
mod loading;
pub mod model;
mod motion;
pub mod picking;
pub mod tfedit;
pub mod trackball;
#[cfg(target_arch = "wasm32")]
pub mod web;
#[cfg(target_arch = "wasm32")]
pub mod workers;

pub use app::{Bricked, Options, RendererKind, Source, ViewerApp, MODES};
pub use model::{Cut, ViewModel};

use std::sync::Arc;
#[cfg(not(target_arch = "wasm32"))]
use voxray_core::{Error, Result};

/// How the viewer's wgpu device is made: as voxray-gpu asks for one (float
/// filtering, the adapter's limits), by eframe on an adapter that can draw
/// into the window.
pub fn wgpu_setup() -> egui_wgpu::WgpuSetup {
    wgpu_setup_on(None)
}

/// `wgpu_setup` on the given backends (None: `WGPU_BACKEND`, else every
/// backend; in the browser WebGPU where it offers an adapter, else WebGL2).
pub fn wgpu_setup_on(backends: Option<voxray_gpu::wgpu::Backends>) -> egui_wgpu::WgpuSetup {
    let mut setup = egui_wgpu::WgpuSetupCreateNew {
        device_descriptor: Arc::new(voxray_gpu::GpuContext::device_descriptor),
        ..egui_wgpu::WgpuSetupCreateNew::without_display_handle()
    };
    if let Some(b) = backends {
        setup.instance_descriptor.backends = b;
    }
    egui_wgpu::WgpuSetup::CreateNew(setup)
}

/// Opens the window and runs until it closes. With `options.screenshot`, it
/// closes itself after saving the first full-quality frame, and says whether
/// that worked. (In the browser: `web::start`.)
#[cfg(not(target_arch = "wasm32"))]
pub fn run(options: Options) -> Result<()> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("voxray")
            .with_inner_size(options.window_size)
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: wgpu_setup(),
            ..Default::default()
        },
        // Screenshots and tests want the same picture every run.
        persist_window: false,
        ..Default::default()
    };
    let wants_shot = options.screenshot.is_some();
    let result: Arc<std::sync::Mutex<Option<app::ShotResult>>> = Default::default();
    let slot = result.clone();
    eframe::run_native(
        "voxray",
        native,
        Box::new(move |cc| {
            let app = ViewerApp::new(cc, options);
            *slot.lock().unwrap() = app.shot_result();
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| Error::invalid(format!("cannot open the viewer window: {e}")))?;
    if wants_shot {
        let shot = result.lock().unwrap().clone();
        let outcome = shot.and_then(|s| s.lock().unwrap().clone());
        return match outcome {
            Some(Ok(())) => Ok(()),
            Some(Err(e)) => Err(Error::invalid(format!("screenshot failed: {e}"))),
            None => Err(Error::invalid(
                "the window closed before the screenshot was taken",
            )),
        };
    }
    Ok(())
}
