//! The GPU renderer against the CPU reference: every mode × interpolation on
//! three volumes (the lobster, anisotropic and non-cubic; headsq, 16-bit; a
//! float volume made here), and the exact scenes, on both trilinear paths:
//! the texture unit's filtering (where the adapter filters float textures,
//! as lavapipe does) and the shader's own (`GpuOptions::shader_filtering`,
//! what adapters without float filtering use), each held to its own tolerance.
//!
//! Needs a GPU adapter (lavapipe in CI). Without one the tests print why and
//! pass, unless VOXRAY_REQUIRE_GPU=1 (set by .ci/run) makes that a failure;
//! so does missing shared data (headsq) then.

use std::sync::OnceLock;
use voxray_core::{
    synth, Camera, Image, Interpolation, Mode, Projection, RenderSettings, TransferFunction, View,
    Volume,
};
use voxray_gpu::{wgpu, GpuContext, GpuOptions, GpuRenderer};
use voxray_testkit::images::hits_at_least;

fn required() -> bool {
    std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1")
}

fn open(options: GpuOptions, what: &str) -> Option<GpuContext> {
    match GpuContext::with_options(options) {
        Ok(c) => {
            eprintln!("GPU adapter ({what}): {}", c.describe());
            Some(c)
        }
        Err(e) => {
            if required() {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping GPU tests: {e}");
            None
        }
    }
}

/// The default context: the texture unit filters where it can.
fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| open(GpuOptions::default(), "default"))
        .as_ref()
}

/// A context that interpolates in the shader whatever the adapter offers.
fn shader_context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        open(
            GpuOptions {
                shader_filtering: true,
                ..Default::default()
            },
            "shader filtering",
        )
    })
    .as_ref()
}

/// A context that keeps the empty-space blocks in a texture and has no
/// compute stage, as on WebGL2 (whose fragment shaders have no storage
/// buffers), whatever the adapter offers.
fn texture_blocks_context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        open(
            GpuOptions {
                texture_blocks: true,
                ..Default::default()
            },
            "block table in a texture",
        )
    })
    .as_ref()
}

/// How far a GPU image may be from the CPU's: the mean difference per
/// channel (RGBA, clamped to [0, 1]) over the pixels where either ray met
/// the volume (alpha > 0 in either image), the largest difference of any
/// channel of any pixel, and the share of those pixels with a channel more
/// than `far` off.
#[derive(Clone, Copy, Debug)]
struct Tolerance {
    mean: f64,
    max: f32,
    far: f32,
    share: f64,
}

/// The trilinear path a context takes: the texture unit's, or the shader's
/// (on Vulkan, or through GL's GLSL, whose float operations round differently).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Path {
    Texture,
    Shader,
    ShaderGl,
}

fn path_of(ctx: &GpuContext) -> Path {
    if ctx.hw_filter {
        Path::Texture
    } else if ctx.adapter_info.backend == wgpu::Backend::Gl {
        Path::ShaderGl
    } else {
        Path::Shader
    }
}

/// Where a small difference can move an edge: at an isovalue crossing (a
/// pixel flips between hit and miss, or its hit moves) and in shading (a
/// gradient is a difference of nearby values, which magnifies their errors).
fn edgy(mode: Mode, shade: bool) -> bool {
    mode == Mode::Iso || (mode == Mode::Composite && shade)
}

/// Each path's tolerance, a little above the worst it shows on lavapipe
/// (the figures in the comments; the images are deterministic, so these are
/// as tight as the path's arithmetic allows).
fn tolerance(path: Path, mode: Mode, shade: bool) -> Tolerance {
    match (path, edgy(mode, shade)) {
        // The CPU's operations in the CPU's order: float-rounding close
        // (worst mean 5e-8, max 3.4e-6 = 0.001/255).
        (Path::Shader, _) => Tolerance {
            mean: 1e-6,
            max: 1e-5,
            far: 1.0 / 255.0,
            share: 0.0,
        },
        // X-ray sums many samples, so the unit's weight errors average out:
        // worst mean 6.3e-6, max 5.7e-4 (0.15/255).
        (Path::Texture, false) if mode == Mode::Xray => Tolerance {
            mean: 5e-5,
            max: 2e-3,
            far: 1.0 / 255.0,
            share: 0.0,
        },
        // MinIP's default clip range starts at the volume's threshold: samples
        // near it fall in or out with the unit's weights (worst mean 3.0e-4,
        // max 29/255, 1.3 % past 2/255).
        (Path::Texture, false) if mode == Mode::Minip => Tolerance {
            mean: 1e-3,
            max: 48.0 / 255.0,
            far: 2.0 / 255.0,
            share: 0.02,
        },
        // The texture unit's weights (8-bit fixed point for the 8-bit
        // volume): worst mean 5.3e-4, max 6.1/255, 0.19 % past 2/255.
        (Path::Texture, false) => Tolerance {
            mean: 1e-3,
            max: 8.0 / 255.0,
            far: 2.0 / 255.0,
            share: 0.005,
        },
        // ... and the gradients and crossings they move: worst mean 3.3e-3,
        // a pixel that flips (max 1), 1.1 % past 8/255.
        (Path::Texture, true) => Tolerance {
            mean: 5e-3,
            max: 1.0,
            far: 8.0 / 255.0,
            share: 0.02,
        },
        // GL's shader path: worst mean 1.4e-7, max 1.9e-4.
        (Path::ShaderGl, false) => Tolerance {
            mean: 1e-5,
            max: 1e-3,
            far: 1.0 / 255.0,
            share: 0.0,
        },
        // Nearest-neighbour crossings move by a voxel: worst mean 8.0e-4,
        // max 64/255, 1.2 % past 2/255 (iso nearest at the threshold default).
        (Path::ShaderGl, true) => Tolerance {
            mean: 2e-3,
            max: 1.0,
            far: 2.0 / 255.0,
            share: 0.02,
        },
    }
}

