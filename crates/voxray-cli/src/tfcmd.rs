//! `voxray tf`: list, show and export transfer functions.

use crate::args::parse_range;
use clap::Subcommand;
use std::path::PathBuf;
use voxray_core::{image, tf, Error, Result, TransferFunction};

#[derive(Subcommand)]
pub enum TfCommand {
    /// List the built-in presets.
    List,
    /// Draw a transfer function (preset or ParaView JSON) as a PNG: colour bar above, opacity curve below.
    Show {
        name: String,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write a transfer function as ParaView colour-map JSON, positions over a window.
    Export {
        name: String,
        #[arg(short, long)]
        output: PathBuf,
        /// Data range the positions are written in (default 0:1).
        #[arg(long, allow_hyphen_values = true, value_name = "MIN:MAX")]
        window: Option<String>,
    },
}

pub fn run(cmd: TfCommand) -> Result<()> {
    match cmd {
        TfCommand::List => {
            for name in tf::preset_names() {
                outln!("{name:<16} {}", tf::preset_description(name).unwrap_or(""));
            }
            Ok(())
        }
        TfCommand::Show { name, output } => {
            let t = TransferFunction::resolve(&name)?;
            if !output
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("png"))
            {
                return Err(Error::file(&output, "output must end in .png"));
            }
            let (w, h) = (512u32, 160u32);
            let rgb = draw(&t, w, h);
            image::write_png_rgb8(&output, w, h, &rgb)
        }
        TfCommand::Export {
            name,
            output,
            window,
        } => {
            let t = TransferFunction::resolve(&name)?;
            let (lo, hi) = window
                .as_deref()
                .map(|w| parse_range(w, "--window"))
                .transpose()?
                .unwrap_or((0.0, 1.0));
            t.save_paraview(&output, (lo as f64, hi as f64))
        }
    }
}

/// The colour bar (top third) and, below it, the opacity curve on [0, 1] as a
/// white line, the area under it filled with the colour, over a checkerboard.
pub fn draw(t: &TransferFunction, w: u32, h: u32) -> Vec<u8> {
    let table = t.bake();
    let bar = h / 3;
    let mut out = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let e = voxray_core::math::table_lookup(&table, x as f32 * 255.0 / (w - 1) as f32);
            let px = if y < bar {
                [e[0], e[1], e[2]]
            } else if y == bar {
                [0.0; 3]
            } else {
                let level = 1.0 - (y - bar - 1) as f32 / (h - bar - 2) as f32;
                let checker = if ((x / 8) + (y / 8)) % 2 == 0 {
                    0.35
                } else {
                    0.25
                };
                let line = (level - e[3]).abs() < 1.5 / (h - bar) as f32;
                if line {
                    [1.0; 3]
                } else if level < e[3] {
                    [e[0], e[1], e[2]]
                } else {
                    [checker; 3]
                }
            };
            out.extend(px.map(image::to_u8));
        }
    }
    out
}
