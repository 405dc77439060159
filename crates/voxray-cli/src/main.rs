//! `voxray`: render volumes to pictures, inspect them, list and draw transfer
//! functions, and measure speed.

/// println! that ends quietly when stdout is closed (`voxray info x | head -1`)
/// instead of panicking.
macro_rules! outln {
    () => { $crate::emit(format_args!("")) };
    ($($arg:tt)*) => { $crate::emit(format_args!($($arg)*)) };
}

mod args;
mod backend;
mod bench;
mod bricked;
mod gallery;
mod info;
mod progress;
mod study;
mod tfcmd;
mod view;

use args::{RenderArgs, VolumeArgs};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use voxray_core::Result;

#[derive(Parser)]
#[command(
    name = "voxray",
    version,
    about = "A fast and correct volume renderer for scalar 3-D data"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a volume to a PNG, or to a float32 H×W×4 RGBA .npy (or a turntable of frames).
    Render {
        #[command(flatten)]
        volume: VolumeArgs,
        /// Output image (.png or .npy); with --turntable .gif, .png (OUTPUT-000.png, …) or .mp4.
        #[arg(short, long)]
        output: PathBuf,
        /// Render N frames turning a full circle about the vertical axis (from --azimuth) into OUTPUT: an
        /// animated .gif, a numbered .png sequence, or an .mp4 (through ffmpeg, where installed).
        #[arg(long, value_name = "N")]
        turntable: Option<usize>,
        /// Frames per second of a --turntable (GIF, MP4).
        #[arg(long, default_value_t = 24.0)]
        fps: f32,
        /// Render an OME-Zarr INPUT on the Dask cluster whose scheduler is at SCHEDULER (tcp://host:8786):
        /// each worker renders the chunks it reads, the partial images composited by a tree of Dask tasks.
        /// Runs the Python package (`python3 -m voxray.dask`; $VOXRAY_PYTHON picks the interpreter).
        #[arg(long, value_name = "SCHEDULER")]
        dask: Option<String>,
        #[command(flatten)]
        mode: args::ModeOpt,
        #[command(flatten)]
        render: RenderArgs,
        #[command(flatten)]
        bricks: args::BrickArgs,
    },
    /// Convert a volume to another format, chosen by OUTPUT's extension (.nrrd, .nii.gz, .npy, .ome.zarr).
    Convert {
        #[command(flatten)]
        volume: VolumeArgs,
        /// The file (or .ome.zarr folder) to write (with --sample, the only path given).
        output: Option<PathBuf>,
        /// Replace OUTPUT if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Write the benchmark scene's Marschner–Lobb field (uint8, SIZE³) to OUTPUT, by its extension (.nrrd,
    /// .nii.gz, .npy, .ome.zarr with its pyramid): test volumes for the bricked renderers and the scale curve.
    Synth {
        /// The file (or .ome.zarr folder) to write.
        output: PathBuf,
        /// Voxels per edge (2 to 2048; written plane by plane as OME-Zarr, else built in memory).
        #[arg(long, default_value_t = 256)]
        size: usize,
        /// Replace OUTPUT if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Describe a volume: dimensions, type, spacing, value range, histogram.
    Info {
        #[command(flatten)]
        volume: VolumeArgs,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Read the volume N times and report the median read time (`read_ms`): reading speed.
        #[arg(long, value_name = "N")]
        timing: Option<u32>,
    },
    /// Transfer functions: list the presets, draw one, export one as ParaView JSON.
    Tf {
        #[command(subcommand)]
        command: tfcmd::TfCommand,
    },
    /// Time the benchmark scene (or a given volume) in each mode.
    Bench(bench::BenchArgs),
    /// Speed against quality: render over a grid of settings, write an HTML report.
    Study(study::StudyArgs),
    /// Render volumes with their stored presets into an HTML contact sheet.
    Gallery(gallery::GalleryArgs),
    /// Explore a volume in a window: turn it, zoom it, tune every setting (no INPUT: the bundled sample).
    View(Box<view::ViewArgs>),
}

fn run(cli: Cli, given: &args::Given) -> Result<()> {
    match cli.command {
        Command::Render {
            volume,
            output,
            turntable,
            fps,
            dask,
            mode,
            render,
            bricks,
        } => {
            if let Some(scheduler) = dask {
                if turntable.is_some() || bricks.bricked {
                    return Err(voxray_core::Error::invalid(
                        "--dask renders one frame of the whole volume: it does not take --turntable or --bricked",
                    ));
                }
                bricks.check_unused(given)?;
                return dask_command(&volume, &output, mode.mode.into(), &render, given, &scheduler);
            }
            if given.has("fps") && turntable.is_none() {
                return Err(voxray_core::Error::invalid(
                    "--fps is the frame rate of a --turntable; it does nothing without one",
                ));
            }
            if let Some(frames) = turntable {
                if bricks.bricked {
                    return Err(voxray_core::Error::invalid(
                        "--turntable renders a volume in memory; it does not take --bricked",
                    ));
                }
                bricks.check_unused(given)?;
                return turntable_command(&volume, &output, mode.mode.into(), &render, given, frames, fps);
            }
            if bricks.bricked {
                bricked::render(&volume, &output, mode.mode.into(), &render, &bricks, given)
            } else {
                bricks.check_unused(given)?;
                render_command(&volume, &output, mode.mode.into(), &render, given)
            }
        }
        Command::Info {
            volume,
            json,
            timing,
        } => info::run(&volume, json, timing),
        Command::Convert {
            volume,
            output,
            force,
        } => {
            // `convert --sample OUT`: the one path is the output.
            let (volume, output) = match (volume.sample, output) {
                (true, None) => {
                    let out = volume.input.clone();
                    (
                        VolumeArgs {
                            input: None,
                            ..volume
                        },
                        out,
                    )
                }
                (_, out) => (volume, out),
            };
            let output = output.ok_or_else(|| {
                voxray_core::Error::invalid("voxray convert needs INPUT and OUTPUT")
            })?;
            convert(&volume, &output, force)
        }
        Command::Synth {
            output,
            size,
            force,
        } => synth(&output, size, force),
        Command::Tf { command } => tfcmd::run(command),
        Command::Bench(args) => bench::run(&args, given),
        Command::Study(args) => study::run(&args),
        Command::Gallery(args) => gallery::run(&args),
        Command::View(args) => view::run(&args, given),
    }
}

fn render_command(
    volume_args: &VolumeArgs,
    output: &std::path::Path,
    mode: voxray_core::Mode,
    args: &RenderArgs,
    given: &args::Given,
) -> Result<()> {
    let (settings, view, (w, h)) = render_setup(volume_args, output, mode, args, given)?;
    let volume = volume_args.load()?;
    let channels = volume_args.load_channels(&volume)?;
    let camera = args::camera(&volume, &view, w, h)?;
    let renderer = backend::choose(args.backend, args.quiet)?
        .renderer_with_channels(volume.into(), channels.map(Into::into))?;
    let bar = progress::Progress::new("rendering", args.quiet);
    let frame = renderer.render_with_progress(&settings, &camera, w, h, &|done, total| {
        bar.update(done, total)
    })?;
    bar.finish();
    frame.image.save(output)
}

/// `render --dask SCHEDULER`: the frame described here (every option
/// checked as for a render in memory), rendered by `voxray.dask` on the
/// cluster: `python3 -m voxray.dask INPUT SCHEDULER -o OUTPUT --frame-json
/// FRAME` (the settings, view and size as JSON; the camera is made there
/// from the volume's box, as here).
fn dask_command(
    volume_args: &VolumeArgs,
    output: &std::path::Path,
    mode: voxray_core::Mode,
    args: &RenderArgs,
    given: &args::Given,
    scheduler: &str,
) -> Result<()> {
    let input = match (&volume_args.input, volume_args.sample) {
        (Some(p), false) if volume_args.channel.is_empty() && volume_args.labels.is_none() => p.clone(),
        _ => {
            return Err(voxray_core::Error::invalid(
                "--dask renders one OME-Zarr INPUT (voxray convert IN OUT.ome.zarr makes one): not --sample, --channel or --labels",
            ))
        }
    };
    if !output.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
        return Err(voxray_core::Error::file(output, "--dask writes a .png"));
    }
    if given.has("backend") || given.has("threads") {
        return Err(voxray_core::Error::invalid(
            "--dask renders on the cluster's workers: --backend and --threads do nothing there",
        ));
    }
    let (settings, view, (w, h)) = settings_for(volume_args, mode, args, given)?;
    // What needs no volume is checked here; the rest (a crop past the
    // volume's end) by voxray.dask against its facts, with core's messages.
    settings.validate()?;
    voxray_core::settings::check_image_size(w, h)?;
    let frame = serde_json::json!({ "settings": settings, "view": view, "width": w, "height": h }).to_string();
    let python = std::env::var_os("VOXRAY_PYTHON").unwrap_or_else(|| "python3".into());
    let status = std::process::Command::new(&python)
        .args(["-m", "voxray.dask"])
        .arg(&input)
        .arg(scheduler)
        .arg("-o")
        .arg(output)
        .arg("--frame-json")
        .arg(&frame)
        .status()
        .map_err(|e| {
            voxray_core::Error::invalid(format!(
                "--dask runs the Python package through {} ($VOXRAY_PYTHON): {e}",
                python.to_string_lossy()
            ))
        })?;
    if !status.success() {
        return Err(voxray_core::Error::invalid(format!(
            "--dask: {} -m voxray.dask failed ({status}); it needs `pip install .` (the voxray package) with dask and distributed",
            python.to_string_lossy()
        )));
    }
    Ok(())
}

