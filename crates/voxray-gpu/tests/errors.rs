//! The GPU renderer's error paths: wgpu validation errors (a target it cannot
//! draw into; failures injected into pipeline creation, the volume upload and
//! a frame) and a lost device come back as `Err` with a message, never a
//! panic or a hang; invalid inputs are refused before any GPU work, at once;
//! a ray that rounding makes longer than the box stops at `max_samples`.
//!
//! Each test opens its own context: injected faults and a destroyed device
//! must not reach the tests running beside it. Without an adapter the tests
//! print why and pass, unless VOXRAY_REQUIRE_GPU=1 makes that a failure.

use std::time::{Duration, Instant};
use voxray_core::{synth, Camera, Mode, Projection, RenderSettings, Vec3, View, Volume};
use voxray_gpu::{wgpu, Fault, GpuContext, GpuOptions, GpuRenderer, Stage};

fn open(shader_filtering: bool) -> Option<GpuContext> {
    match GpuContext::with_options(GpuOptions {
        shader_filtering,
        ..Default::default()
    }) {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping GPU error tests: {e}");
            None
        }
    }
}

fn display_texture(ctx: &GpuContext, usage: wgpu::TextureUsages) -> wgpu::Texture {
    ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("test target"),
        size: wgpu::Extent3d {
            width: 32,
            height: 24,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: voxray_gpu::DISPLAY_FORMAT,
        usage,
        view_formats: &[],
    })
}

fn camera(v: &Volume) -> Camera {
    Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 30.0,
            elevation: 20.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap()
}

fn settings() -> RenderSettings {
    RenderSettings {
        window: Some((40.0, 255.0)),
        ..Default::default()
    }
}

fn expect_err<T>(r: voxray_core::Result<T>, what: &str, needles: &[&str]) -> String {
    let e = match r {
        Ok(_) => panic!("{what}: expected an error"),
        Err(e) => e.to_string(),
    };
    for n in needles {
        assert!(e.contains(n), "{what}: {e:?} should mention {n:?}");
    }
    eprintln!("{what}: {e}");
    e
}

/// A texture made without RENDER_ATTACHMENT: wgpu's validation refuses the
/// render pass, which comes back as an error naming the draw (and the
/// renderer works on afterwards); a texture of another format is refused
/// before the GPU.
#[test]
fn a_target_wgpu_refuses_is_an_error() {
    let Some(ctx) = open(false) else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cam = camera(&v);
    let bad = display_texture(
        &ctx,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
    );
    expect_err(
        gpu.render_to_texture(&settings(), &cam, &bad),
        "a texture without RENDER_ATTACHMENT",
        &[
            "GPU error while drawing a frame into the display texture",
            "RENDER_ATTACHMENT",
        ],
    );
    let srgb = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: bad.size(),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    expect_err(
        gpu.render_to_texture(&settings(), &cam, &srgb),
        "an sRGB texture",
        &["Rgba8UnormSrgb"],
    );
    let good = display_texture(&ctx, wgpu::TextureUsages::RENDER_ATTACHMENT);
    gpu.render_to_texture(&settings(), &cam, &good).unwrap();
    ctx.wait().unwrap();
    gpu.render(&settings(), &cam, 32, 24).unwrap();
}

/// A wgpu error in each stage voxray wraps in error scopes: pipeline
/// creation (on both stages and the display path), the volume upload and a
/// frame's bindings. Each is an `Err` naming the stage; nothing failed is
/// kept, so the next call succeeds.
#[test]
fn injected_wgpu_errors_become_errors() {
    let Some(ctx) = open(false) else { return };
    let v = voxray_core::sample::lobster();
    ctx.inject_fault(Fault::Upload);
    expect_err(
        GpuRenderer::new(&ctx, &v),
        "upload",
        &["GPU error while uploading the volume lobster", "COPY_DST"],
    );
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cam = camera(&v);
    let s = settings();
    let target = display_texture(
        &ctx,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    );
    for stage in [Stage::Fragment, Stage::Compute] {
        // A mode no earlier frame used, so that its pipeline is made now.
        let s = RenderSettings {
            mode: if stage == Stage::Fragment {
                Mode::Mip
            } else {
                Mode::Minip
            },
            ..s.clone()
        };
        ctx.inject_fault(Fault::Pipeline);
        expect_err(
            gpu.render_with(stage, &s, &cam, 32, 24),
            &format!("{stage:?} pipeline"),
            &[
                "GPU error while making the",
                "pipeline",
                "no_such_entry_point",
            ],
        );
        gpu.render_with(stage, &s, &cam, 32, 24).unwrap();
        ctx.inject_fault(Fault::Frame);
        expect_err(
            gpu.render_with(stage, &s, &cam, 32, 24),
            &format!("{stage:?} frame"),
            &["GPU error while rendering a frame", "UNIFORM"],
        );
        gpu.render_with(stage, &s, &cam, 32, 24).unwrap();
    }
    ctx.inject_fault(Fault::Pipeline);
    expect_err(
        gpu.render_to_texture(&s, &cam, &target),
        "display pipeline",
        &[
            "GPU error while making the fragment pipeline",
            "no_such_entry_point",
        ],
    );
    ctx.inject_fault(Fault::Frame);
    expect_err(
        gpu.render_to_texture(&s, &cam, &target),
        "display frame",
        &[
            "GPU error while drawing a frame into the display texture",
            "UNIFORM",
        ],
    );
    gpu.render_to_texture(&s, &cam, &target).unwrap();
    ctx.wait().unwrap();
}

