//! The grid of settings, and running it: every setting rendered, timed and
//! compared with the reference.

use crate::metrics;
use crate::resample::{self, Rect};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use voxray_core::{
    Camera, Error, Image, Interpolation, RenderSettings, Renderer, Result, View, Volume,
};

/// Step of the reference rendering, in voxel units.
pub const REFERENCE_STEP: f32 = 0.05;

/// Which renderer a setting runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The CPU reference raycaster.
    Cpu,
    /// The GPU raycaster.
    Gpu,
}

impl Backend {
    /// `cpu` or `gpu`, as ids and the JSON spell it.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }
}

/// One point of the grid: what differs from the base settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Setting {
    /// The renderer.
    pub backend: Backend,
    /// How samples are read (nearest, trilinear or cubic B-spline).
    pub interpolation: Interpolation,
    /// Ray step in voxel units.
    pub step: f32,
    /// Edge of the square image rendered, in pixels.
    pub size: u32,
    /// Opacity correction for the step (off only in the uncorrected series).
    pub opacity_correction: bool,
    /// Pre-integrated transfer function (composite only; on only in the
    /// pre-integrated series, or when the base settings ask for it).
    pub preintegrated: bool,
}

impl Setting {
    /// `nearest`, `linear` or `cubic`.
    pub fn interp(&self) -> &'static str {
        self.interpolation.name()
    }
    /// A file-name-safe identifier, unique within a grid.
    pub fn id(&self) -> String {
        format!(
            "{}-{}-step{}-{}px{}",
            self.backend.name(),
            self.interp(),
            fmt_step(self.step),
            self.size,
            if self.opacity_correction {
                ""
            } else {
                "-uncorrected"
            }
        ) + if self.preintegrated { "-preint" } else { "" }
    }
    /// The setting in words, for tables and captions.
    pub fn label(&self) -> String {
        format!(
            "{} {} step {} {}²{}",
            self.backend.name().to_uppercase(),
            self.interp(),
            fmt_step(self.step),
            self.size,
            if self.opacity_correction {
                ""
            } else {
                " no opacity correction"
            }
        ) + if self.preintegrated {
            " pre-integrated"
        } else {
            ""
        }
    }
}

/// A step as the shortest decimal that reads back as the same f32.
pub fn fmt_step(s: f32) -> String {
    format!("{s}")
}

/// What a series sweeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sweep {
    /// The step size, at the native image size.
    Step,
    /// The image size, at the base step.
    Size,
}

/// Settings that differ in one parameter, drawn as one line in the plots
/// and one row of the image grids.
#[derive(Clone, Debug, Serialize)]
pub struct Series {
    /// The line's name in the plots and grids (`CPU linear`, `GPU linear sizes`, ...).
    pub name: String,
    /// What the series sweeps.
    pub sweep: Sweep,
    /// Indices into the study's measurements, in sweep order.
    pub members: Vec<usize>,
}

/// What to study.
#[derive(Clone, Debug)]
pub struct Config {
    /// Everything but the swept parameters (mode, transfer function, window, shading…).
    pub base: RenderSettings,
    /// The orbit camera's view (unless `camera` is given).
    pub view: View,
    /// A camera to use instead of the orbit camera of `view` (gallery presets
    /// with their own view direction).
    pub camera: Option<Camera>,
    /// Edge of the full-size (native) square image.
    pub native: u32,
    /// The steps the step series sweep, in voxel units.
    pub steps: Vec<f32>,
    /// Image edges as fractions of the native one.
    pub size_factors: Vec<f32>,
    /// Frames rendered and thrown away before timing.
    pub warmup: usize,
    /// Frames timed per setting (the median is reported).
    pub frames: usize,
    /// GPU series (when a GPU context is passed to `run`).
    pub gpu: bool,
    /// Region shown enlarged; None: found in the reference.
    pub detail: Option<Rect>,
    /// Made by `quick`: the GPU's step series then sample linearly only.
    pub quick: bool,
    /// A volume to render the reference from instead of the one studied:
    /// the same field sampled finer (the same box), so that the reference
    /// stands for the field itself rather than for linear interpolation of
    /// the studied voxels (what a smoothing filter such as the cubic
    /// B-spline is judged against).
    pub reference_volume: Option<Arc<Volume>>,
}

