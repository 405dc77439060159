//! Sort-last rendering: a frame of a volume cut into parts (the chunks a
//! cluster's workers hold), each part rendered on its own into a
//! `Partial`, the partials merged in visibility order, then finished into
//! the image (`voxray.dask` drives it on Dask).
//!
//! Why the merged image is the whole volume's: every part casts the whole
//! frame's rays through the **whole** volume's box (its entry and exit
//! points, clip planes and crop), so its samples sit where a single render
//! puts them, counted from the whole volume's entry point, the last
//! segment weighted as there. The walk assigns each sample to the block of
//! the skipping grid (`Blocks`, 8 cells a side) whose stretch of the ray
//! holds it; a part takes the samples of the blocks it owns and passes over
//! the rest, so each sample is taken by exactly one part. Parts are whole
//! blocks (their borders are multiples of `BLOCK` voxels) and hold an apron
//! (`apron`) of voxels around their cells, so interpolation, gradients, the
//! cubic spline, and the sample before a part's first (which iso and
//! pre-integration pair it with) read the same voxels as in the whole:
//! `PartGrid` finds each cell in the whole grid's coordinates, so the values
//! have the same bits. What is left is the order of the sums: a ray's
//! composite over the parts, front to back, is the single render's up to
//! rounding, with early termination off. With it on, a part stops where its
//! own opacity passes the limit, not the ray's; the difference is at most
//! the early-termination remainder (1 − limit) of the ray's colour.
//!
//! Per pixel a partial holds four numbers (and for iso a distance):
//! - composite: the premultiplied colour and opacity (`over` merges them);
//! - iso: the hit's colour with opacity 1 (0 without a hit), and its
//!   distance along the ray (the nearer hit wins);
//! - MIP / MinIP: the extremum of the part's samples (∓∞: none) and whether
//!   the ray met the box (largest / smallest, and either);
//! - X-ray: the part's line integral and whether the ray met the box (sums).

use crate::sampler::{CellLoad, PartGrid, Sampler};
use crate::{render_tiles, transparent_blocks, FrameParams, Geometry, RayContext};
use std::ops::Range;
use voxray_core::blocks::{block_count, Blocks, BLOCK};
use voxray_core::settings::check_image_size;
use voxray_core::{
    with_voxels, Camera, Error, Image, Mode, Projection, RenderSettings, Resolved, Result, Stats,
    Vec3, Volume, VolumeFacts,
};

/// A part of a volume as a sort-last frame takes it.
pub struct Part<'a> {
    /// The part's voxels: the cells it owns and the apron around them
    /// (`apron` voxels each way, less where the whole volume ends).
    pub volume: &'a Volume,
    /// The whole volume's voxel of the part's first one.
    pub origin: [usize; 3],
    /// The cells the part owns along each axis (cell i lies between voxels
    /// i and i + 1): from a multiple of `BLOCK` to a multiple of `BLOCK` or
    /// to the whole volume's end.
    pub cells: [Range<usize>; 3],
}

impl Part<'_> {
    /// The voxels a part owning `cells` of `whole` holds with an apron of
    /// `apron` voxels (less where the whole ends), and their origin: what
    /// a worker reads for its part, here from a volume in memory (tests,
    /// and a single machine splitting its own frame).
    pub fn cut(whole: &Volume, cells: &[Range<usize>; 3], apron: usize) -> Result<(Volume, [usize; 3])> {
        let dims = whole.dims;
        let mut origin = [0; 3];
        let mut size = [0; 3];
        for a in 0..3 {
            let c = &cells[a];
            if c.start > c.end || c.end > dims[a] {
                return Err(Error::invalid(format!(
                    "cells {}..{} along {} of a volume of {} voxels",
                    c.start,
                    c.end,
                    ["x", "y", "z"][a],
                    dims[a]
                )));
            }
            origin[a] = c.start.saturating_sub(apron);
            size[a] = (c.end + 1 + apron).min(dims[a]) - origin[a];
        }
        let data = voxray_core::bricks::copy_box(&whole.data, dims, origin, size);
        let name = format!("{} (part at {origin:?})", whole.name);
        Ok((Volume::new(name, size, whole.spacing, data)?, origin))
    }
}

/// Voxels of apron each part needs around its cells for `settings`: the
/// trilinear cell and the gradient's neighbours (2, and 2 for rounding), the
/// sample before the part's first, a step away, which iso and pre-integrated
/// segments pair it with, and the cubic spline's reach (2) with its blocks'
/// neighbours (8).
pub fn apron(settings: &RenderSettings) -> usize {
    let step = if settings.step.is_finite() && settings.step > 0.0 {
        settings.step.ceil() as usize
    } else {
        1
    };
    let cubic = settings.interpolation == voxray_core::Interpolation::Cubic;
    4 + step + if cubic { 2 + BLOCK } else { 0 }
}

