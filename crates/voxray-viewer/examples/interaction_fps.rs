//! Frames per second while the view spins (the reduced-quality frames), and
//! the time of the full-quality frame after it stops, with the real wgpu
//! rendering of egui_kittest (lavapipe here). For the README's figures:
//!   cargo run --release -p voxray-viewer --example interaction_fps [MODE] [BRICKED.ome.zarr]
//! MODE: 0–4 as the viewer's keys (default 3, compositing with shading).
//! With an OME-Zarr folder: the bricked view of it (`voxray view --bricked`,
//! bricks of 64³, a 4 GiB budget), the time until every brick is up after
//! the stop, and the process's peak memory.

use egui_kittest::Harness;
use std::time::Instant;
use voxray_core::{RenderSettings, View};
use voxray_viewer::{Options, ViewerApp, MODES};

fn main() {
    let mode: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3);
    let zarr = std::env::args().nth(2);
    // The window `voxray view` opens by default: a 512×512 view and the panels.
    let size = [812.0, 576.0];
    let source = match &zarr {
        Some(p) => voxray_viewer::Source::Bricked(voxray_viewer::Bricked {
            source: std::sync::Arc::new(
                voxray_core::bricks::ZarrSource::open(std::path::Path::new(p), &Default::default())
                    .expect("an OME-Zarr folder"),
            ),
            edge: voxray_core::bricks::BRICK,
            budget: 4 << 30,
            choice: voxray_core::bricks::LevelChoice::default(),
        }),
        None => voxray_viewer::Source::Sample,
    };
    let options = Options {
        source,
        settings: RenderSettings {
            mode: MODES[mode].0,
            transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
            window: Some((40.0, 255.0)),
            // VOXRAY_SHADE=0: without shading.
            shade: std::env::var("VOXRAY_SHADE").as_deref() != Ok("0"),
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
    let levels_moving = h.state().bricks().map(|b| b.0);
    h.key_press(egui::Key::Space);
    let start = Instant::now();
    h.run_steps(30);
    // A bricked view goes on until every brick is up.
    let mut frames = 30;
    while h.state().bricks().is_some_and(|b| b.1 > 0) && frames < 2000 {
        h.step();
        frames += 1;
    }
    let _ = h.render();
    let settle = start.elapsed().as_secs_f64();
    if let Some((levels, pending)) = h.state().bricks() {
        let peak = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("VmHWM"))
                    .map(|l| l.split_whitespace().nth(1).unwrap_or("0").to_string())
            })
            .unwrap_or_default();
        println!(
            "bricked: levels {levels_moving:?} while spinning, {levels:?} at rest after {frames} frames ({pending} pending); peak memory {peak} KiB"
        );
    }
    println!(
        "{}: while spinning {:.1} ms per frame of which {render_ms:.1} ms the raycast ({:.1} fps, UI included); stopping and refining: {:.0} ms",
        MODES[mode].1,
        spin * 1e3,
        1.0 / spin,
        settle * 1e3
    );
}
