//! The bricked GPU raycaster (a brick pool and a page table) against the
//! dense GPU path and the CPU reference: level 0 gives the dense GPU bytes
//! with the shader's own filtering and stays within the parity tolerance
//! with the texture unit's, in every mode; a volume longer than the largest
//! 3-D texture renders; a pool smaller than the level draws it when the
//! bricks the frame needs fit, and says so when they do not; a frame that
//! only moves the camera uploads no bricks.
//!
//! Needs a GPU adapter (lavapipe in CI). Without one the tests print why and
//! pass, unless VOXRAY_REQUIRE_GPU=1 (set by .ci/run) makes that a failure.

use std::sync::Arc;
use voxray_core::bricks::{BrickCache, LevelChoice, VolumeSource};
use voxray_core::{Camera, Mode, Projection, RenderSettings, View, Volume, VoxelData};
mod common;
use common::{bits, context, diff, settings, shader_context};
use voxray_gpu::bricked::{BrickedGpuRenderer, PoolLimits};
use voxray_gpu::{GpuContext, GpuRenderer};

/// A non-cubic field with empty corners (so that some bricks are left out).
fn field(dims: [usize; 3], spacing: [f64; 3]) -> Volume {
    let mut v = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = i as f32 / (dims[0] - 1) as f32 - 0.5;
                let y = j as f32 / (dims[1] - 1) as f32 - 0.5;
                let z = k as f32 / (dims[2] - 1) as f32 - 0.5;
                let r = (x * x + y * y + z * z).sqrt();
                let f = (1.0 - 2.2 * r).max(0.0) * (0.6 + 0.4 * (11.0 * x).sin() * (7.0 * z).cos());
                v.push((f.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        }
    }
    Volume::new("field", dims, spacing, VoxelData::U8(v.into())).unwrap()
}

fn camera(volume: &Volume, w: u32, h: u32, azimuth: f32) -> Camera {
    Camera::for_volume(
        volume,
        &View {
            azimuth,
            elevation: 20.0,
            projection: Projection::Perspective,
            ..View::default()
        },
        w as f32 / h as f32,
    )
    .unwrap()
}

fn bricked(
    ctx: &'static GpuContext,
    volume: &Arc<Volume>,
    edge: usize,
    limits: PoolLimits,
) -> BrickedGpuRenderer<&'static GpuContext> {
    let source = Arc::new(VolumeSource::new(volume.clone(), 8));
    BrickedGpuRenderer::new(
        ctx,
        source,
        Arc::new(BrickCache::new(1 << 30)),
        edge,
        limits,
    )
    .unwrap()
}

#[test]
fn level_zero_gives_the_dense_gpu_bytes_with_shader_filtering() {
    let Some(ctx) = shader_context() else { return };
    let (w, h) = (48, 40);
    for (dims, spacing) in [
        ([37, 29, 44], [1.0, 1.0, 1.0]),
        ([40, 33, 21], [0.8, 1.3, 0.6]),
    ] {
        let volume = Arc::new(field(dims, spacing));
        let dense = GpuRenderer::new(ctx, &*volume).unwrap();
        let cpu = voxray_cpu::CpuRenderer::new(volume.clone()).unwrap();
        for edge in [8, 16] {
            let b = bricked(ctx, &volume, edge, PoolLimits::default());
            for (i, s) in settings().into_iter().enumerate() {
                let cam = camera(&volume, w, h, 30.0 + 47.0 * i as f32);
                let a = dense.render(&s, &cam, w, h).unwrap();
                let f = b.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
                assert_eq!(f.level, 0);
                assert!(
                    bits(&a) == bits(&f.image),
                    "{dims:?} bricks of {edge}: {:?} shade {} {:?}: differs from the dense GPU image",
                    s.mode,
                    s.shade,
                    s.interpolation
                );
                assert!(a.pixels.iter().any(|p| p[3] > 0.0));
                // And so within the shader path's parity with the CPU.
                let c = cpu.render(&s, &cam, w, h).unwrap().image;
                let (mean, max) = diff(&c, &f.image);
                assert!(
                    mean < 1e-6 && max < 1e-5,
                    "{:?}: against the CPU mean {mean} max {max}",
                    s.mode
                );
            }
        }
    }
}