/// Two renderers of one stage, one filtering: the same shader function, the same bits.
const SAME: Tolerance = Tolerance {
    mean: 0.0,
    max: 0.0,
    far: 0.0,
    share: 0.0,
};

#[derive(Clone, Copy, Debug, Default)]
struct Diff {
    mean: f64,
    max: f32,
    share: f64,
    hits: usize,
}

/// `cpu` is the reference; `far` the threshold of the share.
fn difference(cpu: &Image, gpu: &Image, far: f32) -> Diff {
    assert_eq!(cpu.pixels.len(), gpu.pixels.len());
    let (mut sum, mut over, mut hits, mut max) = (0.0f64, 0usize, 0usize, 0.0f32);
    for (p, q) in cpu.pixels.iter().zip(&gpu.pixels) {
        let d = [0, 1, 2, 3].map(|k| (p[k].clamp(0.0, 1.0) - q[k].clamp(0.0, 1.0)).abs());
        let worst = d.iter().fold(0.0f32, |a, &b| a.max(b));
        // A NaN anywhere counts as the largest difference.
        max = if worst.is_nan() {
            f32::INFINITY
        } else {
            max.max(worst)
        };
        if p[3] > 0.0 || q[3] > 0.0 {
            hits += 1;
            sum += d.iter().map(|&v| v as f64).sum::<f64>();
            over += (worst.is_nan() || worst > far) as usize;
        }
    }
    Diff {
        mean: sum / (hits.max(1) * 4) as f64,
        max,
        share: over as f64 / hits.max(1) as f64,
        hits,
    }
}

impl Diff {
    /// Within `t`, and the rays met the volume somewhere (else nothing was compared).
    fn within(&self, t: Tolerance) -> bool {
        self.hits > 0 && self.mean <= t.mean && self.max <= t.max && self.share <= t.share
    }
    fn describe(&self, t: Tolerance) -> String {
        format!(
            "mean {:.2e} over {} hit pixels, max {:.2e} ({:.2}/255), {:.3}% past {:.0}/255",
            self.mean,
            self.hits,
            self.max,
            self.max * 255.0,
            self.share * 100.0,
            t.far * 255.0
        )
    }
}

fn assert_close(a: &Image, b: &Image, t: Tolerance, what: &str) {
    let d = difference(a, b, t.far);
    assert!(d.within(t), "{what}: {} (allowed {t:?})", d.describe(t));
}

/// The worst of many comparisons, for the summary line.
#[derive(Default)]
struct Worst {
    mean: (f64, String),
    max: (f32, String),
    share: (f64, String),
    failures: Vec<String>,
}

impl Worst {
    fn add(&mut self, cpu: &Image, gpu: &Image, t: Tolerance, what: String) {
        let d = difference(cpu, gpu, t.far);
        if d.mean >= self.mean.0 {
            self.mean = (d.mean, what.clone());
        }
        if d.max >= self.max.0 {
            self.max = (d.max, what.clone());
        }
        if d.share >= self.share.0 {
            self.share = (d.share, format!("{what}, past {:.0}/255", t.far * 255.0));
        }
        if !d.within(t) {
            self.failures
                .push(format!("{what}: {} (allowed {t:?})", d.describe(t)));
        }
    }
    fn report(&self, path: &str) {
        eprintln!(
            "{path}: worst mean {:.3e} ({}), worst max {:.3e} = {:.2}/255 ({}), worst share past the threshold {:.3}% ({})",
            self.mean.0,
            self.mean.1,
            self.max.0,
            self.max.0 * 255.0,
            self.max.1,
            self.share.0 * 100.0,
            self.share.1
        );
        assert!(
            self.failures.is_empty(),
            "{path}: GPU differs from CPU:\n{}",
            self.failures.join("\n")
        );
    }
}