/// After the device is lost (destroyed here) every call is an `Err` saying
/// so, at once: frames on both stages, the display path, a new upload, a wait.
#[test]
fn a_lost_device_is_an_error_for_every_later_call() {
    let Some(ctx) = open(false) else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cam = camera(&v);
    let s = settings();
    gpu.render(&s, &cam, 32, 24).unwrap();
    let target = display_texture(&ctx, wgpu::TextureUsages::RENDER_ATTACHMENT);
    ctx.device.destroy();
    let start = Instant::now();
    for _ in 0..2 {
        for stage in [Stage::Fragment, Stage::Compute] {
            expect_err(
                gpu.render_with(stage, &s, &cam, 32, 24),
                "frame after loss",
                &["GPU device lost"],
            );
        }
        expect_err(
            gpu.render_to_texture(&s, &cam, &target),
            "display frame after loss",
            &["GPU device lost"],
        );
        expect_err(
            GpuRenderer::new(&ctx, &v),
            "upload after loss",
            &["GPU device lost"],
        );
        expect_err(ctx.wait(), "wait after loss", &["GPU device lost"]);
    }
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
}

/// Inputs no renderer can use are refused before the GPU sees them, within
/// a second each (never a hang): non-finite or huge camera values, a step
/// below the floor, image sizes outside 1..=16384.
#[test]
fn invalid_inputs_are_refused_promptly() {
    let Some(ctx) = open(false) else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cam = camera(&v);
    let s = settings();
    let target = display_texture(&ctx, wgpu::TextureUsages::RENDER_ATTACHMENT);
    let nan = Camera {
        eye: Vec3::new(f32::NAN, 0.0, 0.0),
        ..cam
    };
    let nan_dir = Camera {
        forward: Vec3::new(f32::NAN, f32::NAN, f32::NAN),
        ..cam
    };
    let nan_height = Camera {
        half_height: f32::NAN,
        ..cam
    };
    let far = Camera {
        eye: cam.eye + cam.forward * -1e20,
        ..cam
    };
    let infinite = Camera {
        eye: Vec3::new(0.0, f32::INFINITY, 0.0),
        ..cam
    };
    let cases: Vec<(&str, RenderSettings, Camera, u32, u32, &str)> = vec![
        ("NaN eye", s.clone(), nan, 64, 64, "camera"),
        ("NaN direction", s.clone(), nan_dir, 64, 64, "camera"),
        ("NaN view height", s.clone(), nan_height, 64, 64, "camera"),
        ("eye 1e20 away", s.clone(), far, 64, 64, "camera"),
        ("infinite eye", s.clone(), infinite, 64, 64, "camera"),
        (
            "step below the floor",
            RenderSettings {
                step: 0.001,
                ..s.clone()
            },
            cam,
            64,
            64,
            "step",
        ),
        (
            "NaN step",
            RenderSettings {
                step: f32::NAN,
                ..s.clone()
            },
            cam,
            64,
            64,
            "step",
        ),
        ("0×0 image", s.clone(), cam, 0, 0, "image size"),
        (
            "20000×20000 image",
            s.clone(),
            cam,
            20000,
            20000,
            "image size",
        ),
        ("1×20000 image", s.clone(), cam, 1, 20000, "image size"),
    ];
    for (what, s, c, w, h, needle) in &cases {
        for stage in [Stage::Fragment, Stage::Compute] {
            let start = Instant::now();
            let r = gpu.render_with(stage, s, c, *w, *h);
            let took = start.elapsed();
            expect_err(r, &format!("{what} ({stage:?})"), &[needle]);
            assert!(took < Duration::from_secs(1), "{what}: {took:?}");
        }
        if *w == 64 {
            let start = Instant::now();
            let r = gpu.render_to_texture(s, c, &target);
            let took = start.elapsed();
            expect_err(r, &format!("{what} (display)"), &[needle]);
            assert!(took < Duration::from_secs(1), "{what}: {took:?}");
        }
    }
    // The renderer is unharmed.
    gpu.render(&s, &cam, 16, 16).unwrap();
}