impl Config {
    /// The native edge for a volume: its largest dimension in voxels, so a
    /// voxel spans about a pixel at zoom 1.
    pub fn native_for(volume: &Volume) -> u32 {
        volume.dims.iter().copied().max().unwrap_or(1) as u32
    }

    /// The full grid.
    pub fn full(base: RenderSettings, view: View, native: u32) -> Config {
        Config {
            base,
            view,
            camera: None,
            native,
            steps: vec![0.1, 0.25, 0.5, 1.0, 2.0, 5.0],
            size_factors: vec![0.25, 0.5, 1.0, 2.0],
            warmup: 1,
            frames: 5,
            gpu: true,
            detail: None,
            quick: false,
            reference_volume: None,
        }
    }

    /// A reduced grid that runs in well under a minute: fewer steps, no 2×
    /// size, fewer frames, the GPU on linear sampling only.
    pub fn quick(base: RenderSettings, view: View, native: u32) -> Config {
        Config {
            steps: vec![0.25, 0.5, 1.0, 2.0, 5.0],
            size_factors: vec![0.25, 0.5, 1.0],
            frames: 2,
            quick: true,
            ..Config::full(base, view, native)
        }
    }

    /// The image edge at `factor` times the native one, in pixels (at least 4).
    pub fn size(&self, factor: f32) -> u32 {
        ((self.native as f32 * factor).round() as u32).max(4)
    }

    /// The base point of the sweeps: the base settings' step and
    /// interpolation on the CPU at native size, corrected.
    pub fn base_setting(&self) -> Setting {
        Setting {
            backend: Backend::Cpu,
            interpolation: self.base.interpolation,
            step: self.base.step,
            size: self.native,
            opacity_correction: true,
            preintegrated: self.base.preintegrated && self.base.mode == voxray_core::Mode::Composite,
        }
    }

    /// The reference: step 0.05, linear, native size, corrected, on the CPU.
    pub fn reference(&self) -> Setting {
        Setting {
            backend: Backend::Cpu,
            interpolation: Interpolation::Linear,
            step: REFERENCE_STEP,
            size: self.native,
            opacity_correction: true,
            preintegrated: false,
        }
    }