/// headsq (16-bit) from the shared data; without it the test says so and
/// goes on, unless VOXRAY_REQUIRE_GPU=1 makes that a failure.
fn headsq() -> Option<Volume> {
    let found = voxray_core::shared_data_dir()
        .ok_or_else(|| "no shared data directory (set VOXRAY_SHARED_DATA)".to_string())
        .and_then(|dir| {
            let path = dir.join("volumes/headsq.nrrd");
            voxray_core::formats::load(&path).map_err(|e| format!("{}: {e}", path.display()))
        });
    match found {
        Ok(v) => Some(v),
        Err(e) if required() => panic!("VOXRAY_REQUIRE_GPU=1 but headsq is missing: {e}"),
        Err(e) => {
            eprintln!("headsq skipped: {e}");
            None
        }
    }
}

/// An explicit X-ray window for `s` seen through `cam`: from a tenth to
/// eight tenths of the CPU's largest line integral, so that a GPU integral
/// off by a uniform factor shows (with no window each image would be scaled
/// by its own maximum, hiding it).
fn xray_window(
    cpu: &voxray_cpu::CpuRenderer<&Volume>,
    v: &Volume,
    s: &RenderSettings,
    cam: &Camera,
    w: u32,
    h: u32,
) -> (f32, f32) {
    // No integral exceeds the largest value times the longest ray in unit steps.
    let (lo, hi) = v.value_range();
    let bound = (lo.abs().max(hi.abs())
        * (v.box_size().length() as f64 / v.unit_step() + 2.0)
        * 1.01) as f32;
    let probe = RenderSettings {
        window: Some((0.0, bound)),
        ..s.clone()
    };
    let img = cpu.render(&probe, cam, w, h).unwrap().image;
    let top = img.pixels.iter().map(|p| p[0]).fold(0.0f32, f32::max) * bound;
    assert!(top > 0.0, "{}: an X-ray that sees nothing", v.name);
    (0.1 * top, 0.8 * top)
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

/// Every mode, interpolation and shading, two views, three volumes, against the CPU.
fn every_mode_and_interpolation(ctx: &GpuContext, path: &str) {
    let p = path_of(ctx);
    let mut volumes = vec![voxray_core::sample::lobster(), float_volume()];
    volumes.extend(headsq());
    let mut worst = Worst::default();
    // On the shader path, the 8-bit images too: how many bytes differ, by how much.
    let (mut bytes, mut bytes_off, mut byte_max) = (0usize, 0usize, 0u8);
    for v in &volumes {
        let gpu = GpuRenderer::new(ctx, v).unwrap();
        let cpu = voxray_cpu::CpuRenderer::new(v).unwrap();
        let (lo, hi) = (v.value_range().0 as f32, v.value_range().1 as f32);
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
                        let mut s = RenderSettings {
                            mode,
                            interpolation,
                            window,
                            transfer_function: Some(TransferFunction::resolve("viridis").unwrap()),
                            iso_value: Some(iso),
                            shade,
                            step: 0.7,
                            ..Default::default()
                        };
                        if mode == Mode::Xray {
                            s.window = Some(xray_window(&cpu, v, &s, &cam, 96, 80));
                        }
                        let a = cpu.render(&s, &cam, 96, 80).unwrap().image;
                        let b = gpu.render(&s, &cam, 96, 80).unwrap();
                        let what = format!(
                            "{} {mode:?} {interpolation:?} shade {shade} az {az}",
                            v.name
                        );
                        if p == Path::Shader {
                            for (x, y) in a.to_rgb8().iter().zip(&b.to_rgb8()) {
                                bytes += 1;
                                bytes_off += (x != y) as usize;
                                byte_max = byte_max.max(x.abs_diff(*y));
                            }
                        }
                        worst.add(&a, &b, tolerance(p, mode, shade), what);
                    }
                }
            }
        }
    }
    if p == Path::Shader {
        eprintln!("{path}: {bytes_off} of {bytes} RGB bytes differ, by at most {byte_max}");
    }
    worst.report(path);
    // On lavapipe the shader path gives the CPU's 8-bit images exactly.
    assert_eq!(
        byte_max, 0,
        "{path}: {bytes_off} bytes differ, by up to {byte_max}"
    );
}

#[test]
fn every_mode_and_interpolation_matches_the_cpu() {
    let Some(ctx) = context() else { return };
    let path = if ctx.hw_filter {
        "texture filtering"
    } else {
        "shader filtering (the adapter filters no float textures)"
    };
    every_mode_and_interpolation(ctx, path);
}

#[test]
fn every_mode_and_interpolation_matches_the_cpu_with_shader_filtering() {
    let Some(ctx) = shader_context() else { return };
    assert!(!ctx.hw_filter);
    every_mode_and_interpolation(ctx, "shader filtering");
}

