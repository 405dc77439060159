//! voxray-cpu: the CPU reference raycaster. Every other renderer is checked
//! against it. Rays run in parallel in tiles with rayon; each pixel depends
//! only on its own ray, so the image is the same bytes whatever the thread count.

#![warn(missing_docs)]

pub use voxray_core::blocks;
pub mod bricked;
mod channels;
pub mod cubic;
pub mod part;
pub mod pick;
pub mod sampler;

use blocks::{Blocks, Dda};
use rayon::prelude::*;
use sampler::{Grid, Point, Sampler};
use std::ops::{Deref, Range};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use voxray_core::math::{jitter_fraction, window_unit, RaySegments, WindowMap, CAP_DEPTH};
use voxray_core::{
    with_voxels, Camera, Image, Mode, RenderSettings, Resolved, Result, ScalarType, Vec3, Volume,
};

/// Tile edge in pixels: neighbouring rays read neighbouring voxels.
const TILE: u32 = 16;

pub use voxray_core::Stats;

/// A frame with the CPU's sample counts.
pub struct Rendered {
    /// The rendered pixels.
    pub image: Image,
    /// How many rays met the box and how many samples they spanned and read.
    pub stats: Stats,
}

/// A renderer for one volume: holds what can be computed once per volume
/// (the empty-space blocks) so that successive frames reuse it. `V` is how
/// it holds the volume: borrowed (`&Volume`) or shared (`Arc<Volume>`, for a
/// renderer that must own what it renders, as a Python object does).
pub struct CpuRenderer<V: Deref<Target = Volume> = std::sync::Arc<Volume>> {
    volume: V,
    blocks: Blocks,
    /// `blocks` for the cubic B-spline's wider reach, made on its first frame.
    cubic_blocks: std::sync::OnceLock<Blocks>,
    /// Whether rays take their samples eight at a time where the CPU can
    /// (AVX2); the same bytes either way.
    wide: bool,
    /// Several channels on the volume's grid (`set_channels`): frames mix them.
    channels: Option<std::sync::Arc<voxray_core::channels::Channels>>,
}

impl<V: Deref<Target = Volume>> CpuRenderer<V> {
    /// Errors for a volume the renderers cannot take (fewer than 2 voxels
    /// along an axis, dimensions that do not match the data, a bad spacing).
    pub fn new(volume: V) -> Result<Self> {
        let blocks = Blocks::new(&volume)?;
        Ok(CpuRenderer {
            volume,
            blocks,
            cubic_blocks: std::sync::OnceLock::new(),
            wide: true,
            channels: None,
        })
    }

    /// Turns the eight-wide sampling (AVX2, where the CPU has it) on or off:
    /// the images are the same bytes either way (a test holds them to it);
    /// off exists to show that, and to time the difference.
    pub fn set_wide(&mut self, on: bool) {
        self.wide = on;
    }

    /// Renders `channels` (whose channel 0 is this renderer's volume) mixed
    /// in every frame from here on (`voxray_core::channels`); errors when
    /// their grid is not the volume's.
    pub fn set_channels(
        &mut self,
        channels: std::sync::Arc<voxray_core::channels::Channels>,
    ) -> Result<()> {
        if channels.dims != self.volume.dims {
            return Err(voxray_core::Error::invalid(format!(
                "{}: the channels' grid is not the volume's",
                self.volume.name
            )));
        }
        self.channels = Some(channels);
        Ok(())
    }

    /// The channels it mixes, if it was given several (`set_channels`).
    pub fn channels(&self) -> Option<&std::sync::Arc<voxray_core::channels::Channels>> {
        self.channels.as_ref()
    }

    /// The volume it renders.
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// One frame: `settings` resolved against the volume, seen through `camera`,
    /// `width`×`height` pixels (all checked by `RenderSettings::resolve_frame`).
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Rendered> {
        self.render_with_progress(settings, camera, width, height, &|_, _| {})
    }

