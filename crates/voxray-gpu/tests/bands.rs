//! The bricked GPU raycaster with levels by depth (bands) and bounded
//! uploads: a banded frame stays within the parity tolerance of the CPU's
//! banded frame in every mode; a deep constant slab crossed by three levels
//! keeps its opacity and line integral; with an upload limit the first
//! frame draws the pending bricks from the coarsest level (no holes) and
//! the next frames refine it to the unlimited frame's bytes.

use std::sync::Arc;
use voxray_core::bricks::{BrickCache, LevelChoice, VolumeSource};
use voxray_core::{Camera, Mode, RenderSettings, View, Volume};
use voxray_cpu::bricked::BrickedRenderer;
mod common;
use common::{bits, diff, settings, shader_context};
use voxray_gpu::bricked::{BrickedGpuRenderer, PoolLimits};
use voxray_gpu::GpuContext;

fn renderers(
    ctx: &'static GpuContext,
    volume: &Arc<Volume>,
    edge: usize,
) -> (BrickedGpuRenderer<&'static GpuContext>, BrickedRenderer) {
    let source = Arc::new(VolumeSource::new(volume.clone(), 4));
    let gpu = BrickedGpuRenderer::new(
        ctx,
        source.clone(),
        Arc::new(BrickCache::new(1 << 30)),
        edge,
        PoolLimits::default(),
    )
    .unwrap();
    let cpu = BrickedRenderer::new(source, Arc::new(BrickCache::new(1 << 30)), edge).unwrap();
    (gpu, cpu)
}

#[test]
fn a_banded_frame_stays_within_parity_with_the_cpu() {
    let Some(ctx) = shader_context() else { return };
    let volume = Arc::new(voxray_core::synth::marschner_lobb(64).unwrap());
    let (gpu, cpu) = renderers(ctx, &volume, 16);
    let (w, h) = (40u32, 40u32);
    let auto = LevelChoice::Auto { quality: 1.6 };
    for (i, s) in settings().into_iter().enumerate() {
        let cam = Camera::for_volume(
            &volume,
            &View {
                azimuth: 20.0 + 41.0 * i as f32,
                elevation: 20.0,
                ..View::default()
            },
            1.0,
        )
        .unwrap();
        let c = cpu.render(&s, &cam, w, h, auto, &|_, _| {}).unwrap();
        let g = gpu.render(&s, &cam, w, h, auto).unwrap();
        assert!(c.bands.len() >= 2, "bands {:?}", c.bands);
        assert_eq!(c.bands, g.bands);
        assert_eq!(g.pending, 0);
        let ci = c.rendered.image;
        // The shader's filtering: the dense parity (the same operations).
        let (mean_tol, max_tol) = (1e-6, 1e-5);
        let (mean, max) = diff(&ci, &g.image);
        assert!(
            mean < mean_tol && max <= max_tol,
            "{:?} shade {} {:?}: mean {mean} max {max}",
            s.mode,
            s.shade,
            s.interpolation
        );
    }
}

#[test]
fn a_slab_across_level_boundaries_keeps_its_opacity_and_integral() {
    let Some(ctx) = shader_context() else { return };
    let volume = Arc::new(voxray_testkit::scenes::constant(
        "deep slab",
        [24, 24, 65],
        200,
    ));
    let (gpu, _) = renderers(ctx, &volume, 16);
    let b = volume.box_size();
    let cam = voxray_testkit::scenes::axis_camera(&volume, 20.0);
    let (w, h) = (9u32, 9u32);
    let auto = LevelChoice::Auto { quality: 1.0 };
    let alpha = 0.05f32;
    let tf = voxray_testkit::scenes::flat_tf(alpha);
    for step in [0.5f32, 0.7] {
        let composite = RenderSettings {
            mode: Mode::Composite,
            transfer_function: Some(tf.clone()),
            window: Some((0.0, 255.0)),
            step,
            early_termination: 1.0,
            ..RenderSettings::default()
        };
        let f = gpu.render(&composite, &cam, w, h, auto).unwrap();
        let levels: Vec<usize> = f.bands.iter().map(|b| b.level).collect();
        assert_eq!(levels, vec![0, 1, 2]);
        let xray = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 2.0 * 200.0 * 64.0)),
            ..RenderSettings::default()
        };
        let x = gpu.render(&xray, &cam, w, h, auto).unwrap();
        for py in 0..h {
            for px in 0..w {
                let (o, d) = cam.ray(px, py, w, h);
                let (t0, t1) =
                    voxray_core::math::ray_box(o, d, voxray_core::Vec3::ZERO, b).unwrap();
                let i = (py * w + px) as usize;
                let a = f.image.pixels[i][3];
                let want = 1.0 - (1.0 - alpha).powf(t1 - t0);
                assert!(
                    (a - want).abs() < 3e-4,
                    "step {step} ({px}, {py}): opacity {a}, want {want}"
                );
                // The line integral 200 × length through a window of 2 × 200 × 64.
                let g = x.image.pixels[i][0];
                let want = (t1 - t0) / 128.0;
                assert!(
                    (g - want).abs() < 2e-4,
                    "step {step} ({px}, {py}): X-ray grey {g}, want {want}"
                );
            }
        }
    }
}

#[test]
fn bounded_uploads_draw_no_holes_and_converge() {
    let Some(ctx) = shader_context() else { return };
    let volume = Arc::new(voxray_core::synth::marschner_lobb(64).unwrap());
    let (mut gpu, _) = renderers(ctx, &volume, 8);
    let (full, _) = renderers(ctx, &volume, 8);
    let (w, h) = (40u32, 40u32);
    let auto = LevelChoice::Auto { quality: 1.6 };
    let cam = Camera::for_volume(&volume, &View::default(), 1.0).unwrap();
    let s = RenderSettings {
        mode: Mode::Composite,
        ..RenderSettings::default()
    };
    let want = full.render(&s, &cam, w, h, auto).unwrap();
    assert_eq!(want.pending, 0);
    gpu.set_upload_limit(Some(40));
    let first = gpu.render(&s, &cam, w, h, auto).unwrap();
    assert!(
        first.pending > 0,
        "nothing pending: {} resident",
        first.resident
    );
    // No holes: wherever the full frame shows the volume, so does the first.
    let holes = want
        .image
        .pixels
        .iter()
        .zip(&first.image.pixels)
        .filter(|(a, b)| a[3] > 0.05 && b[3] <= 0.0)
        .count();
    assert_eq!(
        holes, 0,
        "{holes} pixels left empty while bricks were pending"
    );
    // A stand-in, not the picture: it differs, but not by much.
    let (mean, _) = diff(&want.image, &first.image);
    assert!(
        mean > 0.0 && mean < 0.05,
        "first frame's mean difference {mean}"
    );
    let mut frames = 1;
    let mut last = first;
    while last.pending > 0 {
        let before = last.pending;
        last = gpu.render(&s, &cam, w, h, auto).unwrap();
        assert!(last.uploaded <= 40 && last.pending < before);
        frames += 1;
        assert!(frames < 100);
    }
    assert!(frames > 2, "converged in {frames} frames");
    assert!(
        bits(&last.image) == bits(&want.image),
        "the converged frame differs"
    );
    // Converged, a repeated frame uploads no brick.
    let again = gpu.render(&s, &cam, w, h, auto).unwrap();
    assert_eq!(again.uploaded, 0);
}