#[test]
fn every_mode_and_interpolation_matches_the_cpu_with_the_block_table_in_a_texture() {
    let Some(ctx) = texture_blocks_context() else {
        return;
    };
    assert!(ctx.texture_blocks);
    every_mode_and_interpolation(ctx, "block table in a texture (WebGL2's way)");
}

#[test]
fn exact_scenes_on_the_gpu() {
    if let Some(ctx) = context() {
        exact_scenes(ctx);
    }
    if let Some(ctx) = shader_context() {
        exact_scenes(ctx);
    }
}

fn exact_scenes(ctx: &GpuContext) {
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
        let img = gpu.render(&s, &cam, 32, 32).unwrap();
        let hits: Vec<_> = img.pixels.iter().filter(|p| p[3] > 0.0).collect();
        assert!(hits.len() > 50);
        for p in hits {
            assert!((p[0] - 0.6).abs() < 1e-4, "step {step}: {}", p[0] * 100.0);
        }
    }
    // Clipped by the plane x + z < 20 and cropped to x 2..8: the integral
    // along z is 2·(20 − x), as on the CPU (voxray-cpu's exact test).
    for step in [0.1, 0.5, 2.0] {
        let s = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 100.0)),
            clip_planes: vec![[1.0, 0.0, 1.0, 20.0]],
            crop: Some([[2.0, 8.0], [0.0, 20.0], [0.0, 30.0]]),
            ..Default::default()
        };
        let img = gpu.render(&s, &cam, 32, 32).unwrap();
        let mut checked = 0;
        for y in 0..32 {
            for x in 0..32 {
                let (o, _) = cam.ray(x, y, 32, 32);
                let p = img.get(x, y);
                if o.y < 1e-3 || o.y > 20.0 - 1e-3 {
                    continue;
                }
                if o.x > 2.0 + 1e-3 && o.x < 8.0 - 1e-3 {
                    let want = 2.0 * (20.0 - o.x) / 100.0;
                    assert!((p[0] - want).abs() < 1e-4, "clipped, step {step} ({x},{y}): {} against {}", p[0] * 100.0, want * 100.0);
                    checked += 1;
                } else if o.x < 2.0 - 1e-3 || o.x > 8.0 + 1e-3 {
                    assert_eq!(p[3], 0.0, "cropped away, step {step} ({x},{y})");
                }
            }
        }
        assert!(checked > 50, "{checked}");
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
        let a = gpu.render(&s, &cam, 16, 16).unwrap().get(8, 8)[3];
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
        let img = gpu.render(&s, &cam, 64, 64).unwrap();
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

/// Clip planes and a crop box: every mode on both filtering paths gives the
/// CPU's picture within the usual tolerance, capped (`cap`) or not.
#[test]
fn clipped_renders_match_the_cpu() {
    for ctx in [context(), shader_context()].into_iter().flatten() {
        let p = path_of(ctx);
        let v = voxray_core::sample::lobster();
        let gpu = GpuRenderer::new(ctx, &v).unwrap();
        let cpu = voxray_cpu::CpuRenderer::new(&v).unwrap();
        let size = v.box_size();
        let (lo, hi) = (v.value_range().0 as f32, v.value_range().1 as f32);
        let mut worst = Worst::default();
        for (az, el) in [(30.0, 25.0), (-120.0, -15.0)] {
            let cam = Camera::orbit(size, &View { azimuth: az, elevation: el, ..View::default() }, 1.0).unwrap();
            for mode in Mode::ALL {
                // (shade, cap, pre-integrated): the cap where it acts (iso,
                // shaded composite), and capped pre-integration.
                for (shade, cap, preintegrated) in [
                    (false, false, false),
                    (true, false, false),
                    (false, true, false),
                    (true, true, false),
                    (true, true, true),
                ] {
                    let capped = mode == Mode::Iso || (mode == Mode::Composite && shade);
                    // Pre-integration's texture-path tolerance is its own test's.
                    if (shade && mode != Mode::Composite) || (cap && !capped) || (preintegrated && p == Path::Texture) {
                        continue;
                    }
                    let dims = v.dims;
                    let mut s = RenderSettings {
                        mode,
                        shade,
                        cap,
                        preintegrated,
                        window: Some((lo + 0.15 * (hi - lo), hi)),
                        transfer_function: Some(TransferFunction::resolve("viridis").unwrap()),
                        iso_value: Some(lo + 0.3 * (hi - lo)),
                        step: 0.7,
                        // An oblique plane through the middle, one along z, and a crop in y.
                        clip_planes: vec![
                            [0.6, 0.0, 0.8, 0.6 * 0.65 * size.x + 0.8 * 0.65 * size.z],
                            [0.0, 0.0, -1.0, -0.1 * size.z],
                        ],
                        crop: Some([
                            [0.0, (dims[0] - 1) as f32],
                            [3.5, (dims[1] - 1) as f32 - 4.0],
                            [0.0, (dims[2] - 1) as f32],
                        ]),
                        ..Default::default()
                    };
                    if mode == Mode::Xray {
                        s.window = Some(xray_window(&cpu, &v, &s, &cam, 160, 128));
                    }
                    let a = cpu.render(&s, &cam, 160, 128).unwrap().image;
                    let b = gpu.render(&s, &cam, 160, 128).unwrap();
                    worst.add(&a, &b, tolerance(p, mode, shade), format!("clipped {mode:?} shade {shade} cap {cap} pre-integrated {preintegrated} az {az}"));
                }
            }
        }
        worst.report(&format!("clipped, {p:?}"));
    }
}

