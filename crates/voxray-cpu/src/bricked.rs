//! The CPU raycaster over a bricked volume (`voxray_core::bricks`): a frame
//! picks one level of the pyramid (the level rule, or the caller's), reads
//! that level's bricks through the cache, and casts the same rays as
//! `CpuRenderer` through a `BrickedGrid`. At level 0 the image is the dense
//! renderer's, to the byte; a coarser level samples with its own voxel size
//! as the step, and the opacity correction counts that step in level 0's
//! unit steps, so a slab's opacity does not change with the level.

use crate::sampler::BrickedGrid;
use crate::{render_banded, render_frame, FrameParams, Geometry, LevelPart, Rendered};
use std::sync::Arc;
pub use voxray_core::bricks::LevelChoice;
use voxray_core::bricks::{self, Band, BrickCache, BrickGrid, BrickSource, Level};
use voxray_core::{Camera, Error, RenderSettings, Result, VolumeFacts, VoxelData};

/// A frame and how it was made.
pub struct BrickedFrame {
    /// The image and the sample counts.
    pub rendered: Rendered,
    /// The finest level drawn.
    pub level: usize,
    /// The bands drawn, near to far (one, at `level`, unless the view's
    /// depth spans levels).
    pub bands: Vec<Band>,
    /// Bricks the frame read (from the cache or the source).
    pub bricks: usize,
    /// Bricks read from the source for this frame.
    pub loaded: u64,
}

/// A renderer for one bricked volume: the source, the cache its bricks live
/// in, and each level's skipping blocks once made.
pub struct BrickedRenderer {
    source: Arc<dyn BrickSource>,
    cache: Arc<BrickCache>,
    edge: usize,
    facts: VolumeFacts,
    blocks: bricks::LevelBlocks,
}

impl BrickedRenderer {
    /// The renderer of `source`, with bricks of `edge`³ cells kept in
    /// `cache`. The defaults' statistics (window, threshold) are level 0's
    /// where the source knows them (a volume in memory, an OME-Zarr image
    /// voxray wrote), else the coarsest level's.
    pub fn new(source: Arc<dyn BrickSource>, cache: Arc<BrickCache>, edge: usize) -> Result<Self> {
        let facts = bricks::facts_of(&*source)?;
        BrickGrid::new(facts.dims, edge)?;
        Ok(BrickedRenderer {
            source,
            cache,
            edge,
            facts,
            blocks: bricks::LevelBlocks::default(),
        })
    }

    /// The levels, finest first.
    pub fn levels(&self) -> &[Level] {
        self.source.levels()
    }

    /// What settings resolve against (level 0's grid, the statistics).
    pub fn facts(&self) -> &VolumeFacts {
        &self.facts
    }

    /// The cache the bricks live in.
    pub fn cache(&self) -> &BrickCache {
        &self.cache
    }

    /// The bytes level `l`'s bricks take.
    pub fn level_bytes(&self, l: usize) -> u64 {
        bricks::level_bytes(&self.levels()[l], self.edge, self.source.scalar_type())
    }

    /// The finest level a frame of `camera` at `height` pixels draws under
    /// `choice` (`plan`'s first band).
    pub fn choose_level(&self, choice: LevelChoice, camera: &Camera, height: u32) -> Result<usize> {
        Ok(self.plan(choice, camera, height)?[0].level)
    }

    /// The bands a frame draws under `choice` (`bricks::choose_plan`): the
    /// level rule's, with the finest level raised while the plan's levels'
    /// bricks exceed the cache's budget.
    pub fn plan(&self, choice: LevelChoice, camera: &Camera, height: u32) -> Result<Vec<Band>> {
        let budget = self.cache.budget() as u64;
        let scalar = self.source.scalar_type();
        bricks::choose_plan(
            &self.facts.name,
            self.levels(),
            choice,
            camera,
            height,
            |plan| bricks::plan_fits_budget(self.levels(), plan, self.edge, scalar, budget),
        )
    }