#[test]
fn level_zero_stays_within_parity_with_the_texture_unit() {
    let Some(ctx) = context() else { return };
    let (w, h) = (48, 40);
    let volume = Arc::new(field([37, 29, 44], [1.0, 1.0, 1.0]));
    let cpu = voxray_cpu::CpuRenderer::new(volume.clone()).unwrap();
    let b = bricked(ctx, &volume, 16, PoolLimits::default());
    for (i, s) in settings().into_iter().enumerate() {
        let cam = camera(&volume, w, h, 10.0 + 53.0 * i as f32);
        let c = cpu.render(&s, &cam, w, h).unwrap().image;
        let f = b.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
        let (mean, max) = diff(&c, &f.image);
        // The dense texture path's parity with the CPU on this scene (worst
        // mean 1.6e-3 for composite with the bone table's steep ramp).
        let edgy = s.mode == Mode::Iso || s.shade;
        // Iso at the default isovalue (the threshold) flips edge pixels: mean 1.1e-2.
        let (mean_tol, max_tol) = if edgy {
            (2e-2, 1.0)
        } else {
            (3e-3, 48.0 / 255.0)
        };
        assert!(
            mean < mean_tol && max <= max_tol,
            "{:?} shade {}: mean {mean} max {max}",
            s.mode,
            s.shade
        );
        // And next to the dense texture path: the pool's texel coordinates
        // round differently, which may move the unit's weights by a step.
        let dense = GpuRenderer::new(ctx, &*volume)
            .unwrap()
            .render(&s, &cam, w, h)
            .unwrap();
        let (dm, dx) = diff(&dense, &f.image);
        assert!(
            dm < 1e-4 && dx <= 2.0 / 255.0,
            "{:?}: against the dense texture path mean {dm} max {dx}",
            s.mode
        );
    }
}