/// Pre-integrated compositing (`preintegrated`), shaded or not, at fine and
/// coarse steps, on both filtering paths and with the block table in a
/// texture: the lobster with its default table, a thin spike of the table
/// on Marschner–Lobb and on a ramp (where sampling alone would miss it).
/// The spikes are a few data units wide, so the texture unit's 8-bit
/// weights move their opacity by far more than any tolerance would mean:
/// there the texture path is held on the lobster only, the shader paths
/// (the CPU's operations) on all three.
#[test]
fn preintegrated_renders_match_the_cpu() {
    let spike = |w: f32| TransferFunction {
        name: "spike".into(),
        colors: TransferFunction::resolve("viridis").unwrap().colors,
        opacity: vec![
            voxray_core::tf::OpacityPoint::new(0.0, 0.0),
            voxray_core::tf::OpacityPoint::new(0.5 - w, 0.0),
            voxray_core::tf::OpacityPoint::new(0.5, 0.9),
            voxray_core::tf::OpacityPoint::new(0.5 + w, 0.0),
            voxray_core::tf::OpacityPoint::new(1.0, 0.0),
        ],
    };
    let lobster = voxray_core::sample::lobster();
    let ml = synth::marschner_lobb(40).unwrap();
    let ramp = synth::ramp([24, 24, 60], 2, 1.0, 0.0).unwrap();
    let scenes: [(&Volume, Option<(f32, f32)>, Option<TransferFunction>); 3] = [
        (&lobster, None, None),
        (&ml, Some((0.0, 255.0)), Some(spike(0.01))),
        (&ramp, Some((0.0, 59.0)), Some(spike(0.004))),
    ];
    for ctx in [context(), shader_context(), texture_blocks_context()]
        .into_iter()
        .flatten()
    {
        let p = path_of(ctx);
        let mut worst = Worst::default();
        let scenes = if p == Path::Texture { &scenes[..1] } else { &scenes[..] };
        for (v, window, tf) in scenes {
            let gpu = GpuRenderer::new(ctx, *v).unwrap();
            let cpu = voxray_cpu::CpuRenderer::new(*v).unwrap();
            let cam = Camera::orbit(v.box_size(), &View { azimuth: 30.0, elevation: 25.0, ..View::default() }, 1.0).unwrap();
            for shade in [false, true] {
                for step in [0.7, 3.0] {
                    for interpolation in [Interpolation::Linear, Interpolation::Nearest] {
                        let s = RenderSettings {
                            mode: Mode::Composite,
                            interpolation,
                            shade,
                            step,
                            window: *window,
                            transfer_function: tf.clone(),
                            preintegrated: true,
                            ..Default::default()
                        };
                        let a = cpu.render(&s, &cam, 96, 80).unwrap().image;
                        let b = gpu.render(&s, &cam, 96, 80).unwrap();
                        hits_at_least(&a, 200, &v.name);
                        // The texture path's weights through a segment's two
                        // ends at once, opacity-corrected for step 3: worst
                        // mean 1.1e-3, max 30/255, 3.4 % past 2/255 (lobster, unshaded).
                        let t = match (p, shade) {
                            (Path::Texture, false) => Tolerance {
                                mean: 2e-3,
                                max: 40.0 / 255.0,
                                far: 2.0 / 255.0,
                                share: 0.05,
                            },
                            _ => tolerance(p, Mode::Composite, shade),
                        };
                        worst.add(
                            &a,
                            &b,
                            t,
                            format!("{} pre-integrated shade {shade} step {step} {interpolation:?}", v.name),
                        );
                    }
                }
            }
        }
        worst.report(&format!("pre-integrated, {p:?} ({})", ctx.describe()));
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
    let p = path_of(&ctx);
    let mut worst = Worst::default();
    for mode in Mode::ALL {
        for interpolation in [Interpolation::Nearest, Interpolation::Linear] {
            let mut s = RenderSettings {
                mode,
                interpolation,
                window: Some((40.0, 255.0)),
                iso_value: Some(60.0),
                shade: mode == Mode::Composite,
                ..Default::default()
            };
            if mode == Mode::Xray {
                s.window = Some(xray_window(&cpu, &v, &s, &cam, 96, 96));
            }
            worst.add(
                &cpu.render(&s, &cam, 96, 96).unwrap().image,
                &gpu.render(&s, &cam, 96, 96).unwrap(),
                tolerance(p, mode, s.shade),
                format!("GL {mode:?} {interpolation:?}"),
            );
        }
    }
    worst.report(&format!(
        "GL, {} filtering",
        if ctx.hw_filter { "texture" } else { "shader" }
    ));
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
        voxray_core::VoxelData::U8(vec![0; (max + 1) * 4].into()),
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
    for ctx in [context(), shader_context()].into_iter().flatten() {
        fragment_matches_compute(ctx);
    }
}

fn fragment_matches_compute(ctx: &GpuContext) {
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
            window: Some(if mode == Mode::Xray {
                (0.0, 20000.0)
            } else {
                (40.0, 255.0)
            }),
            iso_value: Some(60.0),
            shade: true,
            ..Default::default()
        };
        // An odd width checks the padded rows of the texture read-back.
        let a = gpu
            .render_with(voxray_gpu::Stage::Compute, &s, &cam, 77, 64)
            .unwrap();
        let b = gpu
            .render_with(voxray_gpu::Stage::Fragment, &s, &cam, 77, 64)
            .unwrap();
        assert_close(
            &a,
            &b,
            SAME,
            &format!("{mode:?}, hw filter {}", ctx.hw_filter),
        );
    }
}