    /// As `render`, calling `progress(done, total)` (in tiles) as tiles finish.
    pub fn render_with_progress(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<Rendered> {
        self.render_inner(
            settings,
            camera,
            width,
            height,
            0..height,
            progress,
            None,
            true,
        )
    }

    /// Rows `rows` of the `width`×`height` frame `render` gives, as an image
    /// `width` × `rows.len()`: a frame in bands, for a caller that must not
    /// be busy for a whole frame at once (a browser page's one thread). Each
    /// pixel is the one `render` gives, except that X-ray pixels stay raw
    /// line integrals until `finish_bands` maps the assembled frame (its
    /// default window spans the whole frame's maximum).
    pub fn render_rows(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        rows: Range<u32>,
    ) -> Result<Rendered> {
        if rows.start > rows.end || rows.end > height {
            return Err(voxray_core::Error::invalid(format!(
                "rows {}..{} of a frame {height} high",
                rows.start, rows.end
            )));
        }
        self.render_inner(
            settings,
            camera,
            width,
            height,
            rows,
            &|_, _| {},
            None,
            false,
        )
    }

    /// Finishes a frame assembled from `render_rows` bands into what `render`
    /// gives (X-ray: the window and colours; other modes are finished).
    pub fn finish_bands(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        image: &mut Image,
    ) -> Result<()> {
        if settings.mode == Mode::Xray {
            settings
                .resolve_frame(&self.volume, camera, image.width, image.height)?
                .finish_xray(image);
        }
        Ok(())
    }

    /// As `render_with_progress`, giving up with `Error::Cancelled` once
    /// `cancel` is set: each tile looks at it before it starts.
    pub fn render_cancellable(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Rendered> {
        self.render_inner(
            settings,
            camera,
            width,
            height,
            0..height,
            progress,
            Some(cancel),
            true,
        )
    }

    /// The largest X-ray line integral (data units × voxel units) over the
    /// rays of this view: what the default X-ray window reaches up to, and
    /// the range the viewer's X-ray window sliders span.
    pub fn line_integral_max(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<f32> {
        let s = RenderSettings {
            mode: voxray_core::Mode::Xray,
            ..settings.clone()
        };
        let out = self.render_inner(
            &s,
            camera,
            width,
            height,
            0..height,
            &|_, _| {},
            None,
            false,
        )?;
        Ok(out
            .image
            .pixels
            .iter()
            .filter(|p| p[3] > 0.0)
            .map(|p| p[0])
            .fold(0.0, f32::max))
    }

    #[allow(clippy::too_many_arguments)]
    fn render_inner(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        rows: Range<u32>,
        progress: &(dyn Fn(usize, usize) + Sync),
        cancel: Option<&AtomicBool>,
        finish: bool,
    ) -> Result<Rendered> {
        let mut r = settings.resolve_frame(&self.volume, camera, width, height)?;
        if let Some(ch) = &self.channels {
            r.channels = voxray_core::channels::resolve(settings, &r, ch)?;
        } else if !settings.channels.is_empty() {
            return Err(voxray_core::Error::invalid(format!(
                "the settings describe {} channels beyond the first, the renderer holds one volume",
                settings.channels.len()
            )));
        }
        let dims = self.volume.dims;
        let frame = FrameParams {
            r: &r,
            camera,
            width,
            height,
            rows,
            progress,
            cancel,
        };
        let out = with_voxels!(&self.volume.data, v => {
            if let (false, Some(ch)) = (r.channels.is_empty(), &self.channels) {
                let grid = channels::ChannelGrid::new(ch);
                let transparent = if r.mode == Mode::Composite && r.empty_space_skipping {
                    voxray_core::channels::transparent_mask(ch, &r.channels)
                } else {
                    Vec::new()
                };
                // The volume's own sampler stands in for the one a ray context
                // holds; the channel ops sample the packed grid.
                let s = Grid::<_, true>::new(v, dims)?;
                let radii = skip_radii(&self.blocks, &transparent);
                let mut ctx = RayContext::new(&Geometry::of(&self.volume), &self.blocks, &transparent, &r, &s);
                ctx.channels = Some(&grid);
                ctx.radii = &radii;
                render_tiles(&frame, finish, |o, d, offset, stats| ctx.trace(o, d, offset, stats))
            } else if r.cubic {
                let cubic = cubic::Cubic::new(Grid::<_, true>::new(v, dims)?, dims);
                let blocks = self.cubic_blocks.get_or_init(|| self.blocks.dilated());
                self.run(&cubic, blocks, &frame, finish)
            } else if r.linear {
                self.run(&Grid::<_, true>::new(v, dims)?.with_wide(self.wide), &self.blocks, &frame, finish)
            } else {
                self.run(&Grid::<_, false>::new(v, dims)?, &self.blocks, &frame, finish)
            }
        });
        match cancel {
            Some(c) if c.load(Ordering::Relaxed) => Err(voxray_core::Error::Cancelled),
            _ => Ok(out),
        }
    }

    fn run<S: Sampler>(
        &self,
        sampler: &S,
        blocks: &Blocks,
        frame: &FrameParams,
        finish: bool,
    ) -> Rendered {
        render_frame(&Geometry::of(&self.volume), blocks, sampler, frame, finish)
    }
}

/// Where a volume (or one level of a bricked volume) lies: what a ray needs
/// to go from world to index space and to cut its samples.
#[derive(Clone)]
pub(crate) struct Geometry {
    /// World → index space: subtract `offset`, divide by the spacing.
    pub inv_spacing: Vec3,
    /// Where voxel (0, 0, 0) lies (0, except for a coarser level).
    pub offset: Vec3,
    /// One unit step in world units (level 0's smallest spacing).
    pub unit: f32,
    /// The voxel type, and the value range (for the exactness of the window test).
    pub scalar_type: ScalarType,
    pub value_range: (f64, f64),
}

impl Geometry {
    /// A grid of spacing `sp` (f32, as the samplers take it) whose first
    /// voxel lies at `offset`, rays cast in steps of `unit` (through the box
    /// `Resolved::clip` gives).
    pub(crate) fn new(
        sp: Vec3,
        offset: Vec3,
        unit: f32,
        scalar_type: ScalarType,
        value_range: (f64, f64),
    ) -> Geometry {
        Geometry {
            inv_spacing: Vec3::new(1.0 / sp.x, 1.0 / sp.y, 1.0 / sp.z),
            offset,
            unit,
            scalar_type,
            value_range,
        }
    }
    fn of(volume: &Volume) -> Geometry {
        Geometry::new(
            volume.spacing_vec(),
            Vec3::ZERO,
            volume.unit_step() as f32,
            volume.scalar_type(),
            volume.value_range(),
        )
    }
}

/// One frame of rays through `sampler`, skipping with `blocks`: the tiles in
/// parallel, assembled into the image.
pub(crate) fn render_frame<S: Sampler>(
    geometry: &Geometry,
    blocks: &Blocks,
    sampler: &S,
    frame: &FrameParams,
    finish: bool,
) -> Rendered {
    let transparent = transparent_blocks(blocks, frame.r);
    let radii = skip_radii(blocks, &transparent);
    let mut ctx = RayContext::new(geometry, blocks, &transparent, frame.r, sampler);
    ctx.radii = &radii;
    render_tiles(frame, finish, |o, d, offset, stats| {
        ctx.trace(o, d, offset, stats)
    })
}

/// The blocks a composite frame's rays may jump over whatever they hold
/// (none in other modes, or without skipping).
fn transparent_blocks(blocks: &Blocks, r: &Resolved) -> Vec<bool> {
    match (r.mode, r.window, &r.preintegrated) {
        (Mode::Composite, Some(w), Some(p)) if r.empty_space_skipping => {
            blocks.segment_mask(&p.base, w, r.step)
        }
        (Mode::Composite, Some(w), None) if r.empty_space_skipping => {
            blocks.transparent_mask(&r.table, w)
        }
        _ => Vec::new(),
    }
}

/// The verdict radii of a frame's `transparent` blocks (none without them).
fn skip_radii(blocks: &Blocks, transparent: &[bool]) -> Vec<u8> {
    if transparent.is_empty() {
        return Vec::new();
    }
    voxray_core::blocks::verdict_radii(blocks.count, transparent, voxray_core::blocks::RADIUS_CAP)
}

/// One level of a banded frame (`render_banded`): where it lies, its
/// blocks, its sampler, and the settings resolved for its step.
pub(crate) struct LevelPart<'a, S> {
    pub geometry: Geometry,
    pub blocks: &'a Blocks,
    pub sampler: &'a S,
    pub r: &'a Resolved,
}

/// One frame whose rays take their samples from several levels: each
/// band's stretch of a ray (`bricks::band_span`) from `parts[i]` for band
/// `(i, band)`, near to far, with what the ray gathered carried from one
/// stretch to the next. `frame.r` gives what all levels share (mode,
/// window, early termination, background).
pub(crate) fn render_banded<S: Sampler>(
    parts: &[LevelPart<S>],
    bands: &[(usize, voxray_core::bricks::Band)],
    frame: &FrameParams,
    finish: bool,
) -> Rendered {
    let transparent: Vec<Vec<bool>> = parts
        .iter()
        .map(|p| transparent_blocks(p.blocks, p.r))
        .collect();
    let radii: Vec<Vec<u8>> = parts
        .iter()
        .zip(&transparent)
        .map(|(p, t)| skip_radii(p.blocks, t))
        .collect();
    let ctxs: Vec<RayContext<S>> = parts
        .iter()
        .zip(transparent.iter().zip(&radii))
        .map(|(p, (t, radii))| {
            let mut ctx = RayContext::new(&p.geometry, p.blocks, t, p.r, p.sampler);
            ctx.radii = radii;
            ctx
        })
        .collect();
    let camera = frame.camera;
    let perspective = camera.projection == voxray_core::camera::Projection::Perspective;
    render_tiles(frame, finish, |o, d, offset, stats| {
        // Level 0's box, cropped and cut by the clip planes (`Clip::ray`).
        let Some((t0, t1)) = frame.r.clip.ray(o, d) else {
            return frame.r.background_pixel();
        };
        stats.rays += 1;
        let cos = if perspective {
            d.dot(camera.forward)
        } else {
            1.0
        };
        let mut st = RayState::new(frame.r);
        for (i, band) in bands {
            let (ta, tb) = voxray_core::bricks::band_span(t0, t1, band, cos);
            if tb > ta {
                ctxs[*i].span_any(o, d, ta, tb, offset, &mut st, stats);
                if st.ended(frame.r) {
                    break;
                }
            }
        }
        ctxs[0].finish(&st)
    })
}

/// The tiles of one frame in parallel, each pixel's colour from `trace(o,
/// d, offset, stats)` of its ray, assembled into the image.
fn render_tiles(
    frame: &FrameParams,
    finish: bool,
    trace: impl Fn(Vec3, Vec3, f32, &mut Stats) -> [f32; 4] + Sync,
) -> Rendered {
    let FrameParams {
        r,
        camera,
        width,
        height,
        ref rows,
        progress,
        cancel,
    } = *frame;
    let (top, band) = (rows.start, rows.end - rows.start);
    let tiles_x = width.div_ceil(TILE);
    let tiles = (tiles_x * band.div_ceil(TILE)) as usize;
    let done = AtomicUsize::new(0);
    let results: Vec<(Vec<[f32; 4]>, Stats)> = (0..tiles)
        .into_par_iter()
        .map(|t| {
            let (x0, y0) = ((t as u32 % tiles_x) * TILE, (t as u32 / tiles_x) * TILE);
            let mut stats = Stats::default();
            if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                // The caller discards the frame: leave the tile empty.
                return (Vec::new(), stats);
            }
            let mut out = Vec::with_capacity((TILE * TILE) as usize);
            // Rays are those of the whole frame: the band's row y is the frame's top + y.
            for y in top + y0..top + (y0 + TILE).min(band) {
                for x in x0..(x0 + TILE).min(width) {
                    let (o, d) = camera.ray(x, y, width, height);
                    let offset = r.jitter_seed.map_or(0.5, |s| jitter_fraction(s, x, y));
                    out.push(trace(o, d, offset, &mut stats));
                }
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, tiles);
            (out, stats)
        })
        .collect();
    let mut image = Image::new(width, band);
    let mut stats = Stats::default();
    for (t, (px, s)) in results.into_iter().enumerate() {
        stats += s;
        let (x0, y0) = ((t as u32 % tiles_x) * TILE, (t as u32 / tiles_x) * TILE);
        let w = (x0 + TILE).min(width) - x0;
        for (i, p) in px.into_iter().enumerate() {
            let (x, y) = (x0 + i as u32 % w, y0 + i as u32 / w);
            image.pixels[(y * width + x) as usize] = p;
        }
    }
    if r.mode == Mode::Xray && finish {
        r.finish_xray(&mut image);
    }
    Rendered { image, stats }
}

/// One frame's parameters, as `run` reads them.
pub(crate) struct FrameParams<'a> {
    r: &'a Resolved,
    camera: &'a Camera,
    width: u32,
    height: u32,
    /// The rows traced (all of them: `0..height`).
    rows: Range<u32>,
    progress: &'a (dyn Fn(usize, usize) + Sync),
    cancel: Option<&'a AtomicBool>,
}

