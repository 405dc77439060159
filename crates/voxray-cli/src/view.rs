//! `voxray view`: the interactive viewer (crates/voxray-viewer).

use crate::args::{self, BrickArgs, RenderArgs, VolumeArgs};
use std::path::PathBuf;
use voxray_core::Result;
use voxray_viewer::{Options, RendererKind, Source};

#[derive(clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    #[command(flatten)]
    pub mode: args::ModeOpt,
    #[command(flatten)]
    pub render: RenderArgs,
    #[command(flatten)]
    pub bricks: BrickArgs,
    /// Which raycaster draws the view (CPU: in the background, same picture).
    #[arg(long, value_enum, default_value = "gpu")]
    pub renderer: RendererArg,
    /// Save the whole window (UI included) after the first full-quality frame, then exit.
    #[arg(long, value_name = "OUT.png")]
    pub screenshot: Option<PathBuf>,
    /// Open the transfer-function editor at start (inside the main window with --screenshot).
    #[arg(long)]
    pub tf_editor: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum RendererArg {
    Gpu,
    Cpu,
}

pub fn run(a: &ViewArgs, given: &args::Given) -> Result<()> {
    let mode = a.mode.mode.into();
    // No INPUT opens the sample, with its gallery preset (the README picture).
    let sample = a.volume.input.is_none();
    let preset = if sample {
        args::sample_preset(given.has("mode").then_some(mode))?
    } else {
        None
    };
    let (settings, view) = a.render.settings_over(mode, given, preset)?;
    view.validate()?;
    // --size is the view's size; the window adds the panels around it.
    let (w, h) = args::parse_size(&a.render.size)?;
    a.render.install_threads()?;
    if !a.bricks.bricked {
        a.bricks.check_unused(given)?;
    }
    if let Some(p) = &a.screenshot {
        if p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
            != Some("png")
        {
            return Err(voxray_core::Error::file(p, "the screenshot must be a .png"));
        }
    }
    let v = &a.volume;
    let source = if a.bricks.bricked {
        // Levels by depth on the GPU, bricks uploaded a few per frame.
        let choice = match v.level {
            Some(l) => voxray_core::bricks::LevelChoice::Fixed(l),
            None => voxray_core::bricks::LevelChoice::Auto {
                quality: a.bricks.level_quality,
            },
        };
        voxray_core::bricks::BrickGrid::new([a.bricks.brick + 1; 3], a.bricks.brick)
            .map_err(|e| voxray_core::Error::invalid(format!("--brick {}: {e}", a.bricks.brick)))?;
        Source::Bricked(voxray_viewer::Bricked {
            source: crate::bricked::open_source(v)?,
            edge: a.bricks.brick,
            budget: a.bricks.budget()?,
            choice,
        })
    } else if v.sample && v.input.is_none() {
        Source::Sample
    } else if v.dims.is_some()
        || v.scalar_type.is_some()
        || v.series.is_some()
        || v.level.is_some()
        || !v.channel.is_empty()
        || v.labels.is_some()
        || v.time.is_some()
    {
        // Raw files and reader choices need the CLI's flags: read here, before the window opens.
        Source::Volume(v.load()?)
    } else {
        match &v.input {
            // Read first, so that a bad file fails with its error and exit code
            // (the window would show it and keep the sample).
            Some(p) if a.screenshot.is_some() => Source::Volume(voxray_core::formats::load(p)?),
            Some(p) => Source::File(p.clone()),
            None => Source::Sample,
        }
    };
    // Several channels: read with the first volume, before the window opens.
    let channels = match (&source, a.bricks.bricked) {
        (_, true) if !v.channel.is_empty() || v.labels.is_some() => {
            return Err(voxray_core::Error::invalid(
                "several channels (--channel, --labels) are not available for bricked volumes yet",
            ))
        }
        (Source::Volume(vol), _) => v.load_channels(vol)?.map(std::sync::Arc::new),
        _ => None,
    };
    let mut settings = settings;
    settings.channels = a
        .render
        .channel_settings(v.extra_intensity_channels(), v.labels.is_some())?;
    voxray_viewer::run(Options {
        channels,
        source,
        settings,
        view,
        renderer: match a.renderer {
            RendererArg::Gpu => RendererKind::Gpu,
            RendererArg::Cpu => RendererKind::Cpu,
        },
        window_size: [w as f32 + 300.0, h as f32 + 64.0],
        screenshot: a.screenshot.clone(),
        tf_editor: a.tf_editor,
    })
}
