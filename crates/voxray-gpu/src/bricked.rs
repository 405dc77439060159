//! The GPU raycaster over a bricked volume (`voxray_core::bricks`): one level
//! of the pyramid per frame, as on the CPU (`voxray_cpu::bricked`), its
//! bricks in a **pool** (one 3-D texture of brick slots, within the device's
//! 3-D texture limit whatever the volume's shape) and a **page table** (per
//! brick: its slot, or none). A brick that no ray of the frame can read a
//! sample of that matters (`bricks::needed_bricks`: all zero for X-ray,
//! outside the clip range, fully transparent) is left out of the pool, so a
//! pool smaller than the level still draws it; its samples read a value of
//! its own range, which changes nothing. The shader (`BRICKED`) finds each
//! sample's cell in the level as the dense path does, then reads it from its
//! brick's slot, whose apron holds the neighbours: the dense GPU path's
//! bytes with the shader's own filtering, and the parity tolerance against
//! the CPU with the texture unit's.
//!
//! The bricks come through the same `BrickCache` as the CPU's; the pool is
//! kept between frames and rebuilt only when the level or the set of bricks
//! needed changes, so a frame that only moves the camera uploads the uniforms.

use crate::{Field, Frames, GpuContext, Pages, Stage, VolumeInfo};
use std::cell::RefCell;
use std::ops::Deref;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use voxray_core::blocks::Blocks;
use voxray_core::bricks::{self, Brick, BrickCache, BrickGrid, BrickSource, Level, LevelChoice};
use voxray_core::{
    with_voxels, Camera, Error, Image, RenderSettings, Result, Scalar, VolumeFacts, VoxelData,
};

/// How big a pool may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PoolLimits {
    /// At most this many bricks (None: as many as the bytes and the texture limit allow).
    pub bricks: Option<usize>,
    /// At most this many bytes of texture.
    pub bytes: u64,
}

impl Default for PoolLimits {
    fn default() -> Self {
        PoolLimits {
            bricks: None,
            bytes: 2 << 30,
        }
    }
}

/// A frame and how it was made.
pub struct BrickedGpuFrame {
    /// The pixels.
    pub image: Image,
    /// The level drawn.
    pub level: usize,
    /// Bricks in the pool (those the frame needs).
    pub resident: usize,
    /// Bricks of the level.
    pub bricks: usize,
}

/// What the pool holds: the level, the bricks needed, and the field that
/// binds the pool and the page table.
struct Pool {
    level: usize,
    needed: Vec<bool>,
    field: Field,
    /// Kept alive while the field's views are.
    _textures: (wgpu::Texture, wgpu::Texture),
}

/// A renderer for one bricked volume on one GPU context.
pub struct BrickedGpuRenderer<C: Deref<Target = GpuContext> = Arc<GpuContext>> {
    frames: Frames<C>,
    source: Arc<dyn BrickSource>,
    cache: Arc<BrickCache>,
    edge: usize,
    facts: VolumeFacts,
    limits: PoolLimits,
    blocks: bricks::LevelBlocks,
    pool: Mutex<Option<Pool>>,
}

impl<C: Deref<Target = GpuContext>> BrickedGpuRenderer<C> {
    /// The renderer of `source` on `ctx`, bricks of `edge`³ cells read
    /// through `cache`, the pool within `limits`.
    pub fn new(
        ctx: C,
        source: Arc<dyn BrickSource>,
        cache: Arc<BrickCache>,
        edge: usize,
        limits: PoolLimits,
    ) -> Result<Self> {
        let facts = bricks::facts_of(&*source)?;
        BrickGrid::new(facts.dims, edge)?;
        Ok(BrickedGpuRenderer {
            frames: Frames::new(ctx, 0),
            source,
            cache,
            edge,
            facts,
            limits,
            blocks: bricks::LevelBlocks::default(),
            pool: Mutex::new(None),
        })
    }

    /// The levels, finest first.
    pub fn levels(&self) -> &[Level] {
        self.source.levels()
    }

    /// Bytes written to the GPU through the queue so far (the pool's bricks,
    /// page tables, and per frame the uniforms).
    pub fn bytes_uploaded(&self) -> u64 {
        self.frames.uploaded.load(Ordering::Relaxed)
    }