/// Renders one frame (builds the empty-space blocks each call; keep a
/// `CpuRenderer` for several frames of one volume).
pub fn render(
    volume: &Volume,
    settings: &RenderSettings,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Rendered> {
    CpuRenderer::new(volume)?.render(settings, camera, width, height)
}

impl<V: Deref<Target = Volume> + Send + Sync> voxray_core::Renderer for CpuRenderer<V> {
    fn volume(&self) -> &Volume {
        &self.volume
    }
    fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<voxray_core::Frame> {
        voxray_core::Renderer::render_with_progress(
            self,
            settings,
            camera,
            width,
            height,
            &|_, _| {},
        )
    }
    fn render_with_progress(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<voxray_core::Frame> {
        let r = CpuRenderer::render_with_progress(self, settings, camera, width, height, progress)?;
        Ok(voxray_core::Frame {
            image: r.image,
            stats: Some(r.stats),
        })
    }
    fn render_cancellable(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        width: u32,
        height: u32,
        progress: &(dyn Fn(usize, usize) + Sync),
        cancel: &AtomicBool,
    ) -> Result<voxray_core::Frame> {
        let r = CpuRenderer::render_cancellable(
            self, settings, camera, width, height, progress, cancel,
        )?;
        Ok(voxray_core::Frame {
            image: r.image,
            stats: Some(r.stats),
        })
    }
    fn describe(&self) -> String {
        format!("CPU, {} threads", rayon::current_num_threads())
    }
}

/// Everything a ray needs, fixed for the frame.
struct RayContext<'a, S> {
    sampler: &'a S,
    blocks: &'a Blocks,
    transparent: &'a [bool],
    /// `transparent`'s verdict radii (`Blocks::verdict_radii`), for the
    /// composite walk (`march_radius`); empty: walk the DDA.
    radii: &'a [u8],
    r: &'a Resolved,
    /// World → index space: subtract `offset`, divide by the spacing.
    inv_spacing: Vec3,
    offset: Vec3,
    /// One unit step in world units (the smallest spacing).
    unit: f32,
    /// Table coordinates at or below `.0` and at or above `.1` have opacity 0.
    opaque: (f32, f32),
    /// MIP: the table coordinate up to which every value shows as the
    /// bottom of the window does (`Resolved::mip_dim`).
    mip_dim: f32,
    /// The volume's value range, where interpolated samples provably stay
    /// inside it (integers up to 16 bits are exact in f32); None otherwise.
    value_range: Option<(f32, f32)>,
    /// The CPU has AVX2 (`avx2`).
    wide: bool,
    /// Several channels: the packed grid the channel ops sample.
    channels: Option<&'a channels::ChannelGrid<'a>>,
    /// A part of a sort-last frame (`part`): the blocks whose samples this
    /// part takes; every other block is passed over whatever it holds.
    part: Option<&'a [bool]>,
    /// The part's blocks and one more around them, as a box in world
    /// coordinates: a ray that misses it takes none of the part's samples,
    /// and one that has left it takes no more.
    part_box: (Vec3, Vec3),
}

impl<'a, S: Sampler> RayContext<'a, S> {
    fn new(
        g: &Geometry,
        blocks: &'a Blocks,
        transparent: &'a [bool],
        r: &'a Resolved,
        sampler: &'a S,
    ) -> Self {
        RayContext {
            sampler,
            blocks,
            transparent,
            radii: &[],
            r,
            inv_spacing: g.inv_spacing,
            offset: g.offset,
            unit: g.unit,
            opaque: opaque_stretch(&r.table),
            mip_dim: r.mip_dim(),
            value_range: matches!(
                g.scalar_type,
                ScalarType::U8 | ScalarType::I8 | ScalarType::U16 | ScalarType::I16
            )
            .then(|| {
                let (lo, hi) = g.value_range;
                (lo as f32, hi as f32)
            }),
            wide: avx2(),
            channels: None,
            part: None,
            part_box: (Vec3::ZERO, Vec3::ZERO),
        }
    }

    /// One ray: world origin `o`, unit direction `d`, sample offset in its segment.
    #[inline(always)]
    fn trace(&self, o: Vec3, d: Vec3, offset: f32, stats: &mut Stats) -> [f32; 4] {
        // The box, cropped and cut by the clip planes (`Clip::ray`).
        let Some((t0, t1, cut)) = self.r.clip.ray_cut(o, d) else {
            return self.r.background_pixel();
        };
        stats.rays += 1;
        let mut st = RayState::new(self.r);
        if self.r.cap {
            st.cut = cut;
        }
        self.span_any(o, d, t0, t1, offset, &mut st, stats);
        self.finish(&st)
    }

    /// One ray of a part of a sort-last frame (`part`): what it gathered
    /// from the part's samples, unfinished (`part::Partial` says what each
    /// mode's four numbers are), and for iso the hit's distance.
    #[inline(always)]
    fn trace_part(&self, o: Vec3, d: Vec3, offset: f32, stats: &mut Stats) -> ([f32; 4], f32) {
        let none = part::no_samples(self.r.mode);
        let Some((t0, t1, cut)) = self.r.clip.ray_cut(o, d) else {
            return (none, f32::INFINITY);
        };
        let Some((_, part_end)) =
            voxray_core::math::ray_box(o, d, self.part_box.0, self.part_box.1)
        else {
            // The ray meets the box (another part says so) but not this part.
            return (none, f32::INFINITY);
        };
        stats.rays += 1;
        let mut st = RayState::new(self.r);
        st.part_end = part_end;
        if self.r.cap {
            st.cut = cut;
        }
        self.span_any(o, d, t0, t1, offset, &mut st, stats);
        match self.r.mode {
            Mode::Xray => ([st.sum, 0.0, 0.0, 1.0], f32::INFINITY),
            Mode::Mip | Mode::Minip => ([st.best, 0.0, 0.0, 1.0], f32::INFINITY),
            Mode::Composite => (
                [st.rgb[0], st.rgb[1], st.rgb[2], 1.0 - st.trans],
                f32::INFINITY,
            ),
            Mode::Iso => match st.hit {
                Some(h) => (h, st.depth),
                None => ([0.0; 4], f32::INFINITY),
            },
        }
    }

    /// `span`, compiled for AVX2 where the CPU has it (`wide`): the whole
    /// march then uses its instructions and the samplers' eight-wide paths
    /// are inlined into it. The same operations either way, so the same bits.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn span_any(
        &self,
        o: Vec3,
        d: Vec3,
        t0: f32,
        t1: f32,
        offset: f32,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.wide {
            // SAFETY: `wide` comes from `avx2()`, which detects the feature.
            return unsafe { self.span_avx2(o, d, t0, t1, offset, st, stats) };
        }
        self.span(o, d, t0, t1, offset, st, stats)
    }

    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2")]
    unsafe fn span_avx2(
        &self,
        o: Vec3,
        d: Vec3,
        t0: f32,
        t1: f32,
        offset: f32,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        self.span(o, d, t0, t1, offset, st, stats)
    }

    /// The samples of the ray's stretch `[t0, t1]` (segments of this
    /// context's step from `t0`, as a ray from entry to exit has), added to
    /// what the ray gathered before (`st`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn span(
        &self,
        o: Vec3,
        d: Vec3,
        t0: f32,
        t1: f32,
        offset: f32,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        let seg = RaySegments::new(t0, t1, self.r.step * self.unit, offset, self.r.max_samples);
        stats.samples += seg.count as u64;
        let mut ray = IndexRay::new(
            (o - self.offset).mul_elem(self.inv_spacing),
            d.mul_elem(self.inv_spacing),
            &seg,
        );
        ray.part_end = st.part_end;
        match self.r.mode {
            Mode::Xray => self.xray(&seg, &ray, st, stats),
            Mode::Mip | Mode::Minip if self.channels.is_some() => {
                self.extremum_channels(&seg, &ray, st, stats)
            }
            Mode::Mip | Mode::Minip => self.extremum(&seg, &ray, st, stats),
            Mode::Composite if self.channels.is_some() => {
                self.composite_channels(&seg, &ray, d, st, stats)
            }
            Mode::Composite => self.composite(&seg, &ray, d, st, stats),
            Mode::Iso => self.iso(&seg, &ray, d, st, stats),
        }
    }

    /// The pixel of a ray that gathered `st`.
    fn finish(&self, st: &RayState) -> [f32; 4] {
        let r = self.r;
        match r.mode {
            Mode::Xray => [st.sum, 0.0, 0.0, 1.0],
            Mode::Mip | Mode::Minip if !r.channels.is_empty() => {
                channels::extremum_pixel(&r.channels, &st.best4)
            }
            Mode::Mip | Mode::Minip => {
                // No sample in the clip range: the ray shows the bottom of the window.
                let (wlo, whi) = r.window.unwrap_or((0.0, 1.0));
                let t = if st.best.is_finite() {
                    window_unit(st.best, wlo, whi)
                } else {
                    0.0
                };
                r.value_color(t)
            }
            Mode::Composite => {
                let (bg, t) = (r.background, st.trans);
                [
                    (st.rgb[0] + t * bg[0]).clamp(0.0, 1.0),
                    (st.rgb[1] + t * bg[1]).clamp(0.0, 1.0),
                    (st.rgb[2] + t * bg[2]).clamp(0.0, 1.0),
                    1.0 - t,
                ]
            }
            Mode::Iso => st.hit.unwrap_or_else(|| r.background_pixel()),
        }
    }

    /// Walks the samples of a ray through `op`, block by block along the
    /// ray (DDA). A sample belongs to the block whose stretch of the ray holds
    /// its distance. Neighbouring blocks with the same verdict are merged into
    /// one stretch; a stretch that `op` finds skippable is jumped over whole,
    /// the samples of the others are taken in a tight loop. Exact thanks to
    /// the blocks' one-voxel apron. Returns the samples taken.
    #[inline(always)]
    fn march<O: RayOp>(&self, seg: &RaySegments, ray: &IndexRay, skip: bool, op: &mut O) -> u64 {
        let n = seg.count;
        if !skip && self.part.is_none() {
            return self.run(seg, ray, 0, n, op).1;
        }
        if O::MASKED && !self.radii.is_empty() && self.part.is_none() {
            return self.march_radius(seg, ray, op);
        }
        let t_last = seg.t(n - 1);
        let mut evaluated = 0u64;
        let mut dda = Dda::new(self.blocks, ray.o, ray.d, seg.t_entry);
        let mut skipping = self.passes(op, skip, dda.index());
        let mut k = 0;
        loop {
            // Extend the stretch while the next block has the same verdict
            // (and the stretch has not passed the last sample).
            let mut last_block = dda.index();
            let mut foreign = self.foreign(last_block);
            let mut t_out = dda.exit();
            let mut inside = dda.advance();
            // An op whose verdicts change as it takes samples (mip, iso) is
            // asked again after each block it takes.
            while inside
                && t_out <= t_last
                && t_out <= ray.part_end
                && (skipping || O::STATIC)
                && self.passes(op, skip, dda.index()) == skipping
            {
                last_block = dda.index();
                foreign |= self.foreign(last_block);
                t_out = dda.exit();
                inside = dda.advance();
            }
            if skipping && t_out > ray.part_end {
                // Past this part's box (a block beyond its own): every later
                // sample is another part's.
                return evaluated;
            }
            // Samples before the stretch's end: the full segments by the index
            // formula, the last one by its own distance.
            let mut end = seg.first_at_or_after(t_out).min(n - 1);
            if end == n - 1 && t_last < t_out {
                end = n;
            }
            if end > k {
                if skipping {
                    op.skipped(seg, end - 1);
                    if foreign {
                        op.foreign(seg, end - 1);
                    }
                    k = end;
                } else {
                    let (next, taken) = self.run(seg, ray, k, end, op);
                    evaluated += taken;
                    if next < end {
                        return evaluated; // the ray ended (early termination, a hit)
                    }
                    k = next;
                }
            }
            if k >= n {
                return evaluated;
            }
            if !inside {
                // Rounding at the far face: take what is left without skipping
                // (in a part, where the last block is its own).
                if self.foreign(last_block) {
                    return evaluated;
                }
                return evaluated + self.run(seg, ray, k, n, op).1;
            }
            skipping = if O::STATIC {
                !skipping
            } else {
                self.passes(op, skip, dda.index())
            };
        }
    }

    /// `march` for an op whose verdicts are the context's `transparent`
    /// blocks (no parts): the DDA's walk, except that from a block whose
    /// verdict radius is at least `JUMP_RADIUS` it jumps to where the ray
    /// leaves the box of blocks within radius − 1 (all of that verdict) and
    /// starts the DDA again there, where it would step through each block.
    /// Skipping only passes over transparent samples, so the image is the
    /// DDA's bit for bit.
    #[inline(always)]
    fn march_radius<O: RayOp>(&self, seg: &RaySegments, ray: &IndexRay, op: &mut O) -> u64 {
        let n = seg.count;
        let t_last = seg.t(n - 1);
        let walk = BoxWalk::new(ray, self.blocks.count);
        let mut evaluated = 0u64;
        let mut dda = Dda::new(self.blocks, ray.o, ray.d, seg.t_entry);
        let mut k = 0;
        loop {
            let skipping = self.transparent[dda.index()];
            // Extend the stretch while the next block (box) has the same verdict.
            let (mut t_out, mut inside);
            loop {
                let r = self.radii[dda.index()];
                if r >= JUMP_RADIUS {
                    t_out = walk.exit(dda.coords(), r);
                    if t_out > t_last {
                        // The box holds every sample left.
                        inside = true;
                        break;
                    }
                    dda = Dda::new(self.blocks, ray.o, ray.d, t_out);
                    inside = true;
                } else {
                    t_out = dda.exit();
                    inside = dda.advance();
                }
                if !(inside && t_out <= t_last && self.transparent[dda.index()] == skipping) {
                    break;
                }
            }
            // Samples before the stretch's end: the full segments by the index
            // formula, the last one by its own distance.
            let mut end = seg.first_at_or_after(t_out).min(n - 1);
            if end == n - 1 && t_last < t_out {
                end = n;
            }
            if end > k {
                if skipping {
                    op.skipped(seg, end - 1);
                    k = end;
                } else {
                    let (next, taken) = self.run(seg, ray, k, end, op);
                    evaluated += taken;
                    if next < end {
                        return evaluated; // the ray ended (early termination)
                    }
                    k = next;
                }
            }
            if k >= n {
                return evaluated;
            }
            if !inside {
                // Rounding at the far face: take what is left without skipping.
                return evaluated + self.run(seg, ray, k, n, op).1;
            }
        }
    }

    /// Whether `march` jumps over block `b`: `op` finds it skippable
    /// (skipping on), or it is another part's.
    #[inline(always)]
    fn passes<O: RayOp>(&self, op: &O, skip: bool, b: usize) -> bool {
        match self.part {
            Some(owned) => !owned[b] || (skip && op.skippable(b)),
            None => op.skippable(b),
        }
    }

    /// Whether block `b` belongs to another part of a sort-last frame.
    #[inline(always)]
    fn foreign(&self, b: usize) -> bool {
        self.part.is_some_and(|owned| !owned[b])
    }

    /// Whether a MIP (MinIP) ray should walk from its exit point back to its
    /// entry: the extremum does not depend on the order of the samples, and
    /// starting where the larger (smaller) values are lets the blocks that
    /// cannot beat the best so far be skipped sooner.
    #[inline(always)]
    fn far_end_first(&self, seg: &RaySegments, ray: &IndexRay, max_mode: bool) -> bool {
        let (_, near) = self.blocks.locate(ray.at(seg.t_entry));
        let (_, far) = self.blocks.locate(ray.at(seg.t_exit()));
        if max_mode {
            self.blocks.max[far] > self.blocks.max[near]
        } else {
            self.blocks.min[far] < self.blocks.min[near]
        }
    }

    /// `march` from the exit point back to the entry point, for an op whose
    /// result does not depend on the order of its samples (MIP, MinIP). Each
    /// stretch's samples are taken in increasing order; the stretches come in
    /// decreasing order. The same samples as `march`.
    fn march_back<O: RayOp>(&self, seg: &RaySegments, ray: &IndexRay, op: &mut O) -> u64 {
        let n = seg.count;
        let t_last = seg.t(n - 1);
        let t_exit = seg.t_exit();
        let mut evaluated = 0u64;
        // Distances along the reversed ray: u = t_exit - t.
        let mut dda = Dda::new(self.blocks, ray.at(t_exit), -ray.d, 0.0);
        let mut skipping = op.skippable(dda.index());
        // Samples k_end.. are done.
        let mut k_end = n;
        loop {
            let mut u_out = dda.exit();
            let mut inside = dda.advance();
            while inside && skipping && op.skippable(dda.index()) {
                u_out = dda.exit();
                inside = dda.advance();
            }
            // The stretch holds the samples at distances beyond t_exit - u_out.
            let t_in = t_exit - u_out;
            let mut begin = seg.first_at_or_after(t_in).min(n - 1);
            if begin == n - 1 && t_last < t_in {
                begin = n;
            }
            if begin < k_end {
                if !skipping {
                    evaluated += self.run(seg, ray, begin, k_end, op).1;
                }
                k_end = begin;
            }
            if k_end == 0 {
                return evaluated;
            }
            if !inside {
                // Rounding at the entry face: take what is left without skipping.
                return evaluated + self.run(seg, ray, 0, k_end, op).1;
            }
            skipping = op.skippable(dda.index());
        }
    }

    /// Takes samples `k..end` through `op`; returns where it stopped (`end`
    /// unless `op` ended the ray) and how many it took.
    #[inline(always)]
    fn run<O: RayOp>(
        &self,
        seg: &RaySegments,
        ray: &IndexRay,
        mut k: u32,
        end: u32,
        op: &mut O,
    ) -> (u32, u64) {
        let start = k;
        let full_end = end.min(seg.count - 1);
        if O::BATCH {
            // Eight samples at a time where the sampler has a wide path: the
            // same values, so the op sees what it would one at a time (those
            // past a sample that ends the ray are computed and dropped).
            while k + 8 <= full_end {
                let Some(values) = self.sampler.sample8(ray.base, ray.dp, k) else {
                    break;
                };
                if let Some(kk) = op.visit8(k, ray, values, 8) {
                    return (kk, (kk - start + 1) as u64);
                }
                k += 8;
            }
            // The run's last four to seven full segments: eight samples, of which
            // those past the run are dropped (a skipped block or the last
            // segment follows). Their points lie on the ray, clamped to the grid.
            if k + 4 <= full_end {
                if let Some(values) = self.sampler.sample8(ray.base, ray.dp, k) {
                    let n = full_end - k;
                    if let Some(kk) = op.visit8(k, ray, values, n) {
                        return (kk, (kk - start + 1) as u64);
                    }
                    k = full_end;
                }
            }
        }
        while k < full_end {
            // Each point from its index, not by adding steps: the samples then
            // do not depend on where a run starts, so skipping cannot move them.
            if !op.visit(k, Point::along(ray.base, ray.dp, k as f32)) {
                return (k, (k - start + 1) as u64);
            }
            k += 1;
        }
        if k < end {
            // The last, shorter segment.
            if !op.visit(k, ray.last) {
                return (k, (k - start + 1) as u64);
            }
            k += 1;
        }
        (k, (k - start) as u64)
    }

    #[inline(always)]
    fn xray(&self, seg: &RaySegments, ray: &IndexRay, st: &mut RayState, stats: &mut Stats) {
        let mut op = XrayOp {
            ctx: self,
            full: 0.0,
            last: 0.0,
            count: seg.count,
        };
        stats.evaluated += self.march(seg, ray, self.r.empty_space_skipping, &mut op);
        // Riemann sum in data units × voxel units: full segments weigh one
        // step, the last its own length.
        st.sum += op.full * self.r.step + op.last * (seg.last / self.unit);
    }

    #[inline(always)]
    fn extremum(&self, seg: &RaySegments, ray: &IndexRay, st: &mut RayState, stats: &mut Stats) {
        let max_mode = self.r.mode == Mode::Mip;
        let (lo, hi) = self.r.clip_range;
        let best = st.best;
        let (wlo, whi) = self.r.window.unwrap_or((0.0, 1.0));
        let mut op = ExtremumOp {
            ctx: self,
            max_mode,
            dim: if max_mode {
                self.mip_dim
            } else {
                f32::NEG_INFINITY
            },
            wlo,
            whi,
            lo,
            hi,
            best,
        };
        let skip = self.r.empty_space_skipping;
        // A part walks forward only: both walks put a sample at a block
        // border in the same block only up to rounding, and each part must
        // see the same borders.
        stats.evaluated += if skip && self.part.is_none() && self.far_end_first(seg, ray, max_mode)
        {
            self.march_back(seg, ray, &mut op)
        } else {
            self.march(seg, ray, skip, &mut op)
        };
        st.best = op.best;
    }

    #[inline(always)]
    fn composite(
        &self,
        seg: &RaySegments,
        ray: &IndexRay,
        d: Vec3,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        let r = self.r;
        let (lo, hi) = r.window.unwrap_or((0.0, 1.0));
        let check_window = !self
            .value_range
            .is_some_and(|(vmin, vmax)| lo <= vmin && hi >= vmax);
        let mut op = CompositeOp {
            ctx: self,
            map: WindowMap::new(lo, hi),
            seg,
            d,
            rgb: st.rgb,
            trans: st.trans,
            keep: 1.0 - r.early_termination,
            check_window,
            // The cap: the first samples, within CAP_DEPTH of the cut, are
            // lit with its normal. Only at the ray's entry (its first stretch).
            cap: match st.cut.take() {
                Some(n) => (n, seg.samples_within(CAP_DEPTH * self.unit)),
                None => (Vec3::ZERO, 0),
            },
        };
        let skip = r.empty_space_skipping && !self.transparent.is_empty();
        if let Some(table) = &r.preintegrated {
            let mut op = PreintOp {
                opaque: table.opaque_stretch(),
                table,
                ray,
                prev: st.prev_coord,
                prev_terms: st.prev_terms,
                base: op,
            };
            stats.evaluated += self.march(seg, ray, skip, &mut op);
            st.rgb = op.base.rgb;
            st.trans = op.base.trans;
            st.prev_coord = op.prev;
            st.prev_terms = op.prev_terms;
            return;
        }
        stats.evaluated += self.march(seg, ray, skip, &mut op);
        st.rgb = op.rgb;
        st.trans = op.trans;
    }

    /// Composite of several channels (`channels::ChannelsCompositeOp`).
    fn composite_channels(
        &self,
        seg: &RaySegments,
        ray: &IndexRay,
        d: Vec3,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        let Some(grid) = self.channels else { return };
        let mut op = channels::ChannelsCompositeOp {
            ctx: self,
            grid,
            seg,
            d,
            rgb: st.rgb,
            trans: st.trans,
            keep: 1.0 - self.r.early_termination,
            cap: match st.cut.take() {
                Some(n) => (n, seg.samples_within(CAP_DEPTH * self.unit)),
                None => (Vec3::ZERO, 0),
            },
        };
        let skip = self.r.empty_space_skipping && !self.transparent.is_empty();
        stats.evaluated += self.march(seg, ray, skip, &mut op);
        st.rgb = op.rgb;
        st.trans = op.trans;
    }

    /// MIP or MinIP of several channels (`channels::ChannelsExtremumOp`).
    fn extremum_channels(
        &self,
        seg: &RaySegments,
        ray: &IndexRay,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        let Some(grid) = self.channels else { return };
        let mut op = channels::ChannelsExtremumOp {
            grid,
            channels: &self.r.channels,
            max_mode: self.r.mode == Mode::Mip,
            best: st.best4,
        };
        stats.evaluated += self.march(seg, ray, false, &mut op);
        st.best4 = op.best;
    }

    #[inline(always)]
    fn iso(
        &self,
        seg: &RaySegments,
        ray: &IndexRay,
        d: Vec3,
        st: &mut RayState,
        stats: &mut Stats,
    ) {
        // The cap: a ray that enters the object through the cut hits the
        // cut face, lit with its normal. In a sort-last frame only the part
        // whose block holds the entry point can tell (the others walk on:
        // its hit is nearer than any of theirs).
        let cut = st
            .cut
            .take()
            .filter(|_| !self.foreign(self.blocks.locate(ray.at(seg.t_entry)).1));
        if let Some(n) = cut {
            let entry = ray.at(seg.t_entry);
            if self.sampler.sample(entry) >= self.r.iso_value {
                let c = self.r.phong.shade(self.r.iso_color, n, d);
                st.hit = Some([
                    c[0].clamp(0.0, 1.0),
                    c[1].clamp(0.0, 1.0),
                    c[2].clamp(0.0, 1.0),
                    1.0,
                ]);
                st.depth = seg.t_entry;
                return;
            }
        }
        let mut op = IsoOp {
            ctx: self,
            seg,
            ray,
            d,
            prev: st.prev,
            hit: None,
            depth: f32::INFINITY,
        };
        stats.evaluated += self.march(seg, ray, self.r.empty_space_skipping, &mut op);
        st.prev = op.prev;
        st.hit = op.hit;
        st.depth = op.depth;
    }
}