/// One part's share of a frame (see the module docs for what the numbers
/// mean), and the samples it took.
#[derive(Clone, Debug)]
pub struct Partial {
    /// The mode rendered.
    pub mode: Mode,
    /// The frame's size in pixels.
    pub width: u32,
    /// (see `width`)
    pub height: u32,
    /// Four numbers a pixel, rows from the top.
    pub pixels: Vec<[f32; 4]>,
    /// Iso: each hit's distance along its ray (+∞ without one); empty in
    /// other modes.
    pub depth: Vec<f32>,
    /// The part's rays and samples.
    pub stats: Stats,
}

impl Partial {
    /// The partial of a part that holds nothing: what merging leaves alone.
    pub fn empty(mode: Mode, width: u32, height: u32) -> Partial {
        let n = width as usize * height as usize;
        Partial {
            mode,
            width,
            height,
            pixels: vec![no_samples(mode); n],
            depth: if mode == Mode::Iso {
                vec![f32::INFINITY; n]
            } else {
                Vec::new()
            },
            stats: Stats::default(),
        }
    }

    /// Checks that the numbers fit the size and mode (a partial that came
    /// over the network or from Python).
    pub fn check(&self) -> Result<()> {
        let n = self.width as usize * self.height as usize;
        let depth = if self.mode == Mode::Iso { n } else { 0 };
        if self.pixels.len() != n || self.depth.len() != depth {
            return Err(Error::invalid(format!(
                "a {} partial of {}×{} pixels holds {} pixels and {} distances (expected {n} and {depth})",
                self.mode.name(),
                self.width,
                self.height,
                self.pixels.len(),
                self.depth.len()
            )));
        }
        Ok(())
    }

    /// `front` and `back` (the parts on the near and the far side, for
    /// every ray, of a plane between them) as one partial: composite
    /// `front over back`, iso the nearer hit, MIP / MinIP the extremum,
    /// X-ray the sum.
    pub fn merge(front: &Partial, back: &Partial) -> Result<Partial> {
        front.check()?;
        back.check()?;
        if (front.mode, front.width, front.height) != (back.mode, back.width, back.height) {
            return Err(Error::invalid(format!(
                "cannot merge a {} partial of {}×{} with a {} partial of {}×{}",
                front.mode.name(),
                front.width,
                front.height,
                back.mode.name(),
                back.width,
                back.height
            )));
        }
        let mut out = front.clone();
        out.stats += back.stats;
        let pairs = out.pixels.iter_mut().zip(&back.pixels);
        match front.mode {
            Mode::Composite => {
                for (f, b) in pairs {
                    let t = 1.0 - f[3];
                    for c in 0..4 {
                        f[c] += t * b[c];
                    }
                }
            }
            Mode::Iso => {
                for ((f, b), (fd, bd)) in pairs.zip(out.depth.iter_mut().zip(&back.depth)) {
                    if *bd < *fd {
                        *f = *b;
                        *fd = *bd;
                    }
                }
            }
            Mode::Mip | Mode::Minip => {
                let max = front.mode == Mode::Mip;
                for (f, b) in pairs {
                    // NaN-free: parts hold ∓∞ where they took no sample.
                    f[0] = if max { f[0].max(b[0]) } else { f[0].min(b[0]) };
                    f[3] = f[3].max(b[3]);
                }
            }
            Mode::Xray => {
                for (f, b) in pairs {
                    f[0] += b[0];
                    f[3] = f[3].max(b[3]);
                }
            }
        }
        Ok(out)
    }

    /// The image, as the single render finishes its rays (`r` resolved
    /// against the whole volume's facts).
    pub fn finish(&self, r: &Resolved) -> Result<Image> {
        self.check()?;
        if self.mode != r.mode {
            return Err(Error::invalid(format!(
                "a {} partial finished as {}",
                self.mode.name(),
                r.mode.name()
            )));
        }
        let mut image = Image::new(self.width, self.height);
        let bg = r.background;
        for (i, (out, p)) in image.pixels.iter_mut().zip(&self.pixels).enumerate() {
            *out = match r.mode {
                Mode::Composite => {
                    let t = 1.0 - p[3];
                    [
                        (p[0] + t * bg[0]).clamp(0.0, 1.0),
                        (p[1] + t * bg[1]).clamp(0.0, 1.0),
                        (p[2] + t * bg[2]).clamp(0.0, 1.0),
                        p[3],
                    ]
                }
                Mode::Iso if self.depth[i].is_finite() => *p,
                Mode::Iso => r.background_pixel(),
                Mode::Mip | Mode::Minip if p[3] > 0.0 => {
                    let (wlo, whi) = r.window.unwrap_or((0.0, 1.0));
                    let t = if p[0].is_finite() {
                        voxray_core::math::window_unit(p[0], wlo, whi)
                    } else {
                        0.0
                    };
                    r.value_color(t)
                }
                Mode::Mip | Mode::Minip => r.background_pixel(),
                Mode::Xray if p[3] > 0.0 => [p[0], 0.0, 0.0, 1.0],
                Mode::Xray => r.background_pixel(),
            };
        }
        if r.mode == Mode::Xray {
            r.finish_xray(&mut image);
        }
        Ok(image)
    }
}

