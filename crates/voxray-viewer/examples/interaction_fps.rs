//! Frames per second while the view spins (the reduced-quality frames), and
//! the time of the full-quality frame after it stops, with the real wgpu
//! rendering of egui_kittest (lavapipe here). For the README's figures:
//!   cargo run --release -p voxray-viewer --example interaction_fps [MODE]
//! MODE: 0–4 as the viewer's keys (default 3, compositing with shading).

use egui_kittest::Harness;
use std::time::Instant;
use voxray_core::{RenderSettings, View};
use voxray_viewer::{Options, ViewerApp, MODES};

fn main() {
    let mode: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3);
    // The window `voxray view` opens by default: a 512×512 view and the panels.
    let size = [812.0, 576.0];
    let options = Options {
        settings: RenderSettings {
            mode: MODES[mode].0,
            transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
            window: Some((40.0, 255.0)),
            shade: true,
            ..Default::default()
        },
        view: View {
            azimuth: 30.0,
            elevation: 30.0,
            zoom: 1.3,
            ..View::default()
        },
        window_size: size,
        ..Options::default()
    };
    let mut h = Harness::builder()
        .with_size(size)
        .with_step_dt(1.0 / 60.0)
        .wgpu_setup(voxray_viewer::wgpu_setup())
        .build_eframe(move |cc| ViewerApp::new(cc, options));
    h.run_steps(30);
    h.key_press(egui::Key::Space);
    h.run_steps(5);
    let n = 40;
    let start = Instant::now();
    let mut render_ms = 0.0;
    for _ in 0..n {
        h.step();
        render_ms += h.state().frame_ms() as f64 / n as f64;
        // egui_kittest paints only when asked; a window paints every frame.
        let _ = h.render();
    }
    let spin = start.elapsed().as_secs_f64() / n as f64;
    h.key_press(egui::Key::Space);
    let start = Instant::now();
    h.run_steps(30);
    let _ = h.render();
    let settle = start.elapsed().as_secs_f64();
    println!(
        "{}: while spinning {:.1} ms per frame of which {render_ms:.1} ms the raycast ({:.1} fps, UI included); stopping and refining: {:.0} ms",
        MODES[mode].1,
        spin * 1e3,
        1.0 / spin,
        settle * 1e3
    );
}