    /// Checks the grid: a native edge of 4 to 4096 pixels, positive steps, at least
    /// one timed frame, and a detail region inside the native image.
    pub fn validate(&self) -> Result<()> {
        if self.native < 4 || self.native > 4096 {
            return Err(Error::invalid(format!(
                "the native image edge must be between 4 and 4096 pixels, got {}",
                self.native
            )));
        }
        if self.steps.is_empty() || self.steps.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::invalid("the steps must be positive numbers"));
        }
        if self.frames == 0 {
            return Err(Error::invalid("--frames must be at least 1"));
        }
        if let Some(r) = self.detail {
            if r.w == 0 || r.h == 0 || r.x + r.w > self.native || r.y + r.h > self.native {
                return Err(Error::invalid(format!(
                    "--detail {},{},{},{} does not fit in the {n}×{n} native image",
                    r.x,
                    r.y,
                    r.w,
                    r.h,
                    n = self.native
                )));
            }
        }
        Ok(())
    }

    /// The grid: each setting once, grouped into series. GPU series only
    /// when `gpu` is true.
    pub fn grid(&self, gpu: bool) -> (Vec<Setting>, Vec<Series>) {
        let mut settings: Vec<Setting> = Vec::new();
        let mut series = Vec::new();
        let add = |s: Setting, settings: &mut Vec<Setting>| -> usize {
            match settings.iter().position(|x| *x == s) {
                Some(i) => i,
                None => {
                    settings.push(s);
                    settings.len() - 1
                }
            }
        };
        let base = self.base_setting();
        let mut backends = vec![Backend::Cpu];
        if gpu && self.gpu {
            backends.push(Backend::Gpu);
        }
        for &backend in &backends {
            for interpolation in [
                Interpolation::Linear,
                Interpolation::Nearest,
                Interpolation::Cubic,
            ] {
                // The quick grid times the GPU with linear sampling only.
                if backend == Backend::Gpu && interpolation != Interpolation::Linear && self.quick {
                    continue;
                }
                let members = self
                    .steps
                    .iter()
                    .map(|&step| {
                        let s = Setting {
                            backend,
                            interpolation,
                            step,
                            ..base
                        };
                        add(s, &mut settings)
                    })
                    .collect();
                series.push(Series {
                    name: format!(
                        "{} {}",
                        backend.name().to_uppercase(),
                        interpolation.name()
                    ),
                    sweep: Sweep::Step,
                    members,
                });
            }
        }
        // Pre-integration against sampling (whichever the base is not), and
        // opacity correction off: composite only, where they matter.
        if self.base.mode == voxray_core::Mode::Composite {
            let preintegrated = !base.preintegrated;
            let members = self
                .steps
                .iter()
                .map(|&step| {
                    let s = Setting {
                        step,
                        preintegrated,
                        ..base
                    };
                    add(s, &mut settings)
                })
                .collect();
            series.push(Series {
                name: format!(
                    "CPU {}{}",
                    base.interp(),
                    if preintegrated { " pre-integrated" } else { " sampled" }
                ),
                sweep: Sweep::Step,
                members,
            });
        }
        if self.base.mode == voxray_core::Mode::Composite {
            let members = self
                .steps
                .iter()
                .map(|&step| {
                    let s = Setting {
                        step,
                        opacity_correction: false,
                        ..base
                    };
                    add(s, &mut settings)
                })
                .collect();
            series.push(Series {
                name: format!("CPU {} uncorrected", base.interp()),
                sweep: Sweep::Step,
                members,
            });
        }
        for &backend in &backends {
            let members = self
                .size_factors
                .iter()
                .map(|&f| {
                    let s = Setting {
                        backend,
                        size: self.size(f),
                        ..base
                    };
                    add(s, &mut settings)
                })
                .collect();
            series.push(Series {
                name: format!("{} {} sizes", backend.name().to_uppercase(), base.interp()),
                sweep: Sweep::Size,
                members,
            });
        }
        (settings, series)
    }

    fn settings_for(&self, s: &Setting) -> RenderSettings {
        RenderSettings {
            step: s.step,
            interpolation: s.interpolation,
            opacity_correction: s.opacity_correction,
            preintegrated: s.preintegrated,
            ..self.base.clone()
        }
    }
}

/// Files of one setting, relative to the report's folder.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Files {
    /// As rendered, at its own size.
    pub image: String,
    /// Resized to the native size (what was compared); the same as `image` at native size.
    pub compared: String,
    /// Difference from the reference as a heat map (`metrics::diff_heat`, gain
    /// `DIFF_GAIN`), at the native size.
    pub diff: String,
    /// The detail region of `compared`, at 1× (the report enlarges it).
    pub detail: String,
    /// The detail region of `diff`, at 1×.
    pub detail_diff: String,
}

/// One setting's figures.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    /// `Setting::id`: the stem of its image files.
    pub id: String,
    /// `Setting::label`: the setting in words.
    pub label: String,
    /// What was rendered.
    pub setting: Setting,
    /// Median time of the timed frames, in milliseconds.
    pub median_ms: f64,
    /// Fastest timed frame, in milliseconds.
    pub min_ms: f64,
    /// Slowest timed frame, in milliseconds.
    pub max_ms: f64,
    /// Frames timed.
    pub frames: usize,
    /// Samples the rays span per frame (the CPU's count; the same formula for the GPU).
    pub samples_per_frame: u64,
    /// `samples_per_frame` over the median time.
    pub samples_per_s: f64,
    /// Against the reference; +∞ for an identical image.
    pub psnr_db: f64,
    /// SSIM against the reference (1 for an identical image).
    pub ssim: f64,
    /// Mean opacity of the image, and its difference from the reference's.
    pub mean_alpha: f64,
    /// `mean_alpha` minus the reference's: above 0 is more opaque than the reference.
    pub alpha_bias: f64,
    /// Size series: PSNR of the resized image against the native rendering
    /// with the same settings (None elsewhere).
    pub psnr_vs_native_db: Option<f64>,
    /// Its images, relative to the report's folder.
    pub files: Files,
}