/// A pixel of a part that took none of its ray's samples: what merging
/// leaves alone (no extremum yet for MIP and MinIP, nothing elsewhere).
pub(crate) fn no_samples(mode: Mode) -> [f32; 4] {
    match mode {
        Mode::Mip => [f32::NEG_INFINITY, 0.0, 0.0, 0.0],
        Mode::Minip => [f32::INFINITY, 0.0, 0.0, 0.0],
        _ => [0.0; 4],
    }
}

/// Whether the part below the plane between voxel planes `voxel` along
/// `axis` (world `voxel · spacing`) lies in front of the part above it for
/// every ray of `camera`: a ray crosses the plane at most once, from the
/// eye's side (perspective) or in the view direction's sense
/// (orthographic). The order a tree of merges takes.
pub fn low_side_first(camera: &Camera, spacing: [f64; 3], axis: usize, voxel: usize) -> bool {
    let plane = (voxel as f64 * spacing[axis]) as f32;
    match camera.projection {
        Projection::Perspective => camera.eye.get(axis) < plane,
        Projection::Orthographic => camera.forward.get(axis) >= 0.0,
    }
}

/// The blocks (per axis) holding a part's cells; errors naming the axis
/// where a border is not a multiple of `BLOCK`.
fn owned_blocks(cells: &[Range<usize>; 3], dims: [usize; 3]) -> Result<[Range<usize>; 3]> {
    let count = block_count(dims);
    let mut out = [0..0, 0..0, 0..0];
    for a in 0..3 {
        let c = &cells[a];
        let axis = ["x", "y", "z"][a];
        let end = dims[a] - 1; // cells per axis
        if c.start > c.end || c.start > end {
            return Err(Error::invalid(format!(
                "cells {}..{} along {axis} of a volume of {} voxels",
                c.start, c.end, dims[a]
            )));
        }
        let at_end = c.end >= end;
        if c.start % BLOCK != 0 || (!at_end && c.end % BLOCK != 0) {
            return Err(Error::invalid(format!(
                "cells {}..{} along {axis}: a part's borders must be multiples of {BLOCK} voxels (or the volume's end)",
                c.start, c.end
            )));
        }
        out[a] = c.start / BLOCK..if at_end { count[a] } else { c.end / BLOCK };
    }
    Ok(out)
}

