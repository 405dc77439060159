//! Frames reuse what they can: a renderer keeps its uniform buffer, transfer
//! function, block table, output and read-back buffers and bind group between
//! frames, so a frame that only moves the camera uploads only its uniforms.
//! And reuse changes nothing: every frame has the bytes a fresh renderer gives.
//!
//! Without an adapter the tests print why and pass, unless
//! VOXRAY_REQUIRE_GPU=1 makes that a failure.

use voxray_core::{Camera, Mode, RenderSettings, TransferFunction, View, Volume};
use voxray_gpu::{GpuContext, GpuRenderer, Stage};

fn open() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping GPU frame tests: {e}");
            None
        }
    }
}

fn camera(v: &Volume, azimuth: f32) -> Camera {
    Camera::orbit(
        v.box_size(),
        &View {
            azimuth,
            elevation: 20.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap()
}

/// The frame from a renderer made for it alone.
fn fresh(
    ctx: &GpuContext,
    v: &Volume,
    stage: Stage,
    s: &RenderSettings,
    c: &Camera,
    w: u32,
    h: u32,
) -> Vec<[f32; 4]> {
    GpuRenderer::new(ctx, v)
        .unwrap()
        .render_with(stage, s, c, w, h)
        .unwrap()
        .pixels
}

#[test]
fn a_frame_that_only_moves_the_camera_uploads_only_its_uniforms() {
    let Some(ctx) = open() else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let volume_bytes = gpu.bytes_uploaded();
    assert!(volume_bytes >= v.data.len() as u64, "{volume_bytes}");
    let composite = RenderSettings {
        mode: Mode::Composite,
        window: Some((40.0, 255.0)),
        transfer_function: Some(TransferFunction::resolve("ct-bone").unwrap()),
        shade: true,
        ..RenderSettings::default()
    };
    let uniforms = std::mem::size_of::<voxray_gpu::Params>() as u64;
    assert!(uniforms <= 512, "the uniforms are {uniforms} bytes");
    eprintln!("uniforms: {uniforms} bytes a frame");
    let mut last = volume_bytes;
    let mut delta = || {
        let now = gpu.bytes_uploaded();
        let d = now - last;
        last = now;
        d
    };
    // The first frame writes the table and the block verdicts.
    gpu.render(&composite, &camera(&v, 0.0), 64, 48).unwrap();
    let first = delta();
    assert!(first > 4096 + uniforms, "first frame: {first} bytes");
    // Turning the camera: the uniforms only, frame after frame, on either
    // stage and into a display texture alike.
    for (i, stage) in [Stage::Fragment, Stage::Compute, Stage::Fragment]
        .into_iter()
        .enumerate()
    {
        let c = camera(&v, 20.0 * (i + 1) as f32);
        let image = gpu.render_with(stage, &composite, &c, 64, 48).unwrap();
        assert_eq!(delta(), uniforms, "frame {i} ({stage:?})");
        assert_eq!(
            image.pixels,
            fresh(&ctx, &v, stage, &composite, &c, 64, 48),
            "frame {i}"
        );
    }
    // Another image size: new output buffers, still no upload but the uniforms.
    let c = camera(&v, 75.0);
    let image = gpu.render(&composite, &c, 40, 40).unwrap();
    assert_eq!(delta(), uniforms, "resized");
    assert_eq!(
        image.pixels,
        fresh(&ctx, &v, Stage::Fragment, &composite, &c, 40, 40)
    );
    // Another transfer function: the table (4 kB) and the block verdicts again.
    let other = RenderSettings {
        transfer_function: Some(TransferFunction::resolve("hot-metal").unwrap()),
        ..composite.clone()
    };
    let image = gpu.render(&other, &c, 40, 40).unwrap();
    let d = delta();
    assert!(d > 4096 + uniforms, "new transfer function: {d} bytes");
    assert_eq!(
        image.pixels,
        fresh(&ctx, &v, Stage::Fragment, &other, &c, 40, 40)
    );
    // A new window: the verdicts (not the table, which the window does not change).
    let windowed = RenderSettings {
        window: Some((60.0, 255.0)),
        ..other.clone()
    };
    let image = gpu.render(&windowed, &c, 40, 40).unwrap();
    let d = delta();
    assert!(
        d > uniforms && d != uniforms + 4096,
        "new window: {d} bytes"
    );
    assert_eq!(
        image.pixels,
        fresh(&ctx, &v, Stage::Fragment, &windowed, &c, 40, 40)
    );
    // Another mode and back: each frame right, and a repeat uploads nothing more.
    let mip = RenderSettings::new(Mode::Mip);
    let image = gpu.render(&mip, &c, 40, 40).unwrap();
    delta();
    assert_eq!(
        image.pixels,
        fresh(&ctx, &v, Stage::Fragment, &mip, &c, 40, 40)
    );
    gpu.render(&mip, &camera(&v, 10.0), 40, 40).unwrap();
    assert_eq!(delta(), uniforms, "MIP again");
    let image = gpu.render(&windowed, &c, 40, 40).unwrap();
    assert_eq!(
        image.pixels,
        fresh(&ctx, &v, Stage::Fragment, &windowed, &c, 40, 40)
    );
}

#[test]
fn renderers_on_several_threads_take_turns_and_each_frame_is_right() {
    let Some(ctx) = open() else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let s = RenderSettings {
        window: Some((40.0, 255.0)),
        ..RenderSettings::default()
    };
    let want: Vec<Vec<[f32; 4]>> = (0..4)
        .map(|i| {
            fresh(
                &ctx,
                &v,
                Stage::Fragment,
                &s,
                &camera(&v, 30.0 * i as f32),
                32 + i,
                24,
            )
        })
        .collect();
    std::thread::scope(|scope| {
        for (i, want) in want.iter().enumerate() {
            let (gpu, s, v) = (&gpu, &s, &v);
            scope.spawn(move || {
                for _ in 0..3 {
                    let c = camera(v, 30.0 * i as f32);
                    let got = gpu.render(s, &c, 32 + i as u32, 24).unwrap();
                    assert!(got.pixels == *want, "thread {i}");
                }
            });
        }
    });
}
