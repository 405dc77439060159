//! The GPU raycaster over a bricked volume (`voxray_core::bricks`): the
//! frame's bands of levels by depth (`bricks::plan_bands`), as on the CPU
//! (`voxray_cpu::bricked`), the bricks of their levels in a **pool** (one
//! 3-D texture of brick slots, within the device's 3-D texture limit
//! whatever the volume's shape) and a **page table** (a header per level of
//! the pool, then per brick: its slot, left out, or pending). The shader
//! (`BRICKED`) casts each band's stretch of a ray through its level, finding
//! each sample's cell as the dense path does and reading it from its
//! brick's slot, whose apron holds the neighbours: with one band, the dense
//! GPU path's bytes with the shader's own filtering, and the parity
//! tolerance against the CPU with the texture unit's.
//!
//! A brick that no ray of the frame can read a sample of that matters
//! (`bricks::needed_bricks`: all zero for X-ray, outside the clip range,
//! fully transparent) is left out: its samples read a value of its own
//! range, which changes nothing. A brick of a finer level outside its
//! band's depths, or not uploaded yet, is pending: its samples come from the
//! first coarser level of the pool that holds all of the brick's extent
//! (named in its entry: one jump in the shader), at worst the pool's
//! coarsest level, which holds every brick it needs before a frame is
//! drawn (the coarsest band's; with bounded uploads, `set_upload_limit`, a
//! stand-in two levels below it). So a frame never shows a hole, and the
//! next frames refine it.
//!
//! The bricks come through the same `BrickCache` as the CPU's. The pool is
//! kept between frames, its slots reused least recently used first; the
//! page table is rewritten only when what is resident changes, so a frame
//! that only moves the camera within a plan uploads the uniforms.

use crate::{next_id, Field, FrameBands, Frames, GpuContext, Pages, Stage, VolumeInfo};
use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::Deref;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use voxray_core::blocks::Blocks;
use voxray_core::bricks::{
    self, Band, Brick, BrickCache, BrickGrid, BrickSource, Level, LevelChoice, MAX_BANDS,
};
use voxray_core::{
    with_voxels, Camera, Error, Image, RenderSettings, Resolved, Result, Scalar, VolumeFacts,
    VoxelData,
};

/// With an upload limit, the pool's coarsest level (filled before a frame
/// is drawn) is this many levels below the coarsest band's.
const STAND_IN: usize = 2;

/// Texels of a level's header in the page table (the shader's `HEADER_TEXELS`).
pub(crate) const HEADER_TEXELS: usize = 5;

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
/// (Its stats read as its own fields: `frame.pending`.)
pub struct BrickedGpuFrame {
    /// The pixels.
    pub image: Image,
    /// How it was made.
    pub stats: BrickedGpuStats,
}

impl Deref for BrickedGpuFrame {
    type Target = BrickedGpuStats;
    fn deref(&self) -> &BrickedGpuStats {
        &self.stats
    }
}

/// How a frame was made.
#[derive(Clone, Debug, PartialEq)]
pub struct BrickedGpuStats {
    /// The finest level drawn.
    pub level: usize,
    /// The bands drawn, near to far.
    pub bands: Vec<Band>,
    /// Bricks the frame reads that are in the pool.
    pub resident: usize,
    /// Bricks the frame would read that are not uploaded yet (their samples
    /// came from a coarser level): the next frames upload them.
    pub pending: usize,
    /// Bricks uploaded for this frame.
    pub uploaded: usize,
    /// Bricks of the levels drawn.
    pub bricks: usize,
}

/// One level of a frame's plan, prepared: its settings, bricks, blocks,
/// and which of its bricks the frame wants in the pool.
struct Part {
    level: usize,
    r: Resolved,
    grid: BrickGrid,
    /// Read (None: its settings skip it, known from the stored ranges).
    held: Vec<Option<Arc<Brick>>>,
    /// The value a left-out brick's samples read (`LevelFrame::fill`).
    fill: Vec<f32>,
    blocks: Arc<Blocks>,
    /// Can change a pixel (`bricks::needed_bricks`).
    needed: Vec<bool>,
    /// Needed and wanted in the pool this frame: in its bands' depths (the
    /// coarsest level: everywhere, as it stands in for the others).
    wanted: Vec<bool>,
}