/// Renders `part` of the volume `whole` describes into its partial: the
/// rays of the frame `settings`, `camera`, `width`×`height` would cast
/// through the whole (see the module docs), taking only the part's samples.
/// `settings` are validated as a single render validates them, against the
/// whole; the part must hold its cells and `apron(settings)` voxels around
/// them (less where the whole ends), in the whole's voxel type throughout.
pub fn render_part(
    part: &Part,
    whole: &VolumeFacts,
    settings: &RenderSettings,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Partial> {
    check_image_size(width, height)?;
    camera.validate()?;
    voxray_core::settings::check_volume(part.volume)?;
    if !settings.channels.is_empty() {
        return Err(Error::invalid(
            "a sort-last frame renders one channel: the settings describe more",
        ));
    }
    let r = settings.resolve_facts(whole)?;
    let dims = whole.dims;
    if part.volume.spacing != whole.spacing {
        return Err(Error::invalid(format!(
            "{}: spacing {:?} differs from the whole volume's {:?}",
            part.volume.name, part.volume.spacing, whole.spacing
        )));
    }
    let owned = owned_blocks(&part.cells, dims)?;
    // The part must hold the apron around its cells.
    let margin = apron(settings);
    for a in 0..3 {
        let c = &part.cells[a];
        if c.is_empty() {
            continue;
        }
        let need = (
            c.start.saturating_sub(margin),
            (c.end + 1 + margin).min(dims[a]),
        );
        let held = (part.origin[a], part.origin[a] + part.volume.dims[a]);
        if held.0 > need.0 || held.1 < need.1 || held.1 > dims[a] {
            return Err(Error::invalid(format!(
                "{}: holds voxels {}..{} along {}, its cells {}..{} need {}..{} (an apron of {margin})",
                part.volume.name,
                held.0,
                held.1,
                ["x", "y", "z"][a],
                c.start,
                c.end,
                need.0,
                need.1
            )));
        }
    }
    if owned.iter().any(|o| o.is_empty()) {
        return Ok(Partial::empty(r.mode, width, height));
    }
    let count = block_count(dims);
    let mut mask = vec![false; count[0] * count[1] * count[2]];
    for z in owned[2].clone() {
        for y in owned[1].clone() {
            let row = count[0] * (y + count[1] * z);
            mask[row + owned[0].start..row + owned[0].end].fill(true);
        }
    }
    // The cubic spline's blocks are dilated by their neighbours: those
    // around the part's own are read too.
    let ring = usize::from(r.cubic);
    let held: [Range<usize>; 3] = std::array::from_fn(|a| {
        owned[a].start.saturating_sub(ring)..(owned[a].end + ring).min(count[a])
    });
    let blocks = Blocks::of_part(dims, part.volume, part.origin, held)?;
    let blocks = if r.cubic { blocks.dilated() } else { blocks };
    let s = whole.spacing;
    // The part's blocks and one more around them, in world coordinates.
    let part_box = {
        let lo = [0, 1, 2].map(|a| (owned[a].start.saturating_sub(1) * BLOCK) as f64 * s[a]);
        let hi = [0, 1, 2].map(|a| ((owned[a].end + 1) * BLOCK).min(dims[a] + BLOCK) as f64 * s[a]);
        (
            Vec3::new(lo[0] as f32, lo[1] as f32, lo[2] as f32),
            Vec3::new(hi[0] as f32, hi[1] as f32, hi[2] as f32),
        )
    };
    let geometry = Geometry::new(
        Vec3::new(s[0] as f32, s[1] as f32, s[2] as f32),
        Vec3::ZERO,
        s[0].min(s[1]).min(s[2]) as f32,
        part.volume.scalar_type(),
        whole.value_range,
    );
    let frame = FrameParams {
        r: &r,
        camera,
        width,
        height,
        rows: 0..height,
        progress: &|_, _| {},
        cancel: None,
    };
    fn go<S: Sampler>(
        sampler: &S,
        geometry: &Geometry,
        blocks: &Blocks,
        mask: &[bool],
        part_box: (Vec3, Vec3),
        frame: &FrameParams,
    ) -> (Vec<[f32; 4]>, Stats) {
        let transparent = transparent_blocks(blocks, frame.r);
        let mut ctx = RayContext::new(geometry, blocks, &transparent, frame.r, sampler);
        ctx.part = Some(mask);
        ctx.part_box = part_box;
        let iso = frame.r.mode == Mode::Iso;
        let out = render_tiles(frame, false, |o, d, offset, stats| {
            let (p, depth) = ctx.trace_part(o, d, offset, stats);
            // Iso keeps the distance where the opacity (1 or 0) would be.
            if iso {
                [p[0], p[1], p[2], depth]
            } else {
                p
            }
        });
        (out.image.pixels, out.stats)
    }
    fn typed<T: CellLoad>(
        v: &[T],
        part: &Part,
        dims: [usize; 3],
        geometry: &Geometry,
        blocks: &Blocks,
        mask: &[bool],
        part_box: (Vec3, Vec3),
        frame: &FrameParams,
    ) -> Result<(Vec<[f32; 4]>, Stats)> {
        let (local, origin) = (part.volume.dims, part.origin);
        let r = frame.r;
        Ok(if r.cubic {
            let g = PartGrid::<T, true>::new(v, local, origin, dims, false)?;
            go(&crate::cubic::Cubic::new(g, dims), geometry, blocks, mask, part_box, frame)
        } else if r.linear {
            let g = PartGrid::<T, true>::new(v, local, origin, dims, true)?;
            go(&g, geometry, blocks, mask, part_box, frame)
        } else {
            let g = PartGrid::<T, false>::new(v, local, origin, dims, false)?;
            go(&g, geometry, blocks, mask, part_box, frame)
        })
    }
    let (mut pixels, stats) = with_voxels!(&part.volume.data, v => {
        typed(v, part, dims, &geometry, &blocks, &mask, part_box, &frame)?
    });
    let depth = if r.mode == Mode::Iso {
        pixels
            .iter_mut()
            .map(|p| {
                let d = p[3];
                p[3] = if d.is_finite() { 1.0 } else { 0.0 };
                d
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(Partial {
        mode: r.mode,
        width,
        height,
        pixels,
        depth,
        stats,
    })
}