/// Whether the CPU has AVX2 (the ray loop's wide build, `RayContext::span_any`).
fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `table_lookup` for a coordinate already in [0, 255], with one vector
/// interpolation for the four channels: the same bits.
#[inline(always)]
fn lookup(table: &[[f32; 4]; 256], x: f32) -> [f32; 4] {
    debug_assert!((0.0..=255.0).contains(&x));
    #[cfg(target_arch = "x86_64")]
    // SAFETY: x is clamped to [0, 255] first, so the conversion is defined, i ≤ 254 and i + 1 ≤ 255.
    unsafe {
        use std::arch::x86_64::*;
        // Clamped again (NaN → 0) so no input can make the conversion undefined.
        let x = if x > 0.0 { x } else { 0.0 };
        let x = if x < 255.0 { x } else { 255.0 };
        let i = x.to_int_unchecked::<i32>().min(254);
        let f = _mm_set1_ps(x - i as f32);
        let p = table.as_ptr().add(i as usize) as *const f32;
        let (a, b) = (_mm_loadu_ps(p), _mm_loadu_ps(p.add(4)));
        let mut out = [0.0f32; 4];
        _mm_storeu_ps(
            out.as_mut_ptr(),
            _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), f)),
        );
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    voxray_core::math::table_lookup(table, x)
}

