//! The GPU renderer against the CPU reference: every mode × interpolation on
//! three volumes (the lobster, anisotropic and non-cubic; headsq, 16-bit; a
//! float volume made here), and the exact scenes.
//!
//! Needs a GPU adapter (lavapipe in CI). Without one the tests print why and
//! pass, unless VOXRAY_REQUIRE_GPU=1 (set by .ci/run) makes that a failure.

use std::sync::OnceLock;
use voxray_core::{
    synth, Camera, Image, Interpolation, Mode, Projection, RenderSettings, TransferFunction, View,
    Volume,
};
use voxray_gpu::{wgpu, GpuContext, GpuRenderer};

fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| match GpuContext::new() {
        Ok(c) => {
            eprintln!("GPU adapter: {}", c.describe());
            Some(c)
        }
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping GPU tests: {e}");
            None
        }
    })
    .as_ref()
}

/// Mean absolute difference per channel, and the share of pixels with a
/// channel more than 8/255 off.
fn difference(a: &Image, b: &Image) -> (f64, f64) {
    let (mut sum, mut over) = (0.0f64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let mut far = false;
        for k in 0..3 {
            let d = (p[k].clamp(0.0, 1.0) - q[k].clamp(0.0, 1.0)).abs() as f64;
            sum += d;
            far |= d > 8.0 / 255.0;
        }
        over += far as usize;
    }
    (
        sum / (a.pixels.len() * 3) as f64,
        over as f64 / a.pixels.len() as f64,
    )
}

/// The tolerance: mean difference per channel at most 1/255, at most
/// 0.5 % of pixels past 8/255.
const MEAN_MAX: f64 = 1.0 / 255.0;
const SHARE_MAX: f64 = 0.005;

fn assert_close(a: &Image, b: &Image, what: &str) {
    let (mean, share) = difference(a, b);
    assert!(
        mean <= MEAN_MAX && share <= SHARE_MAX,
        "{what}: mean {mean}, {:.3}% past 8/255",
        share * 100.0
    );
}

fn headsq() -> Option<Volume> {
    let dir = voxray_core::shared_data_dir()?;
    voxray_core::formats::load(dir.join("volumes/headsq.nrrd")).ok()
}

/// A float volume: a smooth blob field with negative values, non-cubic.
fn float_volume() -> Volume {
    Volume::from_f32("blobs_f32", [40, 33, 27], [1.0, 1.2, 0.8], |i, j, k| {
        let (x, y, z) = (i as f32 / 39.0, j as f32 / 32.0, k as f32 / 26.0);
        let b = |cx: f32, cy: f32, cz: f32, s: f32| {
            (-((x - cx).powi(2) + (y - cy).powi(2) + (z - cz).powi(2)) / s).exp()
        };
        300.0 * b(0.4, 0.5, 0.5, 0.04) + 200.0 * b(0.7, 0.3, 0.6, 0.02)
            - 50.0 * b(0.2, 0.8, 0.3, 0.05)
    })
    .unwrap()
}

#[test]
fn every_mode_and_interpolation_matches_the_cpu() {
    let Some(ctx) = context() else { return };
    let mut volumes = vec![voxray_core::sample::lobster(), float_volume()];
    match headsq() {
        Some(v) => volumes.push(v),
        None => eprintln!("headsq skipped: shared data not found"),
    }
    let mut worst = (0.0f64, 0.0f64, String::new());
    let mut failures = Vec::new();
    for v in &volumes {
        let gpu = GpuRenderer::new(ctx, v).unwrap();
        let cpu = voxray_cpu::CpuRenderer::new(v).unwrap();
        let (lo, hi) = (v.value_range.0 as f32, v.value_range.1 as f32);
        let window = Some((lo + 0.15 * (hi - lo), hi));
        let iso = lo + 0.3 * (hi - lo);
        for (az, el, proj) in [
            (30.0, 25.0, Projection::Perspective),
            (-60.0, 10.0, Projection::Orthographic),
        ] {
            let cam = Camera::orbit(
                v.box_size(),
                &View {
                    azimuth: az,
                    elevation: el,
                    projection: proj,
                    ..View::default()
                },
                1.0,
            )
            .unwrap();
            for mode in Mode::ALL {
                for interpolation in [Interpolation::Nearest, Interpolation::Linear] {
                    for shade in [false, true] {
                        if shade && mode != Mode::Composite {
                            continue;
                        }
                        let s = RenderSettings {
                            mode,
                            interpolation,
                            window: if mode == Mode::Xray { None } else { window },
                            transfer_function: Some(TransferFunction::resolve("viridis").unwrap()),
                            iso_value: Some(iso),
                            shade,
                            step: 0.7,
                            ..Default::default()
                        };
                        let a = cpu.render(&s, &cam, 96, 80).unwrap().image;
                        let b = gpu.render(v, &s, &cam, 96, 80).unwrap();
                        let (mean, share) = difference(&a, &b);
                        let what = format!(
                            "{} {mode:?} {interpolation:?} shade {shade} az {az}",
                            v.name
                        );
                        if mean > worst.0 {
                            worst = (mean, worst.1, what.clone());
                        }
                        worst.1 = worst.1.max(share);
                        if mean > MEAN_MAX || share > SHARE_MAX {
                            failures.push(format!(
                                "{what}: mean {:.5}, {:.3}% past 8/255",
                                mean,
                                share * 100.0
                            ));
                        }
                    }
                }
            }
        }
    }
    eprintln!(
        "worst mean difference {:.6} ({}), worst share past 8/255 {:.4}%",
        worst.0,
        worst.2,
        worst.1 * 100.0
    );
    assert!(
        failures.is_empty(),
        "GPU differs from CPU:\n{}",
        failures.join("\n")
    );
}