#[test]
fn mip_walked_from_either_end_matches_the_cpu() {
    for ctx in [context(), shader_context()].into_iter().flatten() {
        mip_walked_from_either_end(ctx);
    }
}

fn mip_walked_from_either_end(ctx: &GpuContext) {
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
                let g = gpu.render(&s, &cam, 40, 40).unwrap();
                let c = cpu.render(&s, &cam, 40, 40).unwrap().image;
                assert_close(
                    &c,
                    &g,
                    tolerance(path_of(ctx), mode, false),
                    &format!(
                        "{mode:?} az {az} el {el} skip {skip}, hw filter {}",
                        ctx.hw_filter
                    ),
                );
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
        gpu.render_to_texture(&s, &cam, &texture).unwrap();
        let shown = read_display(ctx, &texture);
        let expected = gpu.render(&s, &cam, w, h).unwrap().to_rgb8();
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
    assert!(gpu.render_to_texture(&s, &cam, &texture).is_err());
}

/// Cubic B-spline sampling (`--interp cubic`) in every mode, shaded and
/// not: the shader's eight fetches (the texture unit's, or its own trilinear
/// ones) against the CPU's, with the dilated blocks on both sides.
#[test]
fn cubic_renders_match_the_cpu() {
    let lobster = voxray_core::sample::lobster();
    let ml = synth::marschner_lobb(40).unwrap();
    let scenes: [(&Volume, Option<(f32, f32)>); 2] = [(&lobster, None), (&ml, Some((0.0, 255.0)))];
    for ctx in [context(), shader_context(), texture_blocks_context()]
        .into_iter()
        .flatten()
    {
        let p = path_of(ctx);
        let mut worst = Worst::default();
        for (v, window) in &scenes {
            let gpu = GpuRenderer::new(ctx, *v).unwrap();
            let cpu = voxray_cpu::CpuRenderer::new(*v).unwrap();
            let cam = Camera::orbit(v.box_size(), &View { azimuth: 30.0, elevation: 25.0, ..View::default() }, 1.0).unwrap();
            for (mode, shade) in [
                (Mode::Xray, false),
                (Mode::Mip, false),
                (Mode::Minip, false),
                (Mode::Composite, false),
                (Mode::Composite, true),
                (Mode::Iso, false),
            ] {
                let s = RenderSettings {
                    mode,
                    interpolation: Interpolation::Cubic,
                    shade,
                    window: if mode == Mode::Xray { None } else { *window },
                    ..Default::default()
                };
                let a = cpu.render(&s, &cam, 96, 80).unwrap().image;
                let b = gpu.render(&s, &cam, 96, 80).unwrap();
                hits_at_least(&a, 200, &v.name);
                // The texture unit's weights (8-bit fractions on lavapipe, as
                // on most GPUs) at the eight fetches' sub-voxel positions:
                // measured worst X-ray mean 8.7e-5; MinIP 1.8 % of pixels past
                // 2/255, up to 128/255 where a sample crosses the clip
                // range's end; iso 7.4 % past 8/255 (mean 1.1e-2) where the
                // Marschner–Lobb field's surface grazes the rays.
                let t = match (p, mode) {
                    (Path::Texture, Mode::Xray) => Tolerance { mean: 2e-4, ..tolerance(p, mode, shade) },
                    (Path::Texture, Mode::Mip | Mode::Minip) => Tolerance {
                        max: 0.6,
                        share: 0.03,
                        ..tolerance(p, mode, shade)
                    },
                    (Path::Texture, Mode::Iso) => Tolerance {
                        mean: 2e-2,
                        share: 0.12,
                        ..tolerance(p, mode, shade)
                    },
                    // The shader's own fetches: the CPU's operations, a
                    // bisection step's rounding apart (worst 3.3e-5).
                    (_, Mode::Iso) => Tolerance { max: 1e-4, ..tolerance(p, mode, shade) },
                    _ => tolerance(p, mode, shade),
                };
                worst.add(&a, &b, t, format!("{} cubic {mode:?} shade {shade}", v.name));
            }
        }
        worst.report(&format!("cubic, {p:?} ({})", ctx.describe()));
    }
}