/// `render --turntable N`: N frames a full turn about the vertical axis
/// (the orbit's azimuth from the view's own), each written as it is
/// rendered (`animation::Writer`), with a progress bar over the frames.
#[allow(clippy::too_many_arguments)]
fn turntable_command(
    volume_args: &VolumeArgs,
    output: &std::path::Path,
    mode: voxray_core::Mode,
    args: &RenderArgs,
    given: &args::Given,
    frames: usize,
    fps: f32,
) -> Result<()> {
    use voxray_core::animation;
    animation::check(frames, fps)?;
    animation::Format::of(output)?;
    let (settings, view, (w, h)) = settings_for(volume_args, mode, args, given)?;
    let volume = volume_args.load()?;
    let channels = volume_args.load_channels(&volume)?;
    let cameras = animation::azimuths(view.azimuth, frames)
        .into_iter()
        .enumerate()
        .map(|(i, azimuth)| {
            let v = voxray_core::View { azimuth, ..view };
            // The first says what --view took its axes as; the rest need not.
            if i == 0 {
                args::camera(&volume, &v, w, h)
            } else {
                voxray_core::Camera::for_volume(&volume, &v, w as f32 / h as f32)
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let renderer = backend::choose(args.backend, args.quiet)?
        .renderer_with_channels(volume.into(), channels.map(Into::into))?;
    let mut writer = animation::Writer::create(output, w, h, frames, fps)?;
    let bar = progress::Progress::new("turntable", args.quiet);
    for (i, camera) in cameras.iter().enumerate() {
        let frame = renderer.render(&settings, camera, w, h)?;
        writer.push(&frame.image)?;
        bar.update(i + 1, frames);
    }
    bar.finish();
    let files = writer.finish()?;
    if !args.quiet {
        eprintln!(
            "voxray: {frames} frames to {}{}",
            files[0].display(),
            if files.len() > 1 { format!(" … {}", files[files.len() - 1].display()) } else { String::new() }
        );
    }
    Ok(())
}

/// What `render` checks before a slow load (the output's type, every
/// option), and the settings, view and image size the options give.
fn render_setup(
    volume_args: &VolumeArgs,
    output: &std::path::Path,
    mode: voxray_core::Mode,
    args: &RenderArgs,
    given: &args::Given,
) -> Result<(voxray_core::RenderSettings, voxray_core::View, (u32, u32))> {
    check_output(output)?;
    settings_for(volume_args, mode, args, given)
}

/// Every option checked, and the settings, view and image size they give.
fn settings_for(
    volume_args: &VolumeArgs,
    mode: voxray_core::Mode,
    args: &RenderArgs,
    given: &args::Given,
) -> Result<(voxray_core::RenderSettings, voxray_core::View, (u32, u32))> {
    let preset = volume_args.preset(given, mode)?;
    let mut options = args.options(mode, given)?;
    options.channels = args.channel_settings(volume_args.extra_intensity_channels(), volume_args.labels.is_some())?;
    let (settings, view) = options.settings_over(preset);
    options.check(&settings, &view)?;
    args.install_threads()?;
    Ok((settings, view, options.size))
}

/// `render`'s output is a .png or a .npy.
fn check_output(output: &std::path::Path) -> Result<()> {
    let ext = output
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !matches!(ext.as_deref(), Some("png") | Some("npy")) {
        let also = if matches!(ext.as_deref(), Some("gif") | Some("mp4")) {
            " (.gif and .mp4 are for --turntable N)"
        } else {
            ""
        };
        return Err(voxray_core::Error::file(
            output,
            format!("output must end in .png or .npy{also}"),
        ));
    }
    Ok(())
}

/// `voxray convert`: read with the reader flags, write by extension.
fn convert(volume_args: &VolumeArgs, output: &std::path::Path, force: bool) -> Result<()> {
    volume_args.check_one_volume("convert")?;
    check_writable(output, force)?;
    // A raw file into OME-Zarr streams plane by plane (never held whole).
    if let (false, Some(input)) = (volume_args.sample, &volume_args.input) {
        if voxray_core::formats::output_format(output)? == voxray_core::formats::Format::OmeZarr {
            let read = volume_args.read_options(input)?;
            let bar = progress::Progress::new("writing", false);
            let streamed = voxray_core::mapped::convert_to_zarr(
                input,
                &read,
                output,
                &Default::default(),
                &|done, total| bar.update(done as usize, total as usize),
            );
            bar.finish();
            if streamed? {
                return Ok(());
            }
        }
    }
    let volume = volume_args.load()?;
    write_volume(&volume, output)
}

/// `voxray synth`: the Marschner–Lobb field at `size`³, written by
/// extension; an OME-Zarr image plane by plane, never held whole (2048³ is
/// 8 GiB).
fn synth(output: &std::path::Path, size: usize, force: bool) -> Result<()> {
    check_writable(output, force)?;
    if voxray_core::formats::output_format(output)? == voxray_core::formats::Format::OmeZarr {
        let field = voxray_core::synth::MarschnerLobb::new(size)?;
        let bar = progress::Progress::new("writing", false);
        let written = voxray_core::formats::zarr::write_planes(
            output,
            &format!("marschner_lobb_{size}"),
            [size; 3],
            [1.0; 3],
            &Default::default(),
            &mut |z, out| {
                field.plane(z, out);
                Ok(())
            },
            &|done, total| bar.update(done as usize, total as usize),
        );
        bar.finish();
        return written;
    }
    let volume = voxray_core::synth::marschner_lobb(size)?;
    write_volume(&volume, output)
}

/// OUTPUT names a format voxray writes, and exists only with --force.
fn check_writable(output: &std::path::Path, force: bool) -> Result<()> {
    voxray_core::formats::output_format(output)?;
    if output.exists() && !force {
        return Err(voxray_core::Error::file(
            output,
            "exists already (give --force to replace it)",
        ));
    }
    Ok(())
}

/// Writes `volume` to `output` (by its extension) with a progress bar.
fn write_volume(volume: &voxray_core::Volume, output: &std::path::Path) -> Result<()> {
    let bar = progress::Progress::new("writing", false);
    let written = voxray_core::formats::write(output, volume, &|done, total| {
        bar.update(done as usize, total as usize)
    });
    bar.finish();
    written
}

pub(crate) fn emit(args: std::fmt::Arguments) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|_| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("voxray: error: cannot write to standard output: {e}");
        std::process::exit(1);
    }
}

fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    // Which options were typed: presets give way to them, and an option
    // that would do nothing in the chosen mode is refused.
    let given = matches
        .subcommand()
        .map(|(_, m)| args::given_of(m))
        .unwrap_or_default();
    match run(cli, &given) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("voxray: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    /// clap's own checks (two options with one name, say: `bench` once had
    /// two `--mode`s, the second unreachable), which only debug builds run by themselves.
    #[test]
    fn the_command_line_is_well_formed() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
