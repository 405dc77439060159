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
            let rgb = t.draw(w, h);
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