/// Several channels (`voxray_core::channels`) mixed in one ray, and a label
/// volume: composite shaded or not (capped under a clip plane too), MIP and
/// MinIP, with the block table in a buffer and in a texture. The channels
/// are sampled by the shader's own trilinear code on every context (the
/// packed texture is not filtered), so the shader path's tolerance holds.
#[test]
fn channels_and_labels_match_the_cpu() {
    use std::sync::Arc;
    use voxray_core::channels::{Channel, ChannelSettings, Channels, LabelVolume};
    let v = voxray_core::sample::lobster();
    let dims = v.dims;
    // A second channel on the lobster's grid: a ramp along x times the lobster
    // (so the two overlap and differ), and labels by value bands.
    let lob: Vec<f32> = match &v.data {
        voxray_core::VoxelData::U8(d) => d.iter().map(|&x| x as f32).collect(),
        _ => panic!("the lobster is 8-bit"),
    };
    let second = channels_second(&v);
    let bands: Vec<f32> = lob.iter().map(|&x| if x > 150.0 { 9.0 } else if x > 90.0 { 4.0 } else if x > 50.0 { 2.0 } else { 0.0 }).collect();
    let seg = Volume::new("bands", dims, v.spacing, voxray_core::VoxelData::F32(bands.into())).unwrap();
    let channels = Arc::new(
        Channels::new(&v, vec![Channel::Intensity(second), Channel::Labels(LabelVolume::from_volume(&seg).unwrap())]).unwrap(),
    );
    let mut cpu = voxray_cpu::CpuRenderer::new(&v).unwrap();
    cpu.set_channels(channels.clone()).unwrap();
    let size = v.box_size();
    for ctx in [context(), shader_context(), texture_blocks_context()].into_iter().flatten() {
        let mut gpu = GpuRenderer::new(ctx, &v).unwrap();
        gpu.set_channels(channels.clone()).unwrap();
        let t = if path_of(ctx) == Path::ShaderGl { tolerance(Path::ShaderGl, Mode::Composite, true) } else { tolerance(Path::Shader, Mode::Composite, true) };
        let mut worst = Worst::default();
        for (az, el) in [(30.0, 25.0), (-120.0, -15.0)] {
            let cam = Camera::orbit(size, &View { azimuth: az, elevation: el, ..View::default() }, 1.0).unwrap();
            for (mode, shade, cap, labels_shown) in [
                (Mode::Composite, false, false, true),
                (Mode::Composite, true, false, true),
                (Mode::Composite, true, true, true),
                (Mode::Composite, false, false, false),
                (Mode::Mip, false, false, false),
                (Mode::Minip, false, false, false),
            ] {
                let label = ChannelSettings { visible: labels_shown, hidden_labels: vec![4], label_opacity: 0.3, ..Default::default() };
                let s = RenderSettings {
                    mode,
                    shade,
                    cap,
                    step: 0.7,
                    transfer_function: Some(TransferFunction::resolve("viridis").unwrap()),
                    clip_planes: if cap { vec![[0.6, 0.0, 0.8, 0.6 * 0.6 * size.x + 0.8 * 0.6 * size.z]] } else { Vec::new() },
                    channels: vec![ChannelSettings { window: Some((30.0, 200.0)), ..Default::default() }, label],
                    ..Default::default()
                };
                // Labels are drawn in composite only.
                let s = if mode == Mode::Composite { s } else { RenderSettings { channels: s.channels[..1].to_vec(), ..s } };
                if mode != Mode::Composite {
                    // The two intensity channels alone.
                    let two = Arc::new(Channels::new(&v, vec![Channel::Intensity(channels_second(&v))]).unwrap());
                    let mut c2 = voxray_cpu::CpuRenderer::new(&v).unwrap();
                    c2.set_channels(two.clone()).unwrap();
                    let mut g2 = GpuRenderer::new(ctx, &v).unwrap();
                    g2.set_channels(two).unwrap();
                    let a = c2.render(&s, &cam, 120, 100).unwrap().image;
                    let b = g2.render(&s, &cam, 120, 100).unwrap();
                    worst.add(&a, &b, t, format!("channels {mode:?} az {az}"));
                    continue;
                }
                let a = cpu.render(&s, &cam, 120, 100).unwrap().image;
                let b = gpu.render(&s, &cam, 120, 100).unwrap();
                worst.add(&a, &b, t, format!("channels {mode:?} shade {shade} cap {cap} labels {labels_shown} az {az}"));
            }
        }
        worst.report(&format!("channels, {:?}", path_of(ctx)));
    }
}