/// The reference rendering.
#[derive(Clone, Debug, Serialize)]
pub struct Reference {
    /// Step `REFERENCE_STEP`, linear, native size, corrected, on the CPU.
    pub setting: Setting,
    /// Time of its one frame, in milliseconds.
    pub ms: f64,
    /// Mean opacity of the image.
    pub mean_alpha: f64,
    /// Its image, relative to the report's folder.
    pub image: String,
    /// Its detail region at 1×, relative to the report's folder.
    pub detail: String,
    /// The volume it was rendered from when not the studied one
    /// (`Config::reference_volume`): its name and voxels per axis.
    pub volume: Option<(String, [usize; 3])>,
}

/// A finished study: what was run, on what, and the figures.
#[derive(Clone, Debug, Serialize)]
pub struct Study {
    /// The volume's name.
    pub volume: String,
    /// The volume's voxels along x, y and z.
    pub dims: [usize; 3],
    /// The volume's spacing along x, y and z.
    pub spacing: [f64; 3],
    /// The base settings' mode (`Mode::name`).
    pub mode: String,
    /// The base settings' transfer function by name; None: grey.
    pub transfer_function: Option<String>,
    /// Whether the base settings shade.
    pub shade: bool,
    /// The view's azimuth and elevation (degrees) and zoom.
    pub view: [f32; 3],
    /// Edge of the native square image, in pixels.
    pub native: u32,
    /// Whether the reduced grid ran (`Config::quick`).
    pub quick: bool,
    /// Frames rendered and thrown away before timing, per setting (at least 1).
    pub warmup: usize,
    /// The CPU's model name (the architecture where unknown).
    pub cpu: String,
    /// The machine's available parallelism (rayon's default thread count).
    pub threads: usize,
    /// The GPU adapter (`GpuContext::describe`); None for a CPU-only study.
    pub gpu: Option<String>,
    /// The region shown enlarged, in native-image pixels.
    pub detail: Rect,
    /// How many times the report enlarges the detail (to about 256 pixels, at least 2).
    pub detail_zoom: u32,
    /// The reference rendering.
    pub reference: Reference,
    /// One per setting of the grid.
    pub measurements: Vec<Measurement>,
    /// The grid's series: settings that differ in one parameter.
    pub series: Vec<Series>,
    /// The base setting's index in `measurements`.
    pub base: usize,
}

/// A CPU renderer, and a GPU one when a context is given.
struct Renderers {
    cpu: Box<dyn Renderer>,
    gpu: Option<Box<dyn Renderer>>,
}

impl Renderers {
    /// A frame and the samples its rays span (counted by the CPU as it
    /// renders; for the GPU, here).
    fn frame(
        &self,
        volume: &Volume,
        backend: Backend,
        settings: &RenderSettings,
        camera: &Camera,
        size: u32,
    ) -> Result<(Image, u64)> {
        let r = match backend {
            Backend::Cpu => &self.cpu,
            Backend::Gpu => self
                .gpu
                .as_ref()
                .expect("GPU series only with a GPU renderer"),
        };
        let frame = r.render(settings, camera, size, size)?;
        let n = match frame.stats {
            Some(s) => s.samples,
            None => {
                let dt = settings.step * volume.unit_step() as f32;
                voxray_core::camera::count_samples(camera, volume.box_size(), dt, size, size)
            }
        };
        Ok((frame.image, n))
    }
}

/// How far the study has got: (renders done, renders in all, what is rendering).
pub type Progress<'a> = &'a dyn Fn(usize, usize, &str);

