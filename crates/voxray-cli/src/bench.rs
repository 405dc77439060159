//! `voxray bench`: the benchmark scene of shared/bench/peers/SCENE.md (or any
//! volume), timed per mode. Frame 0 (building the empty-space blocks, first
//! touch of the volume) is reported apart; then `--frames` frames, each after
//! turning the camera by 360/frames degrees.
//!
//! A given volume is seen with the rendering options' orbit camera, or with
//! `--scene-camera` with the scene's camera rule (what
//! `scripts/bench_vs_peers.sh` uses to time other volumes side by side with
//! VTK: `scripts/peer_vtk_scene.py` builds the same camera).

use crate::args::{check_options_act, parse_size, Backend, Given, RenderArgs, VolumeArgs};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::time::Instant;
use voxray_core::{Camera, Error, Mode, RenderSettings, Result, Vec3};

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchMode {
    Composite,
    CompositeShaded,
    Mip,
    Iso,
    Xray,
    Minip,
}

impl BenchMode {
    fn name(self) -> &'static str {
        match self {
            BenchMode::Composite => "composite",
            BenchMode::CompositeShaded => "composite-shaded",
            BenchMode::Mip => "mip",
            BenchMode::Iso => "iso",
            BenchMode::Xray => "xray",
            BenchMode::Minip => "minip",
        }
    }
    fn mode(self) -> Mode {
        match self {
            BenchMode::Composite | BenchMode::CompositeShaded => Mode::Composite,
            BenchMode::Mip => Mode::Mip,
            BenchMode::Iso => Mode::Iso,
            BenchMode::Xray => Mode::Xray,
            BenchMode::Minip => Mode::Minip,
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum GpuStage {
    Compute,
    Fragment,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// A volume to time instead of the benchmark scene (with the rendering options given;
    /// the camera of those options, or the scene's with --scene-camera).
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// One mode only (default: composite, composite-shaded, mip, iso).
    #[arg(long = "mode", value_enum)]
    pub bench_mode: Option<BenchMode>,
    /// Frames timed after frame 0.
    #[arg(long, default_value_t = 20)]
    pub frames: u32,
    /// Edge of the Marschner–Lobb volume of the benchmark scene.
    #[arg(long, default_value_t = 256)]
    pub volume_size: usize,
    /// GPU backend: cast the rays in a compute or a fragment shader.
    #[arg(long, value_enum, default_value = "fragment")]
    pub gpu_stage: GpuStage,
    /// Save frame 0 of each mode as DIR/bench_MODE_BACKEND.png.
    #[arg(long, value_name = "DIR")]
    pub png_dir: Option<std::path::PathBuf>,
    /// With INPUT: the benchmark scene's camera (SCENE.md: from the centre along
    /// (1.6, 0.9, 1.2), view up +z, 30° perspective fitted to the bounding sphere
    /// as VTK's ResetCamera, turned about +z) instead of the orbit camera.
    #[arg(long)]
    pub scene_camera: bool,
    /// Rendering options (used with a given volume; the scene fixes its own).
    #[command(flatten)]
    pub render: RenderArgs,
}

/// Settings of the benchmark scene for one mode.
pub fn scene_settings(mode: BenchMode) -> RenderSettings {
    voxray_study::scene::settings(mode.mode(), mode == BenchMode::CompositeShaded)
}

/// The render options the benchmark scene fixes itself (SCENE.md).
const SCENE_FIXES: &[&str] = &[
    "interp",
    "preintegrated",
    "cap",
    "step",
    "window",
    "clip_range",
    "clip_plane",
    "crop",
    "tf",
    "iso",
    "iso_color",
    "projection",
    "fov",
    "zoom",
    "azimuth",
    "elevation",
    "view",
    "background",
    "ambient",
    "diffuse",
    "specular",
    "shininess",
    "opacity_correction",
    "alpha_exponent",
    "early_termination",
    "jitter",
];

/// The camera options `--scene-camera` replaces.
const CAMERA_OPTIONS: &[&str] = &["projection", "fov", "zoom", "azimuth", "elevation", "view"];

/// The modes to time: every option given must act (or it is refused).
fn modes(args: &BenchArgs, given: &Given, custom: bool) -> Result<Vec<BenchMode>> {
    if !(1..=100_000).contains(&args.frames) {
        return Err(Error::invalid(format!(
            "--frames must be 1 to 100000, got {}",
            args.frames
        )));
    }
    // The image size: the scene's is 512×512 unless given (as its volume's edge is).
    parse_size(&args.render.size)?;
    if custom {
        if given.has("volume_size") {
            return Err(Error::invalid(
                "--volume-size sizes the benchmark scene's volume; it does nothing with INPUT or --sample",
            ));
        }
        if args.scene_camera {
            let camera = given.among(CAMERA_OPTIONS);
            if !camera.is_empty() {
                return Err(Error::invalid(format!(
                    "--scene-camera fixes the camera (SCENE.md), so {} would do nothing",
                    camera.join(", ")
                )));
            }
        }
    } else {
        if args.scene_camera {
            return Err(Error::invalid(
                "--scene-camera gives INPUT the benchmark scene's camera; the scene has it already",
            ));
        }
        if !(2..=2048).contains(&args.volume_size) {
            return Err(Error::invalid(format!(
                "--volume-size must be 2 to 2048 voxels, got {}",
                args.volume_size
            )));
        }
        let fixed = given.among(SCENE_FIXES);
        if !fixed.is_empty() {
            return Err(Error::invalid(format!(
                "the benchmark scene fixes its own rendering options (SCENE.md), so {} would do nothing; pass INPUT or --sample to time your own settings",
                fixed.join(", ")
            )));
        }
    }
    if given.has("gpu_stage") && args.render.backend == Backend::Cpu {
        return Err(Error::invalid(
            "--gpu-stage picks the GPU's shader stage; it does nothing with --backend cpu",
        ));
    }
    let shade = given.has("shade");
    Ok(match (args.bench_mode, shade) {
        // --shade on composite times the shaded scene.
        (Some(BenchMode::Composite | BenchMode::CompositeShaded), true) => {
            vec![BenchMode::CompositeShaded]
        }
        (Some(m), true) => {
            return Err(Error::invalid(format!(
                "--shade shades composite renders; it does nothing with --mode {}",
                m.name()
            )))
        }
        (None, true) => {
            return Err(Error::invalid(
                "--shade needs --mode composite (or --mode composite-shaded); the default run already times shaded compositing",
            ))
        }
        (Some(m), false) => {
            if custom {
                check_options_act(given, m.mode(), m == BenchMode::CompositeShaded)?;
            }
            vec![m]
        }
        (None, false) => vec![
            BenchMode::Composite,
            BenchMode::CompositeShaded,
            BenchMode::Mip,
            BenchMode::Iso,
        ],
    })
}

pub fn run(args: &BenchArgs, given: &Given) -> Result<()> {
    args.volume.check_one_volume("bench")?;
    let custom = args.volume.has_input();
    let modes = modes(args, given, custom)?;
    args.render.install_threads()?;
    let t = Instant::now();
    let volume = std::sync::Arc::new(if custom {
        args.volume.load()?
    } else {
        voxray_core::synth::marschner_lobb(args.volume_size)?
    });
    let prep_ms = t.elapsed().as_secs_f64() * 1e3;
    let (w, h) = parse_size(&args.render.size)?;
    let threads = rayon::current_num_threads();
    let gpu = match crate::backend::choose(args.render.backend, true)? {
        crate::backend::Chosen::Gpu(ctx) => Some(ctx),
        crate::backend::Chosen::Cpu => None,
    };
    let backend_name = if gpu.is_some() { "gpu" } else { "cpu" };
    let device = match &gpu {
        Some(ctx) => format!("gpu backend on {}", ctx.describe()),
        None => format!("cpu backend, {threads} threads"),
    };
    let [x, y, z] = volume.dims;
    let with_scene_camera = !custom || args.scene_camera;
    eprintln!(
        "voxray bench: {} {x}×{y}×{z} {} ({:.0} ms to {}), {w}×{h}, {} camera, {} frames + frame 0, {device}",
        volume.name,
        volume.scalar_type(),
        prep_ms,
        if custom { "load" } else { "generate" },
        if with_scene_camera { "scene" } else { "orbit" },
        args.frames
    );
    let mut rows = Vec::new();
    for mode in modes {
        let settings = if custom {
            let mut s = args.render.settings(mode.mode())?;
            s.shade = mode == BenchMode::CompositeShaded;
            s
        } else {
            scene_settings(mode)
        };
        let (camera, focal, axis) = if with_scene_camera {
            let (cam, focal) = voxray_study::scene::camera(&volume, w as f32 / h as f32)?;
            (cam, focal, Vec3::new(0.0, 0.0, 1.0))
        } else {
            let cam = args.render.camera(&volume, w, h)?;
            (cam, volume.box_size() * 0.5, cam.up)
        };
        let t0 = Instant::now();
        let renderer = match &gpu {
            Some(ctx) => Renderer::Gpu(
                voxray_gpu::GpuRenderer::new(ctx.clone(), volume.clone())?,
                match args.gpu_stage {
                    GpuStage::Compute => voxray_gpu::Stage::Compute,
                    GpuStage::Fragment => voxray_gpu::Stage::Fragment,
                },
            ),
            None => Renderer::Cpu(voxray_cpu::CpuRenderer::new(volume.clone())?),
        };
        let (first, _) = renderer.frame(&settings, &camera, w, h)?;
        let first_ms = t0.elapsed().as_secs_f64() * 1e3;
        if let Some(dir) = &args.png_dir {
            std::fs::create_dir_all(dir).map_err(|e| voxray_core::Error::io(dir, e))?;
            first.save_png(dir.join(format!("bench_{}_{backend_name}.png", mode.name())))?;
        }
        let mut times = Vec::new();
        let (mut samples, mut evaluated) = (0u64, None::<u64>);
        let mut cam = camera;
        let step = 360.0 / args.frames.max(1) as f32;
        let dt = settings.step * volume.unit_step() as f32;
        for _ in 0..args.frames {
            cam = cam.rotate_about(focal, axis, step);
            let t = Instant::now();
            let (_, stats) = renderer.frame(&settings, &cam, w, h)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            // The CPU counts its samples as it renders; for the GPU count them here.
            match stats {
                Some(s) => {
                    samples += s.samples;
                    *evaluated.get_or_insert(0) += s.evaluated;
                }
                None => {
                    samples += voxray_core::camera::count_samples(&cam, volume.box_size(), dt, w, h)
                }
            }
        }
        let frames = args.frames.max(1) as f64;
        let median = median(&mut times.clone()).unwrap_or(first_ms);
        let total_s: f64 = times.iter().sum::<f64>() / 1e3;
        let row = json!({
            "mode": mode.name(),
            "backend": backend_name,
            "volume": volume.name,
            "dims": volume.dims,
            "image": [w, h],
            "camera": if with_scene_camera { "scene" } else { "orbit" },
            "tf": settings.transfer_function.as_ref().map(|t| t.name.clone()),
            "window": settings.window,
            "step": settings.step,
            "interp": settings.interpolation.name(),
            "frames": args.frames,
            "threads": threads,
            "first_ms": round3(first_ms),
            "median_ms": round3(median),
            "min_ms": round3(times.iter().copied().fold(f64::INFINITY, f64::min)),
            "samples_per_frame": (samples as f64 / frames).round(),
            "evaluated_per_frame": evaluated.map(|e| (e as f64 / frames).round()),
            // Samples the frames span per second of rendering (what a renderer
            // without skipping would have to take to make the same image).
            "samples_per_s": if total_s > 0.0 { (samples as f64 / total_s).round() } else { 0.0 },
            "evaluated_per_s": evaluated.map(|e| if total_s > 0.0 { (e as f64 / total_s).round() } else { 0.0 }),
        });
        eprintln!(
            "  {:<18} median {:>9.2} ms   first {:>9.2} ms",
            mode.name(),
            median,
            first_ms
        );
        rows.push(row);
    }
    outln!();
    outln!("| mode | backend | median ms/frame | min ms | first frame ms | samples/frame | Msamples/s | evaluated/frame |");
    outln!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        outln!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1} | {:.0} |",
            r["mode"].as_str().unwrap(),
            r["backend"].as_str().unwrap(),
            r["median_ms"].as_f64().unwrap(),
            r["min_ms"].as_f64().unwrap(),
            r["first_ms"].as_f64().unwrap(),
            r["samples_per_frame"].as_f64().unwrap(),
            r["samples_per_s"].as_f64().unwrap() / 1e6,
            r["evaluated_per_frame"].as_f64().unwrap_or(f64::NAN),
        );
    }
    outln!();
    for r in &rows {
        outln!("{r}");
    }
    Ok(())
}

