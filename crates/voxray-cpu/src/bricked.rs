//! The CPU raycaster over a bricked volume (`voxray_core::bricks`): a frame
//! picks one level of the pyramid (the level rule, or the caller's), reads
//! that level's bricks through the cache, and casts the same rays as
//! `CpuRenderer` through a `BrickedGrid`. At level 0 the image is the dense
//! renderer's, to the byte; a coarser level samples with its own voxel size
//! as the step, and the opacity correction counts that step in level 0's
//! unit steps, so a slab's opacity does not change with the level.

use crate::sampler::BrickedGrid;
use crate::{render_frame, FrameParams, Geometry, Rendered};
use std::sync::Arc;
pub use voxray_core::bricks::LevelChoice;
use voxray_core::bricks::{self, BrickCache, BrickGrid, BrickSource, Level};
use voxray_core::{Camera, Error, RenderSettings, Result, VolumeFacts, VoxelData};

/// A frame and how it was made.
pub struct BrickedFrame {
    /// The image and the sample counts.
    pub rendered: Rendered,
    /// The level drawn.
    pub level: usize,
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

    /// The level a frame of `camera` at `height` pixels draws under
    /// `choice`: the level rule's, or coarser while its bricks exceed the
    /// cache's budget.
    pub fn choose_level(&self, choice: LevelChoice, camera: &Camera, height: u32) -> Result<usize> {
        let budget = self.cache.budget() as u64;
        bricks::choose_level(
            &self.facts.name,
            self.levels(),
            choice,
            camera,
            height,
            |l| {
                bricks::fits_budget(
                    &self.levels()[l],
                    self.edge,
                    self.source.scalar_type(),
                    budget,
                )
            },
        )
    }

    /// One frame (see the module docs): `settings` resolved against level
    /// 0, the level chosen by `choice`, `progress(done, total)` in bricks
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
        camera.validate()?;
        let level = self.choose_level(choice, camera, height)?;
        let l = self.levels()[level];
        let r =
            bricks::level_settings(settings, self.levels(), level).resolve_facts(&self.facts)?;
        let grid = BrickGrid::new(l.dims, self.edge)?;
        let before = self.cache.stats().loads;
        let held = bricks::level_bricks(&self.cache, &*self.source, level, &grid, progress)?;
        let blocks = self
            .blocks
            .get(level, &grid, self.source.scalar_type(), &held)?;
        // As the dense renderer's `Geometry::of` (the spacing's inverse in f32).
        let l0 = self.levels()[0];
        let geometry = Geometry::new(
            l.spacing_vec(),
            l.offset_vec(),
            l0.box_size(),
            l0.unit() as f32,
            self.source.scalar_type(),
            self.facts.value_range,
        );
        let frame = FrameParams {
            r: &r,
            camera,
            width,
            height,
            rows: 0..height,
            progress,
            cancel: None,
        };
        macro_rules! draw {
            ($($variant:ident),*) => {{
                let first = held.first().map(|b| b.data.scalar_type());
                match first {
                    $(Some(voxray_core::ScalarType::$variant) => {
                        let slices: Vec<_> = held
                            .iter()
                            .map(|b| match &b.data {
                                VoxelData::$variant(v) => Ok(&v[..]),
                                _ => Err(Error::invalid("a brick of another voxel type")),
                            })
                            .collect::<Result<_>>()?;
                        if r.linear {
                            render_frame(&geometry, &blocks, &BrickedGrid::<_, true>::new(&grid, slices, true)?, &frame, true)
                        } else {
                            render_frame(&geometry, &blocks, &BrickedGrid::<_, false>::new(&grid, slices, false)?, &frame, true)
                        }
                    })*
                    None => return Err(Error::invalid("a level without bricks")),
                }
            }};
        }
        let rendered = draw!(I8, U8, I16, U16, I32, U32, F32, F64);
        Ok(BrickedFrame {
            rendered,
            level,
            bricks: held.len(),
            loaded: self.cache.stats().loads - before,
        })
    }
}