    /// One frame (see the module docs): `settings` resolved against level
    /// 0, the bands chosen by `choice`, `progress(done, total)` in bricks
    /// read and then in tiles.
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        choice: LevelChoice,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<BrickedFrame> {
        voxray_core::settings::check_image_size(width, height)?;
        bricks::check_settings(settings)?;
        camera.validate()?;
        let plan = self.plan(choice, camera, height)?;
        let before = self.cache.stats().loads;
        let l0 = self.levels()[0];
        // Per level of the plan: its settings, bricks, blocks and geometry.
        struct Part {
            r: voxray_core::Resolved,
            grid: BrickGrid,
            held: Vec<Arc<voxray_core::bricks::Brick>>,
            blocks: Arc<voxray_core::blocks::Blocks>,
            geometry: Geometry,
        }
        let levels = bricks::band_levels(&plan);
        let mut parts = Vec::with_capacity(levels.len());
        for &level in &levels {
            let l = self.levels()[level];
            let r = bricks::level_settings(settings, self.levels(), level)
                .resolve_facts(&self.facts)?;
            let grid = BrickGrid::new(l.dims, self.edge)?;
            let read = bricks::frame_level(
                &self.cache,
                &*self.source,
                level,
                &grid,
                &r,
                &self.blocks,
                progress,
            )?;
            let held = read.with_stand_ins(&grid, self.source.scalar_type());
            let blocks = read.blocks;
            // As the dense renderer's `Geometry::of` (the spacing's inverse in f32).
            let geometry = Geometry::new(
                l.spacing_vec(),
                l.offset_vec(),
                l0.unit() as f32,
                self.source.scalar_type(),
                self.facts.value_range,
            );
            parts.push(Part {
                r,
                grid,
                held,
                blocks,
                geometry,
            });
        }
        let bands: Vec<(usize, Band)> = plan
            .iter()
            .map(|b| {
                (
                    levels.iter().position(|&l| l == b.level).expect("listed"),
                    *b,
                )
            })
            .collect();
        let frame = FrameParams {
            r: &parts[0].r,
            camera,
            width,
            height,
            rows: 0..height,
            progress,
            cancel: None,
        };
        macro_rules! draw {
            ($($variant:ident),*) => {{
                let first = parts[0].held.first().map(|b| b.data.scalar_type());
                match first {
                    $(Some(voxray_core::ScalarType::$variant) => {
                        macro_rules! frame_with {
                            ($linear:literal) => {{
                                let samplers = parts
                                    .iter()
                                    .map(|p| {
                                        let slices = p
                                            .held
                                            .iter()
                                            .map(|b| match &b.data {
                                                VoxelData::$variant(v) => Ok(&v[..]),
                                                _ => Err(Error::invalid("a brick of another voxel type")),
                                            })
                                            .collect::<Result<Vec<_>>>()?;
                                        BrickedGrid::<_, $linear>::new(&p.grid, slices, true)
                                    })
                                    .collect::<Result<Vec<_>>>()?;
                                if bands.len() == 1 {
                                    // One level: the dense renderer's rays exactly.
                                    render_frame(&parts[0].geometry, &parts[0].blocks, &samplers[0], &frame, true)
                                } else {
                                    let lp: Vec<LevelPart<_>> = parts
                                        .iter()
                                        .zip(&samplers)
                                        .map(|(p, sampler)| LevelPart {
                                            geometry: p.geometry.clone(),
                                            blocks: &p.blocks,
                                            sampler,
                                            r: &p.r,
                                        })
                                        .collect();
                                    render_banded(&lp, &bands, &frame, true)
                                }
                            }};
                        }
                        if parts[0].r.linear {
                            frame_with!(true)
                        } else {
                            frame_with!(false)
                        }
                    })*
                    None => return Err(Error::invalid("a level without bricks")),
                }
            }};
        }
        let rendered = draw!(I8, U8, I16, U16, I32, U32, F32, F64);
        Ok(BrickedFrame {
            rendered,
            level: plan[0].level,
            bricks: parts.iter().map(|p| p.held.len()).sum(),
            bands: plan,
            loaded: self.cache.stats().loads - before,
        })
    }
}