/// Where a linearly interpolated table can have opacity: strictly between
/// the entry before the first opaque one and the entry after the last.
fn opaque_stretch(table: &[[f32; 4]; 256]) -> (f32, f32) {
    match (
        table.iter().position(|e| e[3] > 0.0),
        table.iter().rposition(|e| e[3] > 0.0),
    ) {
        (Some(first), Some(last)) => (first as f32 - 1.0, last as f32 + 1.0),
        _ => (f32::INFINITY, f32::NEG_INFINITY),
    }
}

/// What a ray has gathered, carried from one band's stretch of it to the
/// next (`render_banded`); a ray of one stretch starts from `new`.
struct RayState {
    /// X-ray: the line integral so far (−0.0, so that adding the first
    /// stretch's sum gives its bits exactly).
    sum: f32,
    /// MIP, MinIP: the extremum so far (∓∞: none yet).
    best: f32,
    /// Composite: colour (premultiplied) and transmittance (1 − opacity).
    rgb: [f32; 3],
    trans: f32,
    /// Pre-integrated composite: the previous sample's table coordinate
    /// and (shaded) Phong terms.
    prev_coord: Option<f32>,
    prev_terms: Option<(f32, f32)>,
    /// Iso: the previous sample's distance and side, and the hit.
    prev: Option<(f32, bool)>,
    hit: Option<[f32; 4]>,
    /// Iso: the hit's distance along the ray (+∞ without one).
    depth: f32,
    /// Capped (`Resolved::cap`): the outward normal of the cut the ray
    /// entered through, if it did.
    cut: Option<Vec3>,
    /// MIP, MinIP of several channels: each one's extremum so far.
    best4: [f32; 4],
    /// A part of a sort-last frame: where the ray leaves the part's box
    /// (`RayContext::part_box`; +∞ otherwise).
    part_end: f32,
}

impl RayState {
    fn new(r: &Resolved) -> Self {
        RayState {
            sum: -0.0,
            best: if r.mode == Mode::Mip {
                f32::NEG_INFINITY
            } else {
                f32::INFINITY
            },
            rgb: [0.0; 3],
            trans: 1.0,
            prev_coord: None,
            prev_terms: None,
            prev: None,
            hit: None,
            depth: f32::INFINITY,
            cut: None,
            best4: channels::no_extremum(r.mode),
            part_end: f32::INFINITY,
        }
    }

    /// Whether no later sample can change the pixel.
    fn ended(&self, r: &Resolved) -> bool {
        match r.mode {
            Mode::Composite => self.trans <= 1.0 - r.early_termination,
            Mode::Iso => self.hit.is_some(),
            _ => false,
        }
    }
}

/// A ray in voxel-index space, parametrised by world distance, with the
/// points of its samples: sample k of a full segment sits at `base + dp·k`,
/// the last sample at `last`. Every walk over the samples uses these points.
struct IndexRay {
    o: Vec3,
    d: Vec3,
    base: Point,
    dp: Point,
    last: Point,
    /// `RayState::part_end`.
    part_end: f32,
}