#[test]
fn exact_scenes_on_the_gpu() {
    let Some(ctx) = context() else { return };
    // X-ray of a constant box is its length, for several steps.
    let v = synth::constant([11, 21, 31], [1.0; 3], 2.0).unwrap();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let cam = Camera::orbit(
        v.box_size(),
        &View {
            projection: Projection::Orthographic,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    for step in [0.1, 0.5, 1.0, 2.0, 5.0] {
        let s = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 100.0)),
            ..Default::default()
        };
        let img = gpu.render(&v, &s, &cam, 32, 32).unwrap();
        let hits: Vec<_> = img.pixels.iter().filter(|p| p[3] > 0.0).collect();
        assert!(hits.len() > 50);
        for p in hits {
            assert!((p[0] - 0.6).abs() < 1e-4, "step {step}: {}", p[0] * 100.0);
        }
    }
    // The opacity of a constant slab does not depend on the step.
    let v = synth::constant([11, 11, 31], [1.0; 3], 0.5).unwrap();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let flat = TransferFunction {
        name: "flat".into(),
        colors: vec![],
        opacity: vec![
            voxray_core::tf::OpacityPoint::new(0.0, 0.1),
            voxray_core::tf::OpacityPoint::new(1.0, 0.1),
        ],
    };
    let expected = 1.0 - 0.9f32.powf(30.0);
    for step in [0.1, 0.3, 1.0, 2.0] {
        let s = RenderSettings {
            step,
            window: Some((0.0, 1.0)),
            transfer_function: Some(flat.clone()),
            early_termination: 1.0,
            ..Default::default()
        };
        let a = gpu.render(&v, &s, &cam, 16, 16).unwrap().get(8, 8)[3];
        assert!((a - expected).abs() < 1e-3, "step {step}: {a}");
    }
    // An isosurface sphere: the silhouette, anisotropic spacing included.
    let v = synth::sphere_distance([41, 41, 15], [1.0, 1.0, 3.0], 15.0).unwrap();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let s = RenderSettings {
        mode: Mode::Iso,
        iso_value: Some(0.0),
        ..Default::default()
    };
    for az in [0.0, 90.0] {
        let cam = Camera::orbit(
            v.box_size(),
            &View {
                azimuth: az,
                projection: Projection::Orthographic,
                ..View::default()
            },
            1.0,
        )
        .unwrap();
        let img = gpu.render(&v, &s, &cam, 64, 64).unwrap();
        let centre = v.box_size() * 0.5;
        for y in 0..64 {
            for x in 0..64 {
                let (o, d) = cam.ray(x, y, 64, 64);
                let to_c = centre - o;
                let dist = (to_c - d * to_c.dot(d)).length();
                let hit = img.get(x, y)[3] > 0.0;
                if dist < 14.5 {
                    assert!(hit, "az {az} ({x},{y}) is on the sphere");
                } else if dist > 15.5 {
                    assert!(!hit, "az {az} ({x},{y}) is off the sphere");
                }
            }
        }
    }
}

/// The GL backend (llvmpipe through EGL in CI) renders the same images within
/// the same tolerance as Vulkan.
#[test]
fn gl_backend_matches_the_cpu() {
    let ctx = match GpuContext::with_backends(voxray_gpu::Backends::GL) {
        Ok(c) => c,
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but no GL adapter: {e}");
            }
            eprintln!("skipping the GL check: {e}");
            return;
        }
    };
    eprintln!("GL adapter: {}", ctx.describe());
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(&ctx, &v).unwrap();
    let cpu = voxray_cpu::CpuRenderer::new(&v).unwrap();
    let cam = Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 30.0,
            elevation: 25.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    for mode in Mode::ALL {
        for interpolation in [Interpolation::Nearest, Interpolation::Linear] {
            let s = RenderSettings {
                mode,
                interpolation,
                window: Some((40.0, 255.0)),
                iso_value: Some(60.0),
                shade: mode == Mode::Composite,
                ..Default::default()
            };
            let s = if mode == Mode::Xray {
                RenderSettings { window: None, ..s }
            } else {
                s
            };
            assert_close(
                &cpu.render(&s, &cam, 96, 96).unwrap().image,
                &gpu.render(&v, &s, &cam, 96, 96).unwrap(),
                &format!("GL {mode:?} {interpolation:?}"),
            );
        }
    }
}