/// The brick pool: slots of one 3-D texture, each holding one brick of
/// some level, reused least recently used first.
struct Pool {
    texture: wgpu::Texture,
    slots: [u32; 3],
    /// Which brick each slot holds, and the frame that last used it.
    owner: Vec<Option<(usize, usize)>>,
    used: Vec<u64>,
    /// (level, brick) → slot.
    map: HashMap<(usize, usize), u32>,
    /// Unique per texture: a field made for another is made again.
    id: u64,
}

/// The page table as last written, and the field that binds it.
struct PageTable {
    texture: wgpu::Texture,
    entries: Vec<[f32; 4]>,
    /// Which pool texture and block set the field binds.
    key: (u64, u64),
    field: Field,
}

/// What the renderer keeps between frames.
#[derive(Default)]
struct State {
    pool: Option<Pool>,
    /// The pool's levels' blocks end to end, and their id.
    blocks: Option<(Vec<(usize, Arc<Blocks>)>, Arc<Blocks>, u64, Vec<usize>)>,
    pages: Option<PageTable>,
    frame: u64,
}

/// A renderer for one bricked volume on one GPU context.
pub struct BrickedGpuRenderer<C: Deref<Target = GpuContext> = Arc<GpuContext>> {
    frames: Frames<C>,
    source: Arc<dyn BrickSource>,
    cache: Arc<BrickCache>,
    edge: usize,
    facts: VolumeFacts,
    limits: PoolLimits,
    upload_limit: Option<usize>,
    blocks: bricks::LevelBlocks,
    state: Mutex<State>,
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
            upload_limit: None,
            blocks: bricks::LevelBlocks::default(),
            state: Mutex::new(State::default()),
        })
    }

    /// At most `limit` bricks uploaded per frame (None: every brick a frame
    /// wants). The rest are pending and drawn from a coarser level until
    /// later frames upload them; the pool then also holds a stand-in level
    /// two below the coarsest band's, filled whole before the first frame.
    pub fn set_upload_limit(&mut self, limit: Option<usize>) {
        self.upload_limit = limit;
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

    /// The levels of `plan`, prepared (bricks read through the cache).
    fn prepare_plan(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        plan: &[Band],
    ) -> Result<Vec<Part>> {
        let mut levels = bricks::band_levels(plan);
        if self.upload_limit.is_some() {
            // With bounded uploads the stand-in is a level two below the
            // coarsest band's (1/64 of its bricks), so that even a frame of
            // one band refines from something cheap to fill at once.
            let last = *levels.last().expect("a plan has a band");
            let stand_in = (last + STAND_IN).min(self.levels().len() - 1);
            if stand_in > last {
                levels.push(stand_in);
            }
        }
        let coarsest = *levels.last().expect("a plan has a band");
        let mut parts = Vec::with_capacity(levels.len());
        for &l in &levels {
            let r =
                bricks::level_settings(settings, self.levels(), l).resolve_facts(&self.facts)?;
            let grid = BrickGrid::new(self.levels()[l].dims, self.edge)?;
            let read = bricks::frame_level(
                &self.cache,
                &*self.source,
                l,
                &grid,
                &r,
                &self.blocks,
                &|_, _| {},
            )?;
            let (held, fill, blocks) = (read.held, read.fill, read.blocks);
            let needed = bricks::needed_bricks(&grid, &blocks, &r);
            let wanted = if l == coarsest {
                needed.clone()
            } else {
                let near = bricks::bricks_in_bands(&self.levels()[l], &grid, camera, plan, l);
                needed.iter().zip(&near).map(|(&a, &b)| a && b).collect()
            };
            parts.push(Part {
                level: l,
                r,
                grid,
                held,
                fill,
                blocks,
                needed,
                wanted,
            });
        }
        Ok(parts)
    }

    /// One frame: `settings` resolved against level 0, the bands chosen by
    /// `choice` (the level rule by depth, then the finest level raised
    /// while the bricks exceed the cache's budget or the frame's bricks the
    /// pool), read back.
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        choice: LevelChoice,
    ) -> Result<BrickedGpuFrame> {
        let (image, stats) = self.frame(settings, camera, width, height, choice, |f, b, r| {
            self.frames
                .render_resolved(f, Some(b), Stage::default(), r, camera, width, height)
        })?;
        Ok(BrickedGpuFrame { image, stats })
    }

    /// `render` drawn into `target` (a `DISPLAY_FORMAT` texture of the
    /// context's device, as `GpuRenderer::render_to_texture`), not read back:
    /// the viewer's frames. X-ray needs an explicit window.
    pub fn render_to_texture(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        target: &wgpu::Texture,
        choice: LevelChoice,
    ) -> Result<BrickedGpuStats> {
        let (w, h) = (target.width(), target.height());
        let ((), s) = self.frame(settings, camera, w, h, choice, |f, b, r| {
            self.frames.to_texture(f, Some(b), r, camera, target)
        })?;
        Ok(s)
    }

    /// The frame's plan prepared, the pool brought up to date, then `draw`
    /// of the field, the bands and the finest level's settings.
    fn frame<T>(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        choice: LevelChoice,
        draw: impl FnOnce(&Field, &FrameBands, &Resolved) -> Result<T>,
    ) -> Result<(T, BrickedGpuStats)> {
        voxray_core::settings::check_image_size(width, height)?;
        voxray_core::bricks::check_settings(settings)?;
        camera.validate()?;
        let budget = self.cache.budget() as u64;
        let scalar = self.source.scalar_type();
        let side = self.edge + 3;
        let prepared: RefCell<Option<(Vec<Band>, Vec<Part>)>> = RefCell::new(None);
        // An error reading the bricks ends the frame (it is not a plan that does not fit).
        let error: RefCell<Option<Error>> = RefCell::new(None);
        let plan = bricks::choose_plan(
            &self.facts.name,
            self.levels(),
            choice,
            camera,
            height,
            |plan| {
                bricks::plan_fits_budget(self.levels(), plan, self.edge, scalar, budget)?;
                match self.prepare_plan(settings, camera, plan) {
                    Ok(parts) => {
                        let n: usize = parts
                            .iter()
                            .map(|p| p.wanted.iter().filter(|&&w| w).count())
                            .sum();
                        self.slots(n, side)?;
                        *prepared.borrow_mut() = Some((plan.to_vec(), parts));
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
        let plan = plan?;
        let (_, parts) = prepared
            .into_inner()
            .filter(|p| p.0 == plan)
            .ok_or_else(|| Error::invalid("the chosen plan was not prepared"))?;
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let out = self.frames.ctx.scoped("filling the brick pool", || {
            self.update_pool(&mut state, &parts)
        });
        let (uploaded, resident, pending) = match out {
            Ok(v) => v,
            Err(e) => {
                *state = State::default(); // nothing a failed upload left is trusted
                return Err(e);
            }
        };
        let levels: Vec<usize> = parts.iter().map(|p| p.level).collect();
        let mut bands = FrameBands {
            near: [0.0; 4],
            far: [0.0; 4],
            dt: [0.0; 4],
            step: [0.0; 4],
            header: [0; 4],
            max: [0; 4],
            count: plan.len().min(MAX_BANDS) as u32,
            levels: parts.len() as u32,
            tables: Vec::with_capacity(plan.len()),
        };
        let unit = self.levels()[0].unit() as f32;
        for (i, b) in plan.iter().take(MAX_BANDS).enumerate() {
            let j = levels.iter().position(|&l| l == b.level).expect("listed");
            let r = &parts[j].r;
            bands.near[i] = b.near;
            bands.far[i] = b.far;
            bands.dt[i] = r.step * unit;
            bands.step[i] = r.step;
            bands.header[i] = j as u32;
            bands.max[i] = r.max_samples;
            bands.tables.push(r.table);
        }
        let field = &state.pages.as_ref().expect("update_pool wrote it").field;
        let out = draw(field, &bands, &parts[0].r)?;
        Ok((
            out,
            BrickedGpuStats {
                level: plan[0].level,
                bands: plan,
                resident,
                pending,
                uploaded,
                bricks: parts.iter().map(|p| p.grid.len()).sum(),
            },
        ))
    }

    /// Brings the pool and the page table up to date for a frame of
    /// `parts`: the coarsest level's wanted bricks all, then the finer
    /// levels' (coarse to fine) up to the upload limit. Returns the bricks
    /// uploaded, resident and pending.
    fn update_pool(&self, state: &mut State, parts: &[Part]) -> Result<(usize, usize, usize)> {
        let ctx = &self.frames.ctx;
        let side = self.edge + 3;
        state.frame += 1;
        let frame = state.frame;
        let wanted: usize = parts
            .iter()
            .map(|p| p.wanted.iter().filter(|&&w| w).count())
            .sum();
        // A pool that holds the frame's bricks (grown by a quarter more, so
        // that a turn does not make it again at once).
        if state.pool.as_ref().is_none_or(|p| p.owner.len() < wanted) {
            state.pool = None; // the old pool's memory goes first
            let want = wanted + wanted / 4 + 8;
            let n = match self.slots(want, side) {
                Ok(_) => want,
                Err(_) => wanted,
            };
            let slots = self.slots(n, side).map_err(Error::invalid)?;
            let capacity = (slots[0] * slots[1] * slots[2]) as usize;
            let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("brick pool"),
                size: wgpu::Extent3d {
                    width: slots[0] * side as u32,
                    height: slots[1] * side as u32,
                    depth_or_array_layers: slots[2] * side as u32,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format: self.format().0,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            state.pool = Some(Pool {
                texture,
                slots,
                owner: vec![None; capacity],
                used: vec![0; capacity],
                map: HashMap::new(),
                id: next_id(),
            });
        }
        let pool = state.pool.as_mut().expect("made above");
        // Mark what is resident and wanted as used; list what is missing,
        // the coarsest level's first.
        let mut missing: Vec<(usize, usize)> = Vec::new();
        let mut resident = 0;
        for (j, p) in parts.iter().enumerate().rev() {
            for (id, &w) in p.wanted.iter().enumerate() {
                if !w {
                    continue;
                }
                match pool.map.get(&(p.level, id)) {
                    Some(&slot) => {
                        pool.used[slot as usize] = frame;
                        resident += 1;
                    }
                    None => missing.push((j, id)),
                }
            }
        }
        let anchor = parts.len() - 1;
        let must = missing.iter().filter(|(j, _)| *j == anchor).count();
        let take = must
            + self
                .upload_limit
                .unwrap_or(usize::MAX)
                .min(missing.len() - must);
        let (format_bytes, uploaded) = (self.format().1, take);
        for &(j, id) in &missing[..take] {
            // A free slot, else the least recently used one no brick of this frame holds.
            let slot = match pool.owner.iter().position(|o| o.is_none()) {
                Some(s) => s,
                None => (0..pool.owner.len())
                    .filter(|&s| pool.used[s] < frame)
                    .min_by_key(|&s| pool.used[s])
                    .ok_or_else(|| {
                        Error::invalid("the brick pool is full of this frame's bricks")
                    })?,
            };
            if let Some(old) = pool.owner[slot].take() {
                pool.map.remove(&old);
            }
            let p = &parts[j];
            pool.owner[slot] = Some((p.level, id));
            pool.used[slot] = frame;
            pool.map.insert((p.level, id), slot as u32);
            let brick = p.held[id]
                .as_ref()
                .expect("a wanted brick is needed, so it was read");
            self.upload(&pool.texture, pool.slots, slot as u32, brick, format_bytes)?;
        }
        let resident_now = resident + take;
        let pending = wanted - resident_now;

        // The pool's levels' blocks end to end (made again when the levels
        // or their blocks change; the key holds the blocks, so that
        // comparing by address is sound).
        let levels: Vec<(usize, Arc<Blocks>)> =
            parts.iter().map(|p| (p.level, p.blocks.clone())).collect();
        let same = |b: &(Vec<(usize, Arc<Blocks>)>, Arc<Blocks>, u64, Vec<usize>)| {
            b.0.len() == levels.len()
                && b.0
                    .iter()
                    .zip(&levels)
                    .all(|(x, y)| x.0 == y.0 && Arc::ptr_eq(&x.1, &y.1))
        };
        if state.blocks.as_ref().is_none_or(|b| !same(b)) {
            let mut all = Blocks {
                count: [0, 1, 1],
                min: Vec::new(),
                max: Vec::new(),
                zero: Vec::new(),
            };
            let mut bases = Vec::with_capacity(parts.len());
            for p in parts {
                bases.push(all.min.len());
                all.min.extend_from_slice(&p.blocks.min);
                all.max.extend_from_slice(&p.blocks.max);
                all.zero.extend_from_slice(&p.blocks.zero);
            }
            all.count[0] = all.min.len();
            state.blocks = Some((levels.clone(), Arc::new(all), next_id(), bases));
        }
        let (_, blocks, blocks_id, bases) = state.blocks.as_ref().expect("made above");

        // The page table: a header per level, then each level's entries.
        let mut entries = vec![[0.0f32; 4]; HEADER_TEXELS * parts.len()];
        for (j, p) in parts.iter().enumerate() {
            let level = self.levels()[p.level];
            let sp = level.spacing_vec();
            let inv = [1.0 / sp.x, 1.0 / sp.y, 1.0 / sp.z];
            let off = level.offset_vec();
            let page_base = entries.len();
            let h = &mut entries[HEADER_TEXELS * j..HEADER_TEXELS * (j + 1)];
            let f = |v: usize| v as f32;
            h[0] = [
                f(level.dims[0]),
                f(level.dims[1]),
                f(level.dims[2]),
                f(page_base),
            ];
            h[1] = [inv[0], inv[1], inv[2], f(bases[j])];
            h[2] = [off.x, off.y, off.z, 0.0];
            h[3] = [
                f(p.grid.count[0]),
                f(p.grid.count[1]),
                f(p.grid.count[2]),
                0.0,
            ];
            h[4] = [
                f(p.blocks.count[0]),
                f(p.blocks.count[1]),
                f(p.blocks.count[2]),
                0.0,
            ];
            for (id, &fill) in p.fill.iter().enumerate() {
                entries.push(match pool.map.get(&(p.level, id)) {
                    Some(&slot) => [slot as f32, 0.0, 0.0, 0.0],
                    None if !p.needed[id] => [-1.0, fill, 0.0, 0.0],
                    // Pending: the first coarser level of the pool that holds
                    // all of the brick's extent, where its samples are read
                    // (one jump, no loop in the shader).
                    None => [
                        -2.0,
                        fill,
                        self.stand_in_for(parts, pool, j, id) as f32,
                        0.0,
                    ],
                });
            }
        }
        let key = (pool.id, *blocks_id);
        let rows = |n: usize| n.div_ceil(crate::PAGE_ROW.min(n.max(1)));
        let reuse = state
            .pages
            .as_ref()
            .is_some_and(|t| t.key == key && t.entries.len() == entries.len());
        if reuse {
            let t = state.pages.as_mut().expect("checked");
            if t.entries != entries {
                let (w, h) = (t.texture.width() as usize, t.texture.height() as usize);
                let mut texels = entries.clone();
                texels.resize(w * h, [0.0; 4]);
                self.frames
                    .write_texture(&t.texture, bytemuck::cast_slice(&texels));
                t.entries = entries;
            }
        } else {
            let texture = self.frames.page_texture(entries.len());
            let (w, h) = (texture.width() as usize, texture.height() as usize);
            debug_assert_eq!(h, rows(entries.len()));
            let mut texels = entries.clone();
            texels.resize(w * h, [0.0; 4]);
            self.frames
                .write_texture(&texture, bytemuck::cast_slice(&texels));
            let finest = self.levels()[parts[0].level];
            let l0 = self.levels()[0];
            let (_, _, value_scale) = self.format();
            let mut field = Field::new(
                VolumeInfo {
                    dims: finest.dims,
                    spacing: finest.spacing_vec(),
                    unit: l0.unit() as f32,
                    box_size: l0.box_size(),
                    offset: finest.offset_vec(),
                },
                pool.texture.create_view(&Default::default()),
                value_scale,
                blocks.clone(),
                Some(Pages {
                    view: texture.create_view(&Default::default()),
                    edge: self.edge as u32,
                    count: parts[0].grid.count.map(|c| c as u32),
                    side: side as u32,
                    slots: pool.slots,
                }),
            );
            field.blocks_id = *blocks_id;
            state.pages = Some(PageTable {
                texture,
                entries,
                key,
                field,
            });
        }
        Ok((uploaded, resident_now, pending))
    }

    /// The first level of `parts` coarser than `parts[j]` whose bricks over
    /// brick `id` of `parts[j]` (its cells and a voxel of margin) are all
    /// in the pool or left out; the coarsest (which holds every brick a
    /// frame needs) when none before it does.
    fn stand_in_for(&self, parts: &[Part], pool: &Pool, j: usize, id: usize) -> usize {
        let fine = &parts[j];
        let lf = self.levels()[fine.level];
        let (sp, off) = (lf.spacing_vec(), lf.offset_vec());
        let c = fine.grid.coords(id);
        let e = fine.grid.edge as f32;
        // The brick's extent in world units.
        let lo = [0, 1, 2].map(|a| off.get(a) + (c[a] as f32 * e - 1.0) * sp.get(a));
        let hi = [0, 1, 2].map(|a| off.get(a) + ((c[a] + 1) as f32 * e + 1.0) * sp.get(a));
        for (k, coarse) in parts.iter().enumerate().skip(j + 1) {
            let lc = self.levels()[coarse.level];
            let (csp, coff) = (lc.spacing_vec(), lc.offset_vec());
            let g = &coarse.grid;
            let range = |a: usize| {
                let to = |w: f32| ((w - coff.get(a)) / csp.get(a)).max(0.0) / g.edge as f32;
                let b0 = (to(lo[a]) as usize).min(g.count[a] - 1);
                let b1 = (to(hi[a]).floor() as usize).min(g.count[a] - 1);
                b0..=b1
            };
            let held = range(2).all(|z| {
                range(1).all(|y| {
                    range(0).all(|x| {
                        let b = g.id([x, y, z]);
                        !coarse.needed[b] || pool.map.contains_key(&(coarse.level, b))
                    })
                })
            });
            if held || k + 1 == parts.len() {
                return k;
            }
        }
        parts.len() - 1
    }

    /// Writes `brick` into pool slot `slot`.
    fn upload(
        &self,
        pool: &wgpu::Texture,
        slots: [u32; 3],
        slot: u32,
        brick: &Brick,
        texel_bytes: u32,
    ) -> Result<()> {
        let side = (self.edge + 3) as u32;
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
        if bytes.len() != (side as usize).pow(3) * texel_bytes as usize {
            return Err(Error::invalid("a brick of the wrong size"));
        }
        self.frames
            .uploaded
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.frames.ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: pool,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: s[0] * side,
                    y: s[1] * side,
                    z: s[2] * side,
                },
                aspect: wgpu::TextureAspect::All,
            },
            &bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(side * texel_bytes),
                rows_per_image: Some(side),
            },
            wgpu::Extent3d {
                width: side,
                height: side,
                depth_or_array_layers: side,
            },
        );
        Ok(())
    }
}