impl IndexRay {
    fn new(o: Vec3, d: Vec3, seg: &RaySegments) -> Self {
        IndexRay {
            o,
            d,
            base: Point::new(o + d * (seg.t_entry + seg.offset * seg.dt)),
            dp: Point::new(d * seg.dt),
            last: Point::new(o + d * seg.t(seg.count - 1)),
            part_end: f32::INFINITY,
        }
    }
    #[inline(always)]
    fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// The smallest verdict radius from which `RayContext::march_radius` jumps
/// over its box of blocks instead of stepping through them: a jump costs
/// about what a few DDA steps do (2, 3 and 4 measured; 3 was fastest on the
/// bench scene and the foot CT). At least 2, so that a jump always moves on
/// past a whole block.
const JUMP_RADIUS: u8 = 3;

/// How far a radius box is shrunk against rounding, in voxels.
const RADIUS_MARGIN: f32 = 0.01;
const BLOCK_I: i32 = voxray_core::blocks::BLOCK as i32;

/// What `BoxWalk::exit` needs of a ray, per axis: its origin (index
/// space), 1 / its direction (0 where it does not move along the axis: the
/// box is then open that way), whether it moves up the axis, and the
/// blocks along it.
struct BoxWalk {
    o: [f32; 3],
    inv: [f32; 3],
    ahead: [bool; 3],
    top: [i32; 3],
}

impl BoxWalk {
    fn new(ray: &IndexRay, count: [usize; 3]) -> Self {
        let d = ray.d;
        BoxWalk {
            o: [ray.o.x, ray.o.y, ray.o.z],
            inv: [0, 1, 2].map(|a| if d.get(a) != 0.0 { 1.0 / d.get(a) } else { 0.0 }),
            ahead: [0, 1, 2].map(|a| d.get(a) >= 0.0),
            // A ray that does not move along an axis never reaches its face.
            top: [0, 1, 2].map(|a| if d.get(a) != 0.0 { count[a] as i32 } else { i32::MIN }),
        }
    }

    /// The distance at which the ray leaves the box of blocks within
    /// `radius` − 1 of block `b` (shrunk by `RADIUS_MARGIN`, open at the
    /// grid's faces, where a sample past a face reads the edge's block):
    /// infinite where it never does.
    #[inline(always)]
    fn exit(&self, b: [i32; 3], radius: u8) -> f32 {
        let r = radius as i32;
        let mut t = f32::INFINITY;
        for a in 0..3 {
            let (face, open) = if self.ahead[a] {
                let hi = b[a] + r;
                ((hi * BLOCK_I) as f32 - RADIUS_MARGIN, hi >= self.top[a])
            } else {
                let lo = b[a] - (r - 1);
                ((lo * BLOCK_I) as f32 + RADIUS_MARGIN, lo <= 0)
            };
            let ta = (face - self.o[a]) * self.inv[a];
            t = if open { t } else { t.min(ta) };
        }
        t
    }
}

/// What a mode does with the samples of one ray; `RayContext::march` drives it.
trait RayOp {
    /// Whether `skippable` depends only on the block, not on the samples taken.
    const STATIC: bool;
    /// Whether `skippable(b)` is the context's `transparent[b]`, so that its
    /// radii (`march_radius`) hold for it.
    const MASKED: bool = false;
    /// Nothing in block `b` can change this ray's result from here on.
    fn skippable(&self, b: usize) -> bool;
    /// Takes sample `k` at index-space point `p`; false ends the ray.
    fn visit(&mut self, k: u32, p: Point) -> bool;
    /// Whether `visit` is `visit_sampled` of the sample at `p`, so that
    /// samples can be taken eight at a time (`Sampler::sample8`).
    const BATCH: bool = false;
    /// `visit` with the sample at `p` already taken (`v`).
    #[inline(always)]
    fn visit_sampled(&mut self, k: u32, p: Point, _v: f32) -> bool {
        self.visit(k, p)
    }
    /// Samples `k..k + n` (n ≤ 8) of `ray`, whose values are the first
    /// `n` of `values`, in order; Some(the sample that ended the ray).
    #[inline(always)]
    fn visit8(&mut self, k: u32, ray: &IndexRay, values: [f32; 8], n: u32) -> Option<u32> {
        visit_each(self, k, ray, values, n)
    }
    /// Samples up to `last` were jumped over.
    #[inline(always)]
    fn skipped(&mut self, _seg: &RaySegments, _last: u32) {}
    /// The stretch just skipped (samples up to `last`) held another part's
    /// blocks (a sort-last frame): what the op carries from the samples
    /// before it is not this part's to use.
    #[inline(always)]
    fn foreign(&mut self, _seg: &RaySegments, _last: u32) {}
}

/// `RayOp::visit8` one sample at a time: `visit_sampled` of each, in order.
#[inline(always)]
fn visit_each<O: RayOp + ?Sized>(
    op: &mut O,
    k: u32,
    ray: &IndexRay,
    values: [f32; 8],
    n: u32,
) -> Option<u32> {
    for (i, v) in values.into_iter().take(n as usize).enumerate() {
        let kk = k + i as u32;
        if !op.visit_sampled(kk, Point::along(ray.base, ray.dp, kk as f32), v) {
            return Some(kk);
        }
    }
    None
}

struct XrayOp<'c, 'a, S> {
    ctx: &'c RayContext<'a, S>,
    /// Sum of the samples of the full segments, and the last sample.
    full: f32,
    last: f32,
    count: u32,
}

impl<S: Sampler> RayOp for XrayOp<'_, '_, S> {
    const STATIC: bool = true;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        self.ctx.blocks.zero[b]
    }
    #[inline(always)]
    fn visit(&mut self, k: u32, p: Point) -> bool {
        self.visit_sampled(k, p, self.ctx.sampler.sample_at(p))
    }
    const BATCH: bool = true;
    #[inline(always)]
    fn visit_sampled(&mut self, k: u32, _p: Point, v: f32) -> bool {
        if k + 1 < self.count {
            self.full += v;
        } else {
            self.last = v;
        }
        true
    }
}

struct ExtremumOp<'c, 'a, S> {
    ctx: &'c RayContext<'a, S>,
    max_mode: bool,
    /// MIP: a block whose largest value maps at or below this table
    /// coordinate cannot change the pixel (see `extremum`); −∞ for MinIP.
    dim: f32,
    /// The window the extremum is shown through.
    wlo: f32,
    whi: f32,
    /// The clip range: only samples in it take part.
    lo: f32,
    hi: f32,
    best: f32,
}

impl<S: Sampler> RayOp for ExtremumOp<'_, '_, S> {
    const STATIC: bool = false;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        let blocks = self.ctx.blocks;
        let (bmin, bmax) = (blocks.min[b].max(self.lo), blocks.max[b].min(self.hi));
        // Nothing in the block takes part, or nothing in it can beat the best
        // so far, or (MIP) everything in it shows as the colour of no sample.
        bmin > bmax
            || (self.max_mode
                && (bmax <= self.best || window_unit(bmax, self.wlo, self.whi) * 255.0 <= self.dim))
            || (!self.max_mode && bmin >= self.best)
    }
    #[inline(always)]
    fn visit(&mut self, k: u32, p: Point) -> bool {
        self.visit_sampled(k, p, self.ctx.sampler.sample_at(p))
    }
    const BATCH: bool = true;
    #[inline(always)]
    fn visit_sampled(&mut self, _k: u32, _p: Point, v: f32) -> bool {
        if v >= self.lo
            && v <= self.hi
            && (if self.max_mode {
                v > self.best
            } else {
                v < self.best
            })
        {
            self.best = v;
        }
        true
    }
}

struct CompositeOp<'c, 'a, S> {
    ctx: &'c RayContext<'a, S>,
    map: WindowMap,
    seg: &'c RaySegments,
    /// World ray direction, for shading.
    d: Vec3,
    /// Accumulated colour (premultiplied) and transmittance, front to back:
    /// one multiply a sample carries the ray on (`take`), so the chain from
    /// one sample to the next is short.
    rgb: [f32; 3],
    trans: f32,
    /// The ray ends when the transmittance falls to this (1 − early termination).
    keep: f32,
    /// False when the window holds every value the volume has: no sample can fall outside it.
    check_window: bool,
    /// Samples `k < cap.1` are lit with the normal `cap.0` (the cap) rather than the gradient.
    cap: (Vec3, u32),
}

impl<S: Sampler> RayOp for CompositeOp<'_, '_, S> {
    const STATIC: bool = true;
    const MASKED: bool = true;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        self.ctx.transparent[b]
    }
    #[inline(always)]
    fn visit(&mut self, k: u32, p: Point) -> bool {
        self.visit_sampled(k, p, self.ctx.sampler.sample_at(p))
    }
    const BATCH: bool = true;
    #[inline(always)]
    fn visit_sampled(&mut self, k: u32, p: Point, v: f32) -> bool {
        let ctx = self.ctx;
        self.take(k, v, || ctx.sampler.gradient(p.vec3(), ctx.inv_spacing))
    }
    /// `take` of eight samples, with the same bits: `visit8_avx2` where the
    /// CPU has AVX2 (the only CPUs whose samplers take eight at a time),
    /// else one at a time.
    #[inline(always)]
    fn visit8(&mut self, k: u32, ray: &IndexRay, values: [f32; 8], n: u32) -> Option<u32> {
        #[cfg(target_arch = "x86_64")]
        if self.ctx.wide && k >= self.cap.1 {
            // SAFETY: `wide` is set only where the CPU has AVX2.
            return unsafe { self.visit8_avx2(k, ray, values, n) };
        }
        visit_each(self, k, ray, values, n)
    }
}