#[test]
fn a_volume_longer_than_the_largest_texture_renders() {
    let Some(ctx) = shader_context() else { return };
    let max = ctx.limits.max_texture_dimension_3d as usize;
    let volume = Arc::new(field([max + 300, 40, 36], [1.0, 1.0, 1.0]));
    let e = GpuRenderer::new(ctx, &*volume)
        .err()
        .expect("the dense path refuses it")
        .to_string();
    assert!(e.contains("largest 3-D texture"), "{e}");
    let b = bricked(ctx, &volume, 64, PoolLimits::default());
    let cpu = voxray_cpu::CpuRenderer::new(volume.clone()).unwrap();
    // Along the long axis, a little askew: rays cross all its bricks.
    let (w, h) = (32, 32);
    let cam = Camera::for_volume(
        &volume,
        &View {
            azimuth: 88.0,
            elevation: 3.0,
            projection: Projection::Orthographic,
            zoom: 40.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    for mode in [Mode::Mip, Mode::Composite, Mode::Xray] {
        let s = RenderSettings {
            mode,
            window: (mode != Mode::Xray).then_some((20.0, 255.0)),
            ..RenderSettings::default()
        };
        let f = b.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
        let c = cpu.render(&s, &cam, w, h).unwrap().image;
        let (mean, max) = diff(&c, &f.image);
        assert!(mean < 1e-6 && max < 1e-5, "{mode:?}: mean {mean} max {max}");
        assert!(f.image.pixels.iter().any(|p| p[3] > 0.0));
    }
}

#[test]
fn a_pool_smaller_than_the_level_draws_what_the_frame_needs() {
    let Some(ctx) = shader_context() else { return };
    let volume = Arc::new(field([64, 64, 64], [1.0; 3]));
    let (w, h) = (40, 40);
    let cam = camera(&volume, w, h, 35.0);
    let dense = GpuRenderer::new(ctx, &*volume).unwrap();
    // 8³ bricks of 8³ cells: the empty corners need none.
    let all = bricked(ctx, &volume, 8, PoolLimits::default());
    let s = RenderSettings {
        mode: Mode::Composite,
        transfer_function: Some(voxray_core::tf::preset("ct-bone").unwrap()),
        window: Some((60.0, 255.0)),
        ..RenderSettings::default()
    };
    let f = all.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
    assert!(
        f.resident < f.bricks,
        "{} of {} bricks resident",
        f.resident,
        f.bricks
    );
    let limit = f.resident + 2;
    let small = bricked(
        ctx,
        &volume,
        8,
        PoolLimits {
            bricks: Some(limit),
            ..PoolLimits::default()
        },
    );
    let g = small.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
    assert!(limit < g.bricks);
    assert!(
        bits(&g.image) == bits(&dense.render(&s, &cam, w, h).unwrap()),
        "the small pool's image differs"
    );
    // Without skipping every brick is needed: the fixed level is refused, auto goes coarser.
    let all_needed = RenderSettings {
        empty_space_skipping: false,
        ..s.clone()
    };
    let e = small
        .render(&all_needed, &cam, w, h, LevelChoice::Fixed(0))
        .err()
        .expect("level 0 cannot fit")
        .to_string();
    assert!(e.contains("pool"), "{e}");
    let coarse = small
        .render(&all_needed, &cam, w, h, LevelChoice::Auto { quality: 8.0 })
        .unwrap();
    assert!(coarse.level > 0);
    // Each mode at level 0 through the small pool: the dense bytes where it fits.
    for m in settings() {
        if let Ok(f) = small.render(&m, &cam, w, h, LevelChoice::Fixed(0)) {
            assert!(
                bits(&f.image) == bits(&dense.render(&m, &cam, w, h).unwrap()),
                "{:?} differs",
                m.mode
            );
        }
    }
}

#[test]
fn moving_the_camera_uploads_no_bricks() {
    let Some(ctx) = shader_context() else { return };
    let volume = Arc::new(field([40, 40, 40], [1.0; 3]));
    let b = bricked(ctx, &volume, 16, PoolLimits::default());
    let s = RenderSettings::default();
    b.render(
        &s,
        &camera(&volume, 32, 32, 0.0),
        32,
        32,
        LevelChoice::Fixed(0),
    )
    .unwrap();
    let before = b.bytes_uploaded();
    assert!(before > 40 * 40 * 40, "the bricks went up: {before} bytes");
    b.render(
        &s,
        &camera(&volume, 32, 32, 70.0),
        32,
        32,
        LevelChoice::Fixed(0),
    )
    .unwrap();
    let moved = b.bytes_uploaded() - before;
    // The uniform block only.
    let uniforms = std::mem::size_of::<voxray_gpu::Params>() as u64;
    assert!(moved <= uniforms, "a camera move uploaded {moved} bytes (the uniforms are {uniforms})");
    // Another level fills the pool again.
    b.render(
        &s,
        &camera(&volume, 32, 32, 70.0),
        32,
        32,
        LevelChoice::Fixed(1),
    )
    .unwrap();
    assert!(b.bytes_uploaded() - before - moved > 512);
}

/// With the value ranges stored in the file (voxray's OME-Zarr writer) a
/// frame reads only the bricks its settings can need, and still gives the
/// dense GPU bytes: the bricks left out unread are filled from the ranges.
#[test]
fn stored_ranges_leave_empty_bricks_unread() {
    use voxray_core::formats::zarr;
    let Some(ctx) = shader_context() else { return };
    let (w, h) = (48, 40);
    let volume = Arc::new(field([48, 40, 44], [1.0; 3]));
    let dir =
        std::env::temp_dir().join(format!("voxray-gpu-ranges-{}.ome.zarr", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    zarr::write(
        &dir,
        &volume,
        &zarr::WriteOptions {
            chunk: 16,
            coarsest: 8,
            ..Default::default()
        },
    )
    .unwrap();
    let dense = GpuRenderer::new(ctx, &*volume).unwrap();
    let s = RenderSettings {
        mode: Mode::Composite,
        transfer_function: voxray_core::tf::preset("ct-bone"),
        window: Some((60.0, 255.0)),
        ..RenderSettings::default()
    };
    let cache = Arc::new(BrickCache::new(1 << 30));
    let source =
        Arc::new(voxray_core::bricks::ZarrSource::open(&dir, &Default::default()).unwrap());
    let b = BrickedGpuRenderer::new(ctx, source, cache.clone(), 8, PoolLimits::default()).unwrap();
    let cam = camera(&volume, w, h, 35.0);
    let a = dense.render(&s, &cam, w, h).unwrap();
    let f = b.render(&s, &cam, w, h, LevelChoice::Fixed(0)).unwrap();
    assert!(
        bits(&a) == bits(&f.image),
        "differs from the dense GPU image"
    );
    assert!(a.pixels.iter().any(|p| p[3] > 0.0));
    // 6 × 5 × 6 bricks of 8³; the ball's values past 60 are within some of
    // them (the ranges are by 32³ group, so more are read than hold them).
    let total = 6 * 5 * 6;
    let loads = cache.stats().loads as usize;
    assert!(loads * 3 < total * 2, "{loads} of {total} bricks read");
    std::fs::remove_dir_all(&dir).unwrap();
}