/// A frame from either backend (the GPU in the stage asked for); the CPU
/// also reports what it evaluated.
enum Renderer {
    Cpu(voxray_cpu::CpuRenderer),
    Gpu(voxray_gpu::GpuRenderer, voxray_gpu::Stage),
}

impl Renderer {
    fn frame(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        w: u32,
        h: u32,
    ) -> Result<(voxray_core::Image, Option<voxray_cpu::Stats>)> {
        match self {
            Renderer::Cpu(r) => r
                .render(settings, camera, w, h)
                .map(|o| (o.image, Some(o.stats))),
            Renderer::Gpu(r, stage) => r
                .render_with(*stage, settings, camera, w, h)
                .map(|i| (i, None)),
        }
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn round3(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// scripts/bench_vs_peers.sh gives VTK the scene's transfer functions as
    /// the ParaView files scripts/scenes/ml*.json: they must be the very points
    /// of the built-in scene.
    #[test]
    fn the_scene_transfer_functions_are_the_scripts_files() {
        for (file, mip) in [("ml.json", false), ("ml-mip.json", true)] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../scripts/scenes")
                .join(file);
            let text = std::fs::read_to_string(&path).unwrap();
            let from_file = voxray_core::TransferFunction::parse_paraview(&text, None).unwrap();
            let scene = voxray_study::scene::transfer_function(mip);
            assert_eq!(from_file.colors.len(), scene.colors.len(), "{file}");
            assert_eq!(from_file.opacity.len(), scene.opacity.len(), "{file}");
            for (a, b) in from_file.colors.iter().zip(&scene.colors) {
                assert!(
                    (a.x - b.x).abs() < 1e-6 && a.rgb == b.rgb,
                    "{file}: {a:?} {b:?}"
                );
            }
            for (a, b) in from_file.opacity.iter().zip(&scene.opacity) {
                assert!(
                    (a.x - b.x).abs() < 1e-6 && a.alpha == b.alpha,
                    "{file}: {a:?} {b:?}"
                );
                assert_eq!((a.midpoint, a.sharpness), (0.5, 0.0), "{file}");
            }
        }
    }

    /// The scene camera on any box: along (1.6, 0.9, 1.2) from the centre, at
    /// VTK's ResetCamera distance, view up in the plane of +z.
    #[test]
    fn the_scene_camera_fits_any_box() {
        let volume = voxray_core::synth::marschner_lobb(9).unwrap();
        let (cam, focal) = voxray_study::scene::camera(&volume, 1.0).unwrap();
        let size = volume.box_size();
        assert!((focal - size * 0.5).length() < 1e-5);
        let back = (cam.eye - focal).normalize();
        assert!((back - Vec3::new(1.6, 0.9, 1.2).normalize()).length() < 1e-5);
        let radius = size.length() * 0.5;
        let d = (cam.eye - focal).length();
        assert!((d - radius / 15f32.to_radians().sin()).abs() < 1e-3 * d);
        assert!(cam.up.z > 0.0 && cam.right.z.abs() < 1e-5);
        // A tall image fits the narrower, horizontal angle: farther away.
        let (tall, _) = voxray_study::scene::camera(&volume, 0.5).unwrap();
        assert!((tall.eye - focal).length() > d * 1.5);
    }
}