impl<S: Sampler> CompositeOp<'_, '_, S> {
    /// `visit8` where the CPU has AVX2: the window, table coordinates and
    /// opaque stretch of all eight at once (`coords8`), then without a
    /// branch on each sample: every lane's table entry is looked up (a lane outside the window or
    /// the opaque stretch reads a valid entry, its coordinate is clamped)
    /// and every lane composited, those that `take` passes over with an
    /// opacity of exactly 0, which leaves the colour and the transmittance
    /// with their bits (trans · 0 = +0, rgb + 0 = rgb, trans · 1 = trans).
    /// The accumulators are locals, so they stay in registers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn visit8_avx2(
        &mut self,
        k: u32,
        ray: &IndexRay,
        values: [f32; 8],
        n: u32,
    ) -> Option<u32> {
        use std::arch::x86_64::*;
        let ctx = self.ctx;
        let r = ctx.r;
        let (x, mut live) = if self.map.scale > 0.0 {
            coords8_avx2(&self.map, values, ctx.opaque, self.check_window)
        } else {
            coords8(&self.map, values, ctx.opaque, self.check_window)
        };
        live &= (1u32 << n) - 1;
        if live == 0 {
            return None;
        }
        // `lookup`'s index and fraction, eight at once (x is in [0, 255]).
        let xv = _mm256_loadu_ps(x.as_ptr());
        let iv = _mm256_min_epi32(_mm256_cvttps_epi32(xv), _mm256_set1_epi32(254));
        let fv = _mm256_sub_ps(xv, _mm256_cvtepi32_ps(iv));
        let (mut idx, mut frac) = ([0i32; 8], [0.0f32; 8]);
        _mm256_storeu_si256(idx.as_mut_ptr() as *mut __m256i, iv);
        _mm256_storeu_ps(frac.as_mut_ptr(), fv);
        let table = r.table.as_ptr() as *const f32;
        let mut e = [_mm_setzero_ps(); 8];
        let mut a = [0.0f32; 8];
        for i in 0..8 {
            // SAFETY: idx[i] ≤ 254, so entries idx[i] and idx[i] + 1 are in the table.
            let p = table.add(idx[i] as usize * 4);
            let (lo, hi) = (_mm_loadu_ps(p), _mm_loadu_ps(p.add(4)));
            e[i] = _mm_add_ps(lo, _mm_mul_ps(_mm_sub_ps(hi, lo), _mm_set1_ps(frac[i])));
            let alpha = _mm_cvtss_f32(_mm_shuffle_ps::<0xff>(e[i], e[i]));
            // As `take`: an opacity at or below 0 passes the sample over.
            if alpha <= 0.0 {
                live &= !(1 << i);
            }
            a[i] = if live & (1 << i) != 0 { alpha } else { 0.0 };
        }
        if live == 0 {
            return None;
        }
        if r.shade {
            // The eight entries' colours as red, green and blue lanes, and
            // the shaded ones back (opacity lane 0), by shuffles.
            let [cr, cg, cb] = {
                let t: [__m256; 4] = std::array::from_fn(|i| _mm256_set_m128(e[i + 4], e[i]));
                let (u0, u1) = (
                    _mm256_unpacklo_ps(t[0], t[1]),
                    _mm256_unpackhi_ps(t[0], t[1]),
                );
                let (u2, u3) = (
                    _mm256_unpacklo_ps(t[2], t[3]),
                    _mm256_unpackhi_ps(t[2], t[3]),
                );
                [
                    _mm256_shuffle_ps::<0x44>(u0, u2),
                    _mm256_shuffle_ps::<0xEE>(u0, u2),
                    _mm256_shuffle_ps::<0x44>(u1, u3),
                ]
            };
            let mut c = [[0.0f32; 8]; 3];
            for (lane, v) in c.iter_mut().zip([cr, cg, cb]) {
                _mm256_storeu_ps(lane.as_mut_ptr(), v);
            }
            let c = self.shade8(k, ray, live, &c);
            let [cr, cg, cb] = c.map(|lane| _mm256_loadu_ps(lane.as_ptr()));
            let z = _mm256_setzero_ps();
            let (u0, u1) = (_mm256_unpacklo_ps(cr, cg), _mm256_unpackhi_ps(cr, cg));
            let (u2, u3) = (_mm256_unpacklo_ps(cb, z), _mm256_unpackhi_ps(cb, z));
            let t = [
                _mm256_shuffle_ps::<0x44>(u0, u2),
                _mm256_shuffle_ps::<0xEE>(u0, u2),
                _mm256_shuffle_ps::<0x44>(u1, u3),
                _mm256_shuffle_ps::<0xEE>(u1, u3),
            ];
            for i in 0..4 {
                e[i] = _mm256_castps256_ps128(t[i]);
                e[i + 4] = _mm256_extractf128_ps::<1>(t[i]);
            }
        }
        let mut rgb = _mm_set_ps(0.0, self.rgb[2], self.rgb[1], self.rgb[0]);
        let mut trans = self.trans;
        let mut ended = None;
        for i in 0..8 {
            let w = trans * a[i];
            rgb = _mm_add_ps(rgb, _mm_mul_ps(_mm_set1_ps(w), e[i]));
            trans *= 1.0 - a[i];
            if live & (1 << i) != 0 && !(trans > self.keep) {
                ended = Some(k + i as u32);
                break;
            }
        }
        let mut out = [0.0f32; 4];
        _mm_storeu_ps(out.as_mut_ptr(), rgb);
        self.rgb = [out[0], out[1], out[2]];
        self.trans = trans;
        ended
    }

    /// The shaded colours of samples `k..k + 8` whose bits are set in
    /// `live` (the others are left as they are), as red, green and blue
    /// lanes: the eight gradients and the Phong terms in one go where the
    /// sampler and the shininess allow, else one at a time; the bits of
    /// `take`'s either way.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn shade8(&self, k: u32, ray: &IndexRay, live: u32, c: &[[f32; 8]; 3]) -> [[f32; 8]; 3] {
        let ctx = self.ctx;
        let phong = &ctx.r.phong;
        let g8 = ctx.sampler.gradient8(ray.base, ray.dp, k, ctx.inv_spacing);
        let mut out = *c;
        if let Some(g) = &g8 {
            if let Some(shaded) = phong.shade8(c, g, self.d) {
                for (o, s) in out.iter_mut().zip(&shaded) {
                    for i in 0..8 {
                        if live & (1 << i) != 0 {
                            o[i] = s[i];
                        }
                    }
                }
                return out;
            }
        }
        for i in 0..8 {
            if live & (1 << i) != 0 {
                let g = match &g8 {
                    Some(g) => Vec3::new(g[0][i], g[1][i], g[2][i]),
                    None => {
                        let p = Point::along(ray.base, ray.dp, (k + i as u32) as f32);
                        ctx.sampler.gradient(p.vec3(), ctx.inv_spacing)
                    }
                };
                let s = phong.shade([c[0][i], c[1][i], c[2][i]], g, self.d);
                for a in 0..3 {
                    out[a][i] = s[a];
                }
            }
        }
        out
    }
}

/// The table coordinates of eight samples and, as bits, which of them
/// `CompositeOp::take` would look up: in the window (when `check_window`)
/// and strictly inside the opaque stretch `opaque`: `WindowMap`'s
/// comparisons lane by lane (`coords8_avx2` runs them eight at once for a
/// window of positive width).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn coords8(
    map: &WindowMap,
    v: [f32; 8],
    opaque: (f32, f32),
    check_window: bool,
) -> ([f32; 8], u32) {
    let mut x = [0.0f32; 8];
    let mut live = 0u32;
    for i in 0..8 {
        x[i] = map.coord(v[i]);
        if (!check_window || map.contains(v[i])) && x[i] > opaque.0 && x[i] < opaque.1 {
            live |= 1 << i;
        }
    }
    (x, live)
}

/// `coords8` for a window of positive width: `WindowMap::coord`'s clamp is
/// max then min, which maxps and minps give exactly (NaN → 0, −0 → 0).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn coords8_avx2(
    map: &WindowMap,
    v: [f32; 8],
    opaque: (f32, f32),
    check_window: bool,
) -> ([f32; 8], u32) {
    use std::arch::x86_64::*;
    let v = _mm256_loadu_ps(v.as_ptr());
    let x = _mm256_mul_ps(
        _mm256_sub_ps(v, _mm256_set1_ps(map.lo)),
        _mm256_set1_ps(map.scale),
    );
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), _mm256_set1_ps(255.0));
    let mut live = _mm256_and_ps(
        _mm256_cmp_ps::<_CMP_GT_OQ>(x, _mm256_set1_ps(opaque.0)),
        _mm256_cmp_ps::<_CMP_LT_OQ>(x, _mm256_set1_ps(opaque.1)),
    );
    if check_window {
        let inside = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GE_OQ>(v, _mm256_set1_ps(map.lo)),
            _mm256_cmp_ps::<_CMP_LE_OQ>(v, _mm256_set1_ps(map.hi)),
        );
        live = _mm256_and_ps(live, inside);
    }
    let mut out = [0.0f32; 8];
    _mm256_storeu_ps(out.as_mut_ptr(), x);
    (out, _mm256_movemask_ps(live) as u32)
}

impl<S: Sampler> CompositeOp<'_, '_, S> {
    /// Composites sample `k` of value `v`; `gradient` gives the shading
    /// normal's direction, asked for only where the sample is shaded.
    #[inline(always)]
    fn take(&mut self, k: u32, v: f32, gradient: impl FnOnce() -> Vec3) -> bool {
        let ctx = self.ctx;
        let r = ctx.r;
        if self.check_window && !self.map.contains(v) {
            return true;
        }
        let x = self.map.coord(v);
        // Outside the table's opaque stretch the lookup's opacity is exactly 0.
        if x <= self.ctx.opaque.0 || x >= self.ctx.opaque.1 {
            return true;
        }
        let e = lookup(&r.table, x);
        let mut a = e[3];
        if a <= 0.0 {
            return true;
        }
        if k + 1 == self.seg.count && r.opacity_correction {
            // The last segment is shorter than a step: correct the step's
            // opacity down to its length.
            a = 1.0 - (1.0 - a).powf(self.seg.last / self.seg.dt);
        }
        let c = if r.shade {
            let g = if k < self.cap.1 {
                self.cap.0
            } else {
                gradient()
            };
            r.phong.shade([e[0], e[1], e[2]], g, self.d)
        } else {
            [e[0], e[1], e[2]]
        };
        let w = self.trans * a;
        self.rgb[0] += w * c[0];
        self.rgb[1] += w * c[1];
        self.rgb[2] += w * c[2];
        self.trans *= 1.0 - a;
        self.trans > self.keep
    }
}

