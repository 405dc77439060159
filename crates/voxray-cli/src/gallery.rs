//! `voxray gallery`: each volume with its stored preset, into an HTML contact sheet.

use crate::args::VolumeArgs;
use clap::Args;
use std::path::PathBuf;
use voxray_core::{Error, Result};

#[derive(Args, Debug)]
pub struct GalleryArgs {
    /// Volumes to render (default: every .nrrd in ../shared/data/volumes).
    pub volumes: Vec<PathBuf>,
    /// Folder for index.html, images/ and tf/.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Add the bundled sample (the lobster); alone, render only it.
    #[arg(long)]
    pub sample: bool,
    /// Presets from this JSON file instead of the stored ones (same format as
    /// crates/voxray-study/presets/gallery.json).
    #[arg(long, value_name = "FILE")]
    pub presets: Option<PathBuf>,
    /// Skip volumes that have no stored preset.
    #[arg(long)]
    pub presets_only: bool,
    /// Edge of each square picture in pixels.
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress lines.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: &GalleryArgs) -> Result<()> {
    if !(16..=4096).contains(&args.size) {
        return Err(Error::invalid(format!(
            "--size must be between 16 and 4096, got {}",
            args.size
        )));
    }
    crate::args::install_threads(args.threads)?;
    let presets = match &args.presets {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            voxray_study::gallery::parse_presets(&text).map_err(|e| Error::file(p, e))?
        }
        None => voxray_study::gallery::presets(),
    };
    let data_dir = voxray_core::shared_data_dir();
    let mut files = args.volumes.clone();
    if files.is_empty() && !args.sample {
        let Some(dir) = &data_dir else {
            return Err(Error::invalid(
                "no volumes given and ../shared/data/volumes not found: pass volume files, or --sample",
            ));
        };
        let vdir = dir.join("volumes");
        let rd = std::fs::read_dir(&vdir).map_err(|e| Error::io(&vdir, e))?;
        files = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "nrrd" || x == "nhdr"))
            .collect();
        files.sort();
    }
    // Volumes with stored presets first, in the presets' order; then the rest by name.
    let order: Vec<String> = presets.iter().map(|p| p.volume.clone()).collect();
    let stem = |p: &PathBuf| {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    files.sort_by_key(|p| {
        let s = stem(p);
        (order.iter().position(|o| *o == s).unwrap_or(usize::MAX), s)
    });
    if args.presets_only {
        files.retain(|p| order.contains(&stem(p)));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let mut shots = Vec::new();
    if args.sample {
        let v = voxray_core::sample::lobster();
        shots.extend(voxray_study::gallery::render_volume(
            &v, "--sample", &presets, &args.out, args.size,
        )?);
    }
    for (i, f) in files.iter().enumerate() {
        if !args.quiet {
            eprintln!(
                "voxray gallery: [{}/{}] {}",
                i + 1,
                files.len(),
                f.display()
            );
        }
        let v = VolumeArgs {
            input: Some(f.clone()),
            ..VolumeArgs::default()
        }
        .load()?;
        let input = f
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        shots.extend(voxray_study::gallery::render_volume(
            &v, &input, &presets, &args.out, args.size,
        )?);
    }
    let mut credits = data_dir
        .as_deref()
        .map(voxray_study::gallery::credits)
        .unwrap_or_default();
    credits
        .entry("lobster".into())
        .or_insert_with(|| voxray_core::sample::LOBSTER_CREDIT.into());
    let html = voxray_study::gallery::sheet(&shots, &credits);
    let index = args.out.join("index.html");
    std::fs::write(&index, html).map_err(|e| Error::io(&index, e))?;
    let json = args.out.join("gallery.json");
    let text = serde_json::to_string_pretty(&shots).expect("plain values") + "\n";
    std::fs::write(&json, text).map_err(|e| Error::io(&json, e))?;
    outln!("gallery: {} ({} pictures)", index.display(), shots.len());
    Ok(())
}