    /// The context it renders on.
    pub fn context(&self) -> &GpuContext {
        &self.frames.ctx
    }

    /// Texel bytes and the texel-to-data scale of the pool (8-bit data in
    /// `R8Unorm` where the texture unit filters, else `R32Float`: as the
    /// dense path uploads it).
    fn format(&self) -> (wgpu::TextureFormat, u32, f32) {
        if self.frames.ctx.hw_filter && self.source.scalar_type() == voxray_core::ScalarType::U8 {
            (wgpu::TextureFormat::R8Unorm, 1, 255.0)
        } else {
            (wgpu::TextureFormat::R32Float, 4, 1.0)
        }
    }

    /// The slots per axis of a pool of `n` bricks of `side`³ voxels within
    /// the device's 3-D texture limit and `limits`, or why there is none.
    fn slots(&self, n: usize, side: usize) -> std::result::Result<[u32; 3], String> {
        let max = self.frames.ctx.limits.max_texture_dimension_3d as usize;
        let per_axis = max / side;
        let n = n.max(1);
        if let Some(b) = self.limits.bricks {
            if n > b {
                return Err(format!(
                    "it needs {n} bricks in the GPU's pool, which holds {b}"
                ));
            }
        }
        let bytes = n as u64 * (side as u64).pow(3) * self.format().1 as u64;
        if bytes > self.limits.bytes {
            return Err(format!(
                "its {n} bricks need {} MiB of GPU pool, more than its {} MiB",
                bytes >> 20,
                self.limits.bytes >> 20
            ));
        }
        let sx = n.min(per_axis).max(1);
        let sy = n.div_ceil(sx).min(per_axis).max(1);
        let sz = n.div_ceil(sx * sy);
        if per_axis == 0 || sz > per_axis {
            return Err(format!(
                "its {n} bricks of {side}³ voxels do not fit this GPU's largest 3-D texture ({max} per side)"
            ));
        }
        Ok([sx as u32, sy as u32, sz as u32])
    }