/// Pre-integrated composite: each sample ends a segment whose front is the
/// sample before it, looked up in the segment table (`preint`) by the two
/// ends' table coordinates. The ray's first sample is a segment of its own
/// value. Skipping uses `Blocks::segment_mask`; after a skipped stretch the
/// sample before the next one taken is read again, from its own index, so
/// the segments are those of a walk without skipping.
struct PreintOp<'c, 'a, S> {
    base: CompositeOp<'c, 'a, S>,
    table: &'c voxray_core::preint::Preintegrated,
    ray: &'c IndexRay,
    /// `Preintegrated::opaque_stretch`.
    opaque: (f32, f32),
    /// The previous sample's table coordinate; None at the ray's start and
    /// after a skipped stretch.
    prev: Option<f32>,
    /// Shaded: the previous sample's Phong terms, where it computed them
    /// (else they are computed at its point when needed).
    prev_terms: Option<(f32, f32)>,
}

impl<S: Sampler> RayOp for PreintOp<'_, '_, S> {
    const STATIC: bool = true;
    const MASKED: bool = true;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        self.base.ctx.transparent[b]
    }
    #[inline(always)]
    fn skipped(&mut self, _seg: &RaySegments, _last: u32) {
        self.prev = None;
        self.prev_terms = None;
    }
    #[inline(always)]
    fn visit(&mut self, k: u32, p: Point) -> bool {
        self.visit_sampled(k, p, self.base.ctx.sampler.sample_at(p))
    }
    const BATCH: bool = true;
    #[inline(always)]
    fn visit_sampled(&mut self, k: u32, p: Point, v: f32) -> bool {
        let op = &mut self.base;
        let ctx = op.ctx;
        let r = ctx.r;
        let x = op.map.coord(v);
        let prev_terms = self.prev_terms.take();
        let front = match self.prev {
            Some(f) => f,
            None if k == 0 => x,
            None => {
                let q = Point::along(self.ray.base, self.ray.dp, (k - 1) as f32);
                op.map.coord(ctx.sampler.sample_at(q))
            }
        };
        self.prev = Some(x);
        // As a sample: a segment whose back end is outside the window adds nothing.
        if op.check_window && !op.map.contains(v) {
            return true;
        }
        if front.max(x) <= self.opaque.0 || front.min(x) >= self.opaque.1 {
            return true;
        }
        let mut e = self.table.lookup(front, x);
        if e[3] <= 0.0 {
            return true;
        }
        if k + 1 == op.seg.count && r.opacity_correction {
            e = voxray_core::preint::shorten(e, op.seg.last / op.seg.dt);
        }
        let (a, mut c) = (e[3], [e[0], e[1], e[2]]);
        if r.shade {
            // The segment is lit halfway between its ends (the mean of their
            // Phong terms), not at one end: half a step off would be a
            // first-order error in the lighting.
            // The cap lights the samples near the cut with its normal.
            let normal = |k: u32, q: Point| {
                if k < op.cap.1 {
                    op.cap.0
                } else {
                    ctx.sampler.gradient(q.vec3(), ctx.inv_spacing)
                }
            };
            let back = r.phong.terms(normal(k, p), op.d);
            let front = match prev_terms {
                Some(t) => t,
                None if k == 0 => back,
                None => {
                    let q = Point::along(self.ray.base, self.ray.dp, (k - 1) as f32);
                    r.phong.terms(normal(k - 1, q), op.d)
                }
            };
            self.prev_terms = Some(back);
            let kd = 0.5 * (front.0 + back.0);
            let sp = 0.5 * (front.1 + back.1);
            c = [c[0] * kd + a * sp, c[1] * kd + a * sp, c[2] * kd + a * sp];
        }
        let t = op.trans;
        op.rgb[0] += t * c[0];
        op.rgb[1] += t * c[1];
        op.rgb[2] += t * c[2];
        op.trans *= 1.0 - a;
        op.trans > op.keep
    }
}

struct IsoOp<'c, 'a, S> {
    ctx: &'c RayContext<'a, S>,
    seg: &'c RaySegments,
    ray: &'c IndexRay,
    d: Vec3,
    /// Distance of the previous sample and whether it was at or above the isovalue.
    prev: Option<(f32, bool)>,
    hit: Option<[f32; 4]>,
    /// The hit's distance.
    depth: f32,
}

impl<S: Sampler> RayOp for IsoOp<'_, '_, S> {
    const STATIC: bool = false;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        // Every value of the block lies on the side of the isovalue the ray is on.
        let (blocks, iso) = (self.ctx.blocks, self.ctx.r.iso_value);
        match self.prev {
            Some((_, true)) => blocks.min[b] >= iso,
            Some((_, false)) => blocks.max[b] < iso,
            None => false,
        }
    }
    #[inline(always)]
    fn skipped(&mut self, seg: &RaySegments, last: u32) {
        if let Some((t, _)) = &mut self.prev {
            *t = seg.t(last);
        }
    }
    #[inline(always)]
    fn foreign(&mut self, seg: &RaySegments, last: u32) {
        // The pair that the next sample taken ends is this part's: the
        // sample before it (`last`, within the part's apron) is read here.
        let q = if last + 1 < seg.count {
            Point::along(self.ray.base, self.ray.dp, last as f32)
        } else {
            self.ray.last
        };
        let ctx = self.ctx;
        self.prev = Some((seg.t(last), ctx.sampler.sample_at(q) >= ctx.r.iso_value));
    }
    #[inline(always)]
    fn visit(&mut self, k: u32, p: Point) -> bool {
        let ctx = self.ctx;
        let iso = ctx.r.iso_value;
        let above = ctx.sampler.sample_at(p) >= iso;
        let t = self.seg.t(k);
        match self.prev {
            Some((prev_t, prev_above)) if prev_above != above => {
                // Bisection: the crossing to 1/1024 of a step.
                let (mut a, mut b) = (prev_t, t);
                for _ in 0..10 {
                    let m = 0.5 * (a + b);
                    if (ctx.sampler.sample(self.ray.at(m)) >= iso) == prev_above {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                self.depth = 0.5 * (a + b);
                let hit = self.ray.at(self.depth);
                let g = ctx.sampler.gradient(hit, ctx.inv_spacing);
                let c = ctx.r.phong.shade(ctx.r.iso_color, g, self.d);
                self.hit = Some([
                    c[0].clamp(0.0, 1.0),
                    c[1].clamp(0.0, 1.0),
                    c[2].clamp(0.0, 1.0),
                    1.0,
                ]);
                false
            }
            _ => {
                self.prev = Some((t, above));
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_lookup_matches_the_shared_definition() {
        let t = voxray_core::tf::preset("viridis").unwrap().bake();
        for i in 0..=25500 {
            let x = i as f32 / 100.0;
            assert_eq!(
                super::lookup(&t, x),
                voxray_core::math::table_lookup(&t, x),
                "{x}"
            );
        }
    }
}

#[cfg(test)]
mod cancel_tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize};

    fn ball() -> Volume {
        Volume::from_f32("ball", [48, 48, 48], [1.0; 3], |i, j, k| {
            let r2 = [i, j, k]
                .map(|c| (c as f32 - 23.5).powi(2))
                .iter()
                .sum::<f32>();
            (400.0 - r2).max(0.0)
        })
        .unwrap()
    }

    // Counted in tiles, not timed, so a busy machine cannot fail it.
    #[test]
    fn a_cancelled_render_gives_up_between_tiles() {
        let v = ball();
        let r = CpuRenderer::new(&v).unwrap();
        let s = RenderSettings {
            shade: true,
            ..RenderSettings::new(Mode::Composite)
        };
        let cam = Camera::for_volume(&v, &voxray_core::View::default(), 1.0).unwrap();
        // Set before: no tile is rendered.
        let set = AtomicBool::new(true);
        let tiles = AtomicUsize::new(0);
        let count = |_: usize, _: usize| {
            tiles.fetch_add(1, Ordering::Relaxed);
        };
        let e = r.render_cancellable(&s, &cam, 256, 256, &count, &set);
        assert!(matches!(e, Err(voxray_core::Error::Cancelled)));
        assert_eq!(tiles.load(Ordering::Relaxed), 0);
        // Set by the first finished tile: only the tiles already under way finish.
        let flag = AtomicBool::new(false);
        let (done, total) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let stop = |_: usize, n: usize| {
            total.store(n, Ordering::Relaxed);
            done.fetch_add(1, Ordering::Relaxed);
            flag.store(true, Ordering::Relaxed);
        };
        let e = r.render_cancellable(&s, &cam, 256, 256, &stop, &flag);
        assert!(matches!(e, Err(voxray_core::Error::Cancelled)));
        let (done, total) = (done.into_inner(), total.into_inner());
        let workers = rayon::current_num_threads();
        assert!(
            total >= 64 && done <= workers,
            "{done} of {total} tiles, {workers} workers"
        );
        // Never set: the same frame as render.
        let full = r.render(&s, &cam, 256, 256).unwrap();
        let clear = AtomicBool::new(false);
        let same = r
            .render_cancellable(&s, &cam, 256, 256, &|_, _| {}, &clear)
            .unwrap();
        assert_eq!(same.image, full.image);
    }
}