/// A camera that validates but stands so far away (1.6e9 units) that f32
/// rounding makes its rays 128 units long in a box 80 deep (diagonal 80.01):
/// the sample count stops at `Resolved::max_samples` (⌈80.01 / 1⌉ + 2 = 83),
/// on the GPU as on the CPU, so the X-ray integral of a constant 1 is 83, not
/// 128. On both filtering paths, both stages.
#[test]
fn a_ray_longer_than_the_box_stops_at_max_samples() {
    let v = synth::constant([2, 2, 81], [1.0; 3], 1.0).unwrap();
    let cam = Camera {
        eye: Vec3::new(0.5, 0.5, 1.5 * (1u64 << 30) as f32),
        forward: Vec3::new(0.0, 0.0, -1.0),
        right: Vec3::new(1.0, 0.0, 0.0),
        up: Vec3::new(0.0, 1.0, 0.0),
        half_height: 0.25,
        projection: Projection::Orthographic,
    };
    cam.validate().unwrap();
    let s = RenderSettings {
        mode: Mode::Xray,
        step: 1.0,
        window: Some((0.0, 200.0)),
        ..Default::default()
    };
    assert_eq!(s.resolve(&v).unwrap().max_samples, 83);
    let (o, d) = cam.ray(3, 3, 8, 8);
    let (t0, t1) = voxray_core::math::ray_box(o, d, Vec3::ZERO, v.box_size()).unwrap();
    assert_eq!(t1 - t0, 128.0, "the rounding this test relies on");
    let expected = 83.0 / 200.0;
    let cpu = voxray_cpu::CpuRenderer::new(&v)
        .unwrap()
        .render(&s, &cam, 8, 8)
        .unwrap()
        .image;
    for p in &cpu.pixels {
        assert!((p[0] - expected).abs() < 1e-5, "CPU: {}", p[0] * 200.0);
    }
    for shader_filtering in [false, true] {
        let Some(ctx) = open(shader_filtering) else {
            return;
        };
        let gpu = GpuRenderer::new(&ctx, &v).unwrap();
        for stage in [Stage::Fragment, Stage::Compute] {
            let start = Instant::now();
            let img = gpu.render_with(stage, &s, &cam, 8, 8).unwrap();
            // A walk without its bound would not end; the first frame also compiles
            // the pipeline, which on a busy two-core machine takes seconds.
            assert!(start.elapsed() < Duration::from_secs(30));
            for p in &img.pixels {
                assert!(
                    (p[0] - expected).abs() < 1e-5 && p[3] == 1.0,
                    "GPU ({stage:?}, shader filtering {shader_filtering}): {} (expected 83)",
                    p[0] * 200.0
                );
            }
        }
    }
}

/// A device voxray did not open (as the viewer's eframe hands over), with
/// an uncaptured-error handler that counts: every wgpu error voxray's calls
/// cause is caught in voxray's scopes, so the handler (wgpu's default one
/// panics) never runs.
#[test]
fn errors_on_a_host_device_never_reach_its_handler() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = match pollster::block_on(instance.request_adapter(&Default::default())) {
        Ok(a) => a,
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping: {e}");
            return;
        }
    };
    let (device, queue) =
        pollster::block_on(adapter.request_device(&GpuContext::device_descriptor(&adapter)))
            .unwrap();
    let uncaught = Arc::new(AtomicUsize::new(0));
    {
        let uncaught = uncaught.clone();
        device.on_uncaptured_error(Arc::new(move |e| {
            eprintln!("uncaught: {e}");
            uncaught.fetch_add(1, Ordering::SeqCst);
        }));
    }
    let ctx = GpuContext::from_device(&adapter, device, queue);
    let v = voxray_core::sample::lobster();
    ctx.inject_fault(Fault::Upload);
    assert!(GpuRenderer::new(&ctx, &v).is_err());
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cam = camera(&v);
    let s = settings();
    let bad = display_texture(&ctx, wgpu::TextureUsages::TEXTURE_BINDING);
    assert!(gpu.render_to_texture(&s, &cam, &bad).is_err());
    for fault in [Fault::Pipeline, Fault::Frame] {
        ctx.inject_fault(fault);
        assert!(gpu.render(&s, &cam, 16, 16).is_err());
    }
    gpu.render(&s, &cam, 16, 16).unwrap();
    ctx.wait().unwrap();
    assert_eq!(
        uncaught.load(Ordering::SeqCst),
        0,
        "errors reached the host's handler"
    );
}
