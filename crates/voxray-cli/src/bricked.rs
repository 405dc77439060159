//! `voxray render --bricked`: one level of a resolution pyramid, read in
//! bricks through a cache within a memory budget, on the CPU raycaster or
//! the GPU's brick pool. An OME-Zarr folder is read a brick at a time (only
//! the chunks the level's bricks meet); a raw NRRD, NIfTI, MetaImage or
//! headerless file is read in place through a memory map, its coarser levels
//! built once into the cache folder; any other file is read whole and its
//! levels built in memory.

use crate::args::{BrickArgs, Given, RenderArgs, VolumeArgs};
use std::path::Path;
use std::sync::Arc;
use voxray_core::bricks::{BrickCache, BrickSource, VolumeSource, ZarrSource};
use voxray_core::formats::Format;
use voxray_core::mapped::MappedSource;
use voxray_core::{Camera, Mode, Result};
use voxray_cpu::bricked::{BrickedRenderer, LevelChoice};

/// Levels are built down to this many voxels along the longest axis.
const COARSEST: usize = 32;

pub fn render(
    volume_args: &VolumeArgs,
    output: &Path,
    mode: Mode,
    args: &RenderArgs,
    bricks: &BrickArgs,
    given: &Given,
) -> Result<()> {
    let (settings, view, (w, h)) = crate::render_setup(volume_args, output, mode, args, given)?;
    let budget = bricks.budget()?;
    let source = open_source(volume_args)?;
    if view.anatomical.is_some() && source.orientation().is_none() {
        eprintln!(
            "voxray: {} has no orientation in its file: --view takes its axes as LPS (x left, y posterior, z superior)",
            source.name()
        );
    }
    let camera = Camera::oriented(
        source.levels()[0].box_size(),
        source.orientation().as_ref(),
        &view,
        w as f32 / h as f32,
    )?;
    let choice = match volume_args.level {
        Some(l) => LevelChoice::Fixed(l),
        None => LevelChoice::Auto {
            quality: bricks.level_quality,
        },
    };
    let cache = Arc::new(BrickCache::new(budget));
    let levels = source.levels().to_vec();
    let (image, bands, loaded) = match crate::backend::choose(args.backend, args.quiet)? {
        voxray::Chosen::Cpu => {
            let renderer = BrickedRenderer::new(source.clone(), cache.clone(), bricks.brick)?;
            let bar = crate::progress::Progress::new("rendering", args.quiet);
            let frame = renderer.render(&settings, &camera, w, h, choice, &|done, total| {
                bar.update(done, total)
            })?;
            bar.finish();
            (frame.rendered.image, frame.bands, frame.loaded)
        }
        voxray::Chosen::Gpu(ctx) => {
            let renderer = voxray_gpu::bricked::BrickedGpuRenderer::new(
                ctx,
                source.clone(),
                cache.clone(),
                bricks.brick,
                Default::default(),
            )?;
            let frame = renderer.render(&settings, &camera, w, h, choice)?;
            if !args.quiet {
                eprintln!(
                    "voxray: {} of the levels' {} bricks in the GPU's pool",
                    frame.resident, frame.bricks
                );
            }
            (frame.image, frame.stats.bands, cache.stats().loads)
        }
    };
    if !args.quiet {
        let l = levels[bands[0].level];
        let st = cache.stats();
        // Bands after the first: the depth where each coarser level takes over.
        let further: Vec<String> = bands[1..]
            .iter()
            .map(|b| format!(", level {} from depth {:.4}", b.level, b.near))
            .collect();
        eprintln!(
            "voxray: level {} ({}×{}×{} voxels{}; levels 0 to {}), bricks of {}³ cells read: {}, held: {} MiB of a {} MiB budget",
            bands[0].level,
            l.dims[0],
            l.dims[1],
            l.dims[2],
            further.concat(),
            levels.len() - 1,
            bricks.brick,
            loaded,
            st.bytes >> 20,
            budget >> 20
        );
    }
    image.save(output)
}

/// The brick source of the input: an OME-Zarr folder read a brick at a
/// time, a raw file read in place (`MappedSource`: its pyramid built on the
/// first open, with a progress bar, and kept in the cache folder), or any
/// other volume read whole with its levels built in memory.
pub fn open_source(volume_args: &VolumeArgs) -> Result<Arc<dyn BrickSource>> {
    let input = volume_args.input.as_deref().filter(|_| !volume_args.sample);
    let Some(path) = input else {
        let volume = volume_args.load()?;
        return Ok(Arc::new(VolumeSource::new(Arc::new(volume), COARSEST)));
    };
    let raw = volume_args.dims.is_some();
    if !raw && voxray_core::formats::detect(path)? == Format::OmeZarr {
        let mut read = volume_args.read_options(path)?;
        read.level = None; // every level is the source's; --level picks the one drawn
        return Ok(Arc::new(ZarrSource::open(path, &read)?));
    }
    let mut read = volume_args.read_options(path)?;
    read.level = None; // --level picks the level drawn, not part of the file
    let bar = crate::progress::Progress::new("building the pyramid (once)", false);
    let mapped = MappedSource::open(path, &read, COARSEST, &|done, total| {
        bar.update(done as usize, total as usize)
    });
    bar.finish();
    if let Some(m) = mapped? {
        return Ok(Arc::new(m));
    }
    let volume = volume_args.load()?;
    Ok(Arc::new(VolumeSource::new(Arc::new(volume), COARSEST)))
}
