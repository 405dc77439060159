//! `voxray study`: render a volume over a grid of settings and write an HTML
//! report of speed against quality (voxray_study does the work).

use crate::args::{parse_list, RenderArgs, VolumeArgs};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use voxray_core::{Error, Result};
use voxray_study::{Config, Rect};

#[derive(Args, Debug)]
pub struct StudyArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Folder for report.html, images/, plots/, results.csv and results.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// A reduced grid (steps 0.25–5, sizes ¼–1×, 2 frames, GPU linear only).
    #[arg(long)]
    pub quick: bool,
    /// Steps to sweep, in voxels (default 0.1,0.25,0.5,1,2,5).
    #[arg(long, value_name = "LIST")]
    pub steps: Option<String>,
    /// Edge of the full-size square image (default: the volume's largest dimension).
    #[arg(long, value_name = "PIXELS")]
    pub native: Option<u32>,
    /// Frames timed per setting after the warm-up (default 5; --quick 2).
    #[arg(long)]
    pub frames: Option<usize>,
    /// CPU only, even where a GPU adapter exists.
    #[arg(long)]
    pub no_gpu: bool,
    /// Render the reference from this volume: the same field sampled finer on the same box
    /// (for example `voxray synth ml161.nrrd --size 161` against the 41³ Marschner–Lobb field).
    #[arg(long, value_name = "FILE")]
    pub reference: Option<PathBuf>,
    /// Region shown enlarged, X,Y,W,H in native-image pixels (default: where the reference has the finest detail).
    #[arg(long, value_name = "X,Y,W,H")]
    pub detail: Option<String>,
    /// Start from this volume's gallery preset (default: the volume's own, when --tf is not given).
    #[arg(long, value_name = "VOLUME")]
    pub preset: Option<String>,
    #[command(flatten)]
    pub mode: crate::args::ModeOpt,
    /// Rendering options (--size is not used: sizes follow --native).
    #[command(flatten)]
    pub render: RenderArgs,
}

pub fn run(args: &StudyArgs) -> Result<()> {
    let r = &args.render;
    let mut base = r.settings(args.mode.mode.into())?;
    let mut view = r.view();
    // Check the cheap things before a slow load.
    view.validate()?;
    let steps = args
        .steps
        .as_deref()
        .map(|s| {
            let n = s.split(',').count();
            parse_list::<f32>(s, n, "--steps")
        })
        .transpose()?;
    let detail = args
        .detail
        .as_deref()
        .map(|s| {
            parse_list::<u32>(s, 4, "--detail").map(|v| Rect {
                x: v[0],
                y: v[1],
                w: v[2],
                h: v[3],
            })
        })
        .transpose()?;
    if args.out.is_file() {
        return Err(Error::file(
            &args.out,
            "--out must be a folder, and this is a file",
        ));
    }
    r.install_threads()?;
    let volume = args.volume.load()?;

    // A gallery preset gives the look (transfer function, window, view) when none is asked for.
    let preset_name = match &args.preset {
        Some(p) => Some(p.clone()),
        None if r.tf.is_none() => Some(volume.name.clone()),
        None => None,
    };
    let mut preset_camera = None;
    let mut preset_detail: Option<voxray_study::gallery::RenderPreset> = None;
    if let Some(name) = preset_name {
        let found = voxray_study::gallery::preset_for(&name).and_then(|p| {
            p.renders
                .into_iter()
                .find(|x| x.mode().ok() == Some(base.mode))
        });
        match found {
            Some(p) => {
                let (s, v) = p.settings(&name)?;
                preset_camera = Some(p.camera(&volume)?);
                preset_detail = Some(p.clone());
                base = voxray_core::RenderSettings {
                    step: base.step,
                    interpolation: base.interpolation,
                    ..s
                };
                view = v;
                if !r.quiet {
                    eprintln!(
                        "voxray study: using the gallery preset {name}/{} (give --tf to choose your own)",
                        p.label
                    );
                }
            }
            None if args.preset.is_some() => {
                return Err(Error::invalid(format!(
                    "no gallery preset '{name}' in {} mode",
                    base.mode.name()
                )))
            }
            None => {}
        }
    }
    let native = args.native.unwrap_or_else(|| Config::native_for(&volume));
    let mut config = if args.quick {
        Config::quick(base, view, native)
    } else {
        Config::full(base, view, native)
    };
    if let Some(s) = steps {
        config.steps = s;
    }
    if let Some(f) = args.frames {
        config.frames = f;
    }
    config.detail = detail.or_else(|| preset_detail.and_then(|p| p.detail_rect(native)));
    config.camera = preset_camera;
    config.gpu = !args.no_gpu;
    if let Some(path) = &args.reference {
        let options = voxray_core::formats::ReadOptions::default();
        let v = voxray_core::formats::load_with(path, &options, &|_, _| {})?;
        config.reference_volume = Some(std::sync::Arc::new(v));
    }
    config.validate()?;

    let gpu = if args.no_gpu {
        None
    } else {
        match voxray_gpu::GpuContext::new() {
            Ok(ctx) => Some(std::sync::Arc::new(ctx)),
            Err(e) if r.backend == crate::args::Backend::Gpu => return Err(e),
            Err(e) => {
                if !r.quiet {
                    eprintln!("voxray study: CPU series only ({e})");
                }
                None
            }
        }
    };
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;

    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    if !r.quiet && std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "study [{bar:30}] {pos}/{len} frames {elapsed_precise} (eta {eta}) {msg}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    let progress = |done: usize, total: usize, what: &str| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(what.to_string());
    };
    let volume = std::sync::Arc::new(volume);
    let study = voxray_study::run(&volume, &config, gpu.as_ref(), &args.out, &progress)?;
    bar.finish_and_clear();
    let credit = (volume.name == "lobster").then_some(voxray_core::sample::LOBSTER_CREDIT);
    let narrative = voxray_study::report::write(&study, &args.out, credit)?;
    for p in &narrative {
        outln!("{p}");
        outln!();
    }
    outln!("report: {}", args.out.join("report.html").display());
    Ok(())
}