/// The second channel of `channels_and_labels_match_the_cpu`.
fn channels_second(v: &Volume) -> Volume {
    let dims = v.dims;
    let voxray_core::VoxelData::U8(d) = &v.data else { panic!("the lobster is 8-bit") };
    let ramp: Vec<f32> = d.iter().enumerate().map(|(i, &x)| x as f32 * ((i % dims[0]) as f32 / dims[0] as f32)).collect();
    Volume::new("ramp", dims, v.spacing, voxray_core::VoxelData::F32(ramp.into())).unwrap()
}

/// The composite walk by block radii (raycast.wgsl's `march_radius`) passes
/// over transparent samples only: with skipping, the bytes of the walk
/// without, on volumes whose sparse windows give radii from 1 up, from views
/// along the axes (rays parallel to block faces, steps landing on faces) and
/// oblique ones, perspective and orthographic, shaded and pre-integrated, at
/// steps below and past a block's edge; through the compute stage and the
/// fragment stage with the block table in a texture.
#[test]
fn composite_skipping_by_block_radius_gives_the_bytes_of_no_skipping() {
    let volumes = [
        voxray_core::sample::lobster(),
        synth::marschner_lobb(40).unwrap(),
        synth::block_cubes([97, 81, 73], [1.0, 1.0, 1.25], 16).unwrap(),
        synth::sphere_distance([80, 72, 64], [1.0, 1.0, 1.25], 26.0).unwrap(),
    ];
    for ctx in [context(), texture_blocks_context()].into_iter().flatten() {
        for v in &volumes {
            let gpu = GpuRenderer::new(ctx, v).unwrap();
            let (lo, hi) = (v.value_range().0 as f32, v.value_range().1 as f32);
            let window = Some((lo + 0.6 * (hi - lo), hi));
            // The radii this window gives: some transparent, some wider than one block.
            let blocks = voxray_core::blocks::Blocks::new(v).unwrap();
            let tf = TransferFunction::resolve("viridis").unwrap();
            let table = tf.bake();
            let mask = blocks.transparent_mask(&table, window.unwrap());
            let radii = voxray_core::blocks::verdict_radii(blocks.count, &mask, voxray_core::blocks::RADIUS_CAP);
            // (The Marschner–Lobb field's ripples leave narrow stretches only.)
            assert!(
                v.name.starts_with("marschner")
                    || mask.iter().zip(&radii).any(|(&t, &r)| t && r > 1)
                    && mask.iter().zip(&radii).any(|(&t, &r)| !t && r > 1),
                "{}: the scene should have wide transparent and opaque stretches ({} transparent blocks of {}, radii {:?})",
                v.name,
                mask.iter().filter(|&&t| t).count(),
                mask.len(),
                radii.iter().fold([0usize; 9], |mut h, &r| {
                    h[r as usize] += 1;
                    h
                })
            );
            for (az, el, proj, step) in [
                (0.0, 0.0, Projection::Orthographic, 0.5),
                (90.0, 0.0, Projection::Perspective, 1.0),
                (0.0, 90.0, Projection::Orthographic, 2.0),
                (33.0, 21.0, Projection::Perspective, 0.37),
                (-128.0, -47.0, Projection::Orthographic, 11.0),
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
                for (shade, preintegrated) in [(false, false), (true, false), (false, true)] {
                    // The fragment stage walks the same way: one setting there.
                    if ctx.texture_blocks && (shade || preintegrated) {
                        continue;
                    }
                    let s = RenderSettings {
                        mode: Mode::Composite,
                        window,
                        transfer_function: Some(tf.clone()),
                        shade,
                        preintegrated,
                        step,
                        ..Default::default()
                    };
                    let off = RenderSettings {
                        empty_space_skipping: false,
                        ..s.clone()
                    };
                    let (a, b) = if ctx.texture_blocks {
                        (
                            gpu.render_with(voxray_gpu::Stage::Fragment, &s, &cam, 56, 48).unwrap(),
                            gpu.render_with(voxray_gpu::Stage::Fragment, &off, &cam, 56, 48).unwrap(),
                        )
                    } else {
                        (
                            gpu.render(&s, &cam, 56, 48).unwrap(),
                            gpu.render(&off, &cam, 56, 48).unwrap(),
                        )
                    };
                    assert!(
                        a.pixels.iter().any(|p| p[3] > 0.05),
                        "{}: az {az} el {el}: nothing drawn",
                        v.name
                    );
                    assert_eq!(
                        a.pixels, b.pixels,
                        "{} az {az} el {el} {proj:?} step {step} shade {shade} preint {preintegrated}, texture blocks {}",
                        v.name, ctx.texture_blocks
                    );
                }
            }
        }
    }
}