/// Renders the grid, writing the images into `out/images/`, and returns the
/// figures. `gpu`: the context for the GPU series (None: CPU only).
pub fn run(
    volume: &Arc<Volume>,
    config: &Config,
    gpu: Option<&Arc<voxray_gpu::GpuContext>>,
    out: &Path,
    progress: Progress,
) -> Result<Study> {
    config.validate()?;
    let gpu = if config.gpu { gpu } else { None };
    let images = out.join("images");
    std::fs::create_dir_all(&images).map_err(|e| Error::io(&images, e))?;
    let renderers = Renderers {
        cpu: Box::new(voxray_cpu::CpuRenderer::new(volume.clone())?),
        gpu: match gpu {
            Some(ctx) => Some(Box::new(voxray_gpu::GpuRenderer::new(
                ctx.clone(),
                volume.clone(),
            )?)),
            None => None,
        },
    };
    let (settings, series) = config.grid(gpu.is_some());
    let n = config.native;
    let camera = match config.camera {
        Some(c) => c,
        None => Camera::orbit(volume.box_size(), &config.view, 1.0)?,
    };
    let total = 1 + settings.len() * (config.warmup.max(1) + config.frames);
    let mut done = 0;

    // The reference.
    let ref_setting = config.reference();
    progress(done, total, "reference");
    let t = Instant::now();
    let (ref_image, _) = match &config.reference_volume {
        Some(rv) => {
            let (a, b) = (volume.box_size(), rv.box_size());
            if (a - b).length() > 1e-3 * a.length() {
                return Err(Error::invalid(format!(
                    "the reference volume {} spans {:.4}×{:.4}×{:.4}, not the studied volume's {:.4}×{:.4}×{:.4}: it must be the same field sampled on the same box",
                    rv.name, b.x, b.y, b.z, a.x, a.y, a.z
                )));
            }
            let r = Renderers {
                cpu: Box::new(voxray_cpu::CpuRenderer::new(rv.clone())?),
                gpu: None,
            };
            r.frame(rv, Backend::Cpu, &config.settings_for(&ref_setting), &camera, n)?
        }
        None => renderers.frame(
            volume,
            Backend::Cpu,
            &config.settings_for(&ref_setting),
            &camera,
            n,
        )?,
    };
    let ref_ms = t.elapsed().as_secs_f64() * 1e3;
    done += 1;
    let ref_rgb = ref_image.to_rgb8();
    let ref_alpha = metrics::mean_alpha(&ref_image);
    let detail = config
        .detail
        .unwrap_or_else(|| resample::finest_detail(&ref_rgb, n, n, (n / 4).max(4)));
    let zoom = (256 / detail.w.max(detail.h)).max(2);
    let write = |name: &str, w: u32, h: u32, rgb: &[u8]| -> Result<String> {
        write_png(&images.join(name), w, h, rgb)?;
        Ok(format!("images/{name}"))
    };
    let write_detail = |name: &str, rgb: &[u8]| -> Result<String> {
        // Stored at 1×: the report enlarges it (pixelated), which keeps the files small.
        let d = resample::crop_enlarge(rgb, n, detail, 1);
        write(name, detail.w, detail.h, &d)
    };
    let reference = Reference {
        setting: ref_setting,
        ms: ref_ms,
        mean_alpha: ref_alpha,
        image: write("reference.png", n, n, &ref_rgb)?,
        detail: write_detail("reference-detail.png", &ref_rgb)?,
        volume: config
            .reference_volume
            .as_ref()
            .map(|v| (v.name.clone(), v.dims)),
    };

    let mut measurements = Vec::with_capacity(settings.len());
    let mut native_rgb: Vec<(Setting, Vec<u8>)> = Vec::new();
    for s in &settings {
        let label = s.label();
        let rs = config.settings_for(s);
        let mut image = None;
        let mut samples = 0;
        for _ in 0..config.warmup.max(1) {
            progress(done, total, &label);
            let (img, count) = renderers.frame(volume, s.backend, &rs, &camera, s.size)?;
            image.get_or_insert(img);
            samples = count;
            done += 1;
        }
        let mut times = Vec::with_capacity(config.frames);
        for _ in 0..config.frames {
            progress(done, total, &label);
            let t = Instant::now();
            let _ = renderers.frame(volume, s.backend, &rs, &camera, s.size)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            done += 1;
        }
        let image = image.expect("at least one frame");
        let id = s.id();
        let own_rgb = image.to_rgb8();
        let compared = resample::resize(&image, n, n);
        let rgb = compared.to_rgb8();
        let diff = metrics::diff_heat(&rgb, &ref_rgb, DIFF_GAIN);
        let mean_alpha = metrics::mean_alpha(&compared);
        let files = Files {
            image: write(&format!("{id}.png"), s.size, s.size, &own_rgb)?,
            compared: if s.size == n {
                format!("images/{id}.png")
            } else {
                write(&format!("{id}-full.png"), n, n, &rgb)?
            },
            diff: write(&format!("{id}-diff.png"), n, n, &diff)?,
            detail: write_detail(&format!("{id}-detail.png"), &rgb)?,
            detail_diff: write_detail(&format!("{id}-detail-diff.png"), &diff)?,
        };
        let median_ms = median(&mut times.clone());
        measurements.push(Measurement {
            id,
            label,
            setting: *s,
            median_ms,
            min_ms: times.iter().copied().fold(f64::INFINITY, f64::min),
            max_ms: times.iter().copied().fold(0.0, f64::max),
            frames: config.frames,
            samples_per_frame: samples,
            samples_per_s: if median_ms > 0.0 {
                samples as f64 / (median_ms / 1e3)
            } else {
                0.0
            },
            psnr_db: metrics::psnr(&rgb, &ref_rgb),
            ssim: metrics::ssim(&rgb, &ref_rgb, n, n),
            mean_alpha,
            alpha_bias: mean_alpha - ref_alpha,
            psnr_vs_native_db: None,
            files,
        });
        if s.size == n {
            native_rgb.push((*s, rgb));
        }
    }
    // Enlarged (or shrunk) renderings against the native one of the same settings.
    for m in &mut measurements {
        if m.setting.size == n {
            continue;
        }
        let native = Setting {
            size: n,
            ..m.setting
        };
        if let Some((_, nat)) = native_rgb.iter().find(|(s, _)| *s == native) {
            let path = out.join(&m.files.compared);
            let (_, _, rgb) = voxray_core::image::read_png_rgb8(&path)?;
            m.psnr_vs_native_db = Some(metrics::psnr(&rgb, nat));
        }
    }
    progress(total, total, "done");
    let base_setting = config.base_setting();
    let base = settings
        .iter()
        .position(|s| *s == base_setting)
        .unwrap_or(0);
    Ok(Study {
        volume: volume.name.clone(),
        dims: volume.dims,
        spacing: volume.spacing,
        mode: config.base.mode.name().to_string(),
        transfer_function: config
            .base
            .transfer_function
            .as_ref()
            .map(|t| t.name.clone()),
        shade: config.base.shade,
        view: [config.view.azimuth, config.view.elevation, config.view.zoom],
        native: n,
        quick: config.quick,
        warmup: config.warmup.max(1),
        cpu: cpu_name(),
        threads: rayon_threads(),
        gpu: gpu.map(|g| g.describe()),
        detail,
        detail_zoom: zoom,
        reference,
        measurements,
        series,
        base,
    })
}

/// 8-bit RGB PNG, compressed harder than the core writer does: the report
/// holds many images, and this makes them a third smaller or so.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let bad = |e: png::EncodingError| Error::file(path, e.to_string());
    let mut wr = enc.write_header().map_err(bad)?;
    wr.write_image_data(rgb).map_err(bad)?;
    wr.finish().map_err(bad)
}

/// Gain of the difference images: a channel off by 64 of 255 shows white.
pub const DIFF_GAIN: f32 = 4.0;

fn rayon_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// The CPU's model name (Linux), for the report's header.
fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The median of `v` (sorted in place); 0 for an empty slice.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}