/// A volume past the device's 3-D texture size gets an error that says the
/// limit and the volume's size and suggests the CPU, not a crash.
#[test]
fn volume_past_the_texture_limit_is_a_clear_error() {
    let Some(ctx) = context() else { return };
    let max = ctx.limits.max_texture_dimension_3d as usize;
    let v = Volume::new(
        "wide",
        [max + 1, 2, 2],
        [1.0; 3],
        voxray_core::VoxelData::U8(vec![0; (max + 1) * 4]),
    )
    .unwrap();
    let err = GpuRenderer::new(ctx, &v)
        .err()
        .expect("too wide for a 3-D texture")
        .to_string();
    assert!(
        err.contains(&format!("{}", max + 1))
            && err.contains(&max.to_string())
            && err.contains("--backend cpu"),
        "{err}"
    );
}

/// The fragment-shader path draws the same images as the compute path.
#[test]
fn fragment_stage_matches_compute() {
    let Some(ctx) = context() else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let cam = Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 30.0,
            elevation: 25.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    for mode in Mode::ALL {
        let s = RenderSettings {
            mode,
            window: if mode == Mode::Xray {
                None
            } else {
                Some((40.0, 255.0))
            },
            iso_value: Some(60.0),
            ..Default::default()
        };
        // An odd width checks the padded rows of the texture read-back.
        let a = gpu
            .render_with(voxray_gpu::Stage::Compute, &v, &s, &cam, 77, 64)
            .unwrap();
        let b = gpu
            .render_with(voxray_gpu::Stage::Fragment, &v, &s, &cam, 77, 64)
            .unwrap();
        assert_close(&a, &b, &format!("{mode:?}"));
    }
}

#[test]
fn mip_walked_from_either_end_matches_the_cpu() {
    let Some(ctx) = context() else { return };
    // Values grow with y (the orbit's up axis): from above the largest values
    // are met first, from below last, when the GPU walks back from the exit.
    let v = synth::ramp([40, 64, 40], 1, 4.0, 0.0).unwrap();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let cpu = voxray_cpu::CpuRenderer::new(&v).unwrap();
    for (az, el) in [(0.0, 89.0), (0.0, -89.0), (30.0, 45.0), (200.0, -30.0)] {
        let cam = Camera::orbit(
            v.box_size(),
            &View {
                azimuth: az,
                elevation: el,
                ..View::default()
            },
            1.0,
        )
        .unwrap();
        for mode in [Mode::Mip, Mode::Minip] {
            for skip in [true, false] {
                let s = RenderSettings {
                    mode,
                    step: 0.5,
                    empty_space_skipping: skip,
                    ..Default::default()
                };
                let g = gpu.render(&v, &s, &cam, 40, 40).unwrap();
                let c = cpu.render(&s, &cam, 40, 40).unwrap().image;
                assert_close(&g, &c, &format!("{mode:?} az {az} el {el} skip {skip}"));
            }
        }
    }
}

/// Reads a DISPLAY_FORMAT texture back as RGB bytes.
fn read_display(ctx: &GpuContext, texture: &wgpu::Texture) -> Vec<u8> {
    let (w, h) = (texture.width(), texture.height());
    let row = (w * 4).div_ceil(256) * 256;
    let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * h) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device.create_command_encoder(&Default::default());
    enc.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        texture.size(),
    );
    ctx.queue.submit([enc.finish()]);
    buf.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .unwrap();
    let data = buf.get_mapped_range(..).unwrap();
    let mut rgb = Vec::new();
    for r in data.chunks_exact(row as usize) {
        for p in r[..(w * 4) as usize].chunks_exact(4) {
            rgb.extend_from_slice(&p[..3]);
        }
    }
    rgb
}

#[test]
fn display_texture_holds_the_bytes_of_the_read_back_frame() {
    let Some(ctx) = context() else { return };
    let v = voxray_core::sample::lobster();
    let gpu = GpuRenderer::new(ctx, &v).unwrap();
    let (w, h) = (96, 64);
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: voxray_gpu::DISPLAY_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let cam = Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 30.0,
            elevation: 20.0,
            ..View::default()
        },
        w as f32 / h as f32,
    )
    .unwrap();
    for mode in Mode::ALL {
        let s = RenderSettings {
            mode,
            shade: true,
            window: Some(if mode == Mode::Xray {
                (0.0, 20000.0)
            } else {
                (40.0, 255.0)
            }),
            background: [0.1, 0.2, 0.3],
            ..Default::default()
        };
        gpu.render_to_texture(&v, &s, &cam, &texture).unwrap();
        let shown = read_display(ctx, &texture);
        let expected = gpu.render(&v, &s, &cam, w, h).unwrap().to_rgb8();
        let worst = shown
            .iter()
            .zip(&expected)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 1, "{mode:?}: bytes differ by up to {worst}");
        assert!(
            expected.iter().any(|&b| b > 40),
            "{mode:?}: something is drawn"
        );
    }
    // X-ray needs its window here.
    let s = RenderSettings {
        mode: Mode::Xray,
        ..Default::default()
    };
    assert!(gpu.render_to_texture(&v, &s, &cam, &texture).is_err());
}