    /// One frame: `settings` resolved against level 0, the level chosen by
    /// `choice` (the level rule, then coarser while the bricks exceed the
    /// cache's budget or the frame's bricks the pool), read back.
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        choice: LevelChoice,
    ) -> Result<BrickedGpuFrame> {
        voxray_core::settings::check_image_size(width, height)?;
        camera.validate()?;
        let budget = self.cache.budget() as u64;
        let scalar = self.source.scalar_type();
        let edge = self.edge;
        // A level fits when its bricks fit the cache's budget and the ones
        // this frame needs fit the pool.
        type Prepared = (
            usize,
            voxray_core::Resolved,
            Vec<Arc<Brick>>,
            Arc<Blocks>,
            Vec<bool>,
        );
        let prepared: RefCell<Option<Prepared>> = RefCell::new(None);
        // An error reading the bricks ends the frame (it is not a level that does not fit).
        let error: RefCell<Option<Error>> = RefCell::new(None);
        let level = bricks::choose_level(
            &self.facts.name,
            self.levels(),
            choice,
            camera,
            height,
            |l| {
                bricks::fits_budget(&self.levels()[l], edge, scalar, budget)?;
                let attempt = || -> Result<_> {
                    let r = bricks::level_settings(settings, self.levels(), l)
                        .resolve_facts(&self.facts)?;
                    let grid = BrickGrid::new(self.levels()[l].dims, edge)?;
                    let held =
                        bricks::level_bricks(&self.cache, &*self.source, l, &grid, &|_, _| {})?;
                    let blocks = self
                        .blocks
                        .get(l, &grid, self.source.scalar_type(), &held)?;
                    let needed = bricks::needed_bricks(&grid, &blocks, &r);
                    Ok((r, held, blocks, needed, grid))
                };
                match attempt() {
                    Ok((r, held, blocks, needed, grid)) => {
                        let n = needed.iter().filter(|&&b| b).count();
                        self.slots(n, grid.side())?;
                        *prepared.borrow_mut() = Some((l, r, held, blocks, needed));
                        Ok(())
                    }
                    Err(e) => {
                        let text = e.to_string();
                        *error.borrow_mut() = Some(e);
                        Err(text)
                    }
                }
            },
        );
        if let Some(e) = error.into_inner() {
            return Err(e);
        }
        let level = level?;
        let (l, r, held, blocks, needed) = prepared
            .into_inner()
            .filter(|p| p.0 == level)
            .ok_or_else(|| Error::invalid("the chosen level was not prepared"))?;
        let grid = BrickGrid::new(self.levels()[l].dims, edge)?;
        let mut pool = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        if pool
            .as_ref()
            .is_none_or(|p| p.level != l || p.needed != needed)
        {
            *pool = None; // the old pool's memory goes first
            *pool = Some(self.frames.ctx.scoped("filling the brick pool", || {
                self.fill_pool(l, &grid, &held, blocks.clone(), needed.clone())
            })?);
        }
        let p = pool.as_ref().expect("filled above");
        let image =
            self.frames
                .render_resolved(&p.field, Stage::default(), &r, camera, width, height)?;
        Ok(BrickedGpuFrame {
            image,
            level: l,
            resident: needed.iter().filter(|&&b| b).count(),
            bricks: grid.len(),
        })
    }

    /// The pool and page table of level `l` holding the bricks `needed`.
    fn fill_pool(
        &self,
        l: usize,
        grid: &BrickGrid,
        held: &[Arc<Brick>],
        blocks: Arc<Blocks>,
        needed: Vec<bool>,
    ) -> Result<Pool> {
        let ctx = &self.frames.ctx;
        let side = grid.side();
        let n = needed.iter().filter(|&&b| b).count();
        let slots = self.slots(n, side).map_err(Error::invalid)?;
        let (format, texel_bytes, value_scale) = self.format();
        let pool = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("brick pool"),
            size: wgpu::Extent3d {
                width: slots[0] * side as u32,
                height: slots[1] * side as u32,
                depth_or_array_layers: slots[2] * side as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let mut entries = vec![[0.0f32; 4]; grid.len()];
        let mut slot = 0u32;
        for (id, brick) in held.iter().enumerate() {
            if !needed[id] {
                entries[id] = [-1.0, brick.range.0 as f32, 0.0, 0.0];
                continue;
            }
            entries[id] = [slot as f32, 0.0, 0.0, 0.0];
            let s = [
                slot % slots[0],
                slot / slots[0] % slots[1],
                slot / (slots[0] * slots[1]),
            ];
            let bytes: Vec<u8> = match &brick.data {
                VoxelData::U8(v) if texel_bytes == 1 => v.to_vec(),
                data => {
                    let values: Vec<f32> =
                        with_voxels!(data, v => v.iter().map(|x| x.to_f32()).collect());
                    bytemuck::cast_slice(&values).to_vec()
                }
            };
            self.frames
                .uploaded
                .fetch_add(bytes.len() as u64, Ordering::Relaxed);
            ctx.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &pool,
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: s[0] * side as u32,
                        y: s[1] * side as u32,
                        z: s[2] * side as u32,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                &bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(side as u32 * texel_bytes),
                    rows_per_image: Some(side as u32),
                },
                wgpu::Extent3d {
                    width: side as u32,
                    height: side as u32,
                    depth_or_array_layers: side as u32,
                },
            );
            slot += 1;
        }
        let pages = self.frames.page_texture(entries.len());
        let (w, h) = (pages.width() as usize, pages.height() as usize);
        entries.resize(w * h, [0.0; 4]);
        self.frames
            .write_texture(&pages, bytemuck::cast_slice(&entries));
        let level = self.levels()[l];
        let l0 = self.levels()[0];
        let field = Field::new(
            VolumeInfo {
                dims: level.dims,
                spacing: level.spacing_vec(),
                unit: l0.unit() as f32,
                box_size: l0.box_size(),
                offset: level.offset_vec(),
            },
            pool.create_view(&Default::default()),
            value_scale,
            blocks,
            Some(Pages {
                view: pages.create_view(&Default::default()),
                edge: grid.edge as u32,
                count: grid.count.map(|c| c as u32),
                side: side as u32,
                slots,
            }),
        );
        Ok(Pool {
            level: l,
            needed,
            field,
            _textures: (pool, pages),
        })
    }
}
