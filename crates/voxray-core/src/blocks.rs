//! Empty-space skipping: the volume cut into blocks of cells with the value
//! range of each. A ray jumps over a block when no sample inside it can change
//! the picture (fully transparent under the transfer function, all zero for
//! X-ray, unable to beat the current maximum for MIP, all on one side of the
//! isovalue). Each block's value range includes a one-voxel apron around it,
//! so a sample anywhere within a voxel of the block (float rounding included)
//! reads only values in that range: the image is the same as without
//! skipping, and tests check it.

//!
//! Both renderers use these blocks: the CPU walks them in Rust, the GPU
//! shader reads them from a buffer and walks them the same way.

use crate::math::WindowMap;
use crate::{with_voxels, Scalar, ScalarType, Vec3, Volume};
use rayon::prelude::*;

/// The block index of a coordinate: clamped so that any input converts
/// safely, then floored.
#[inline(always)]
fn block_of(v: f32, count: usize) -> usize {
    let v = if v > 0.0 { v } else { 0.0 };
    let v = if v < 1.0e7 { v } else { 1.0e7 };
    ((v as u32 as usize) / BLOCK).min(count - 1)
}

/// Cells per block edge.
pub const BLOCK: usize = 8;

/// Blocks per axis of a grid of `dims` voxels.
pub fn block_count(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|d| (d.max(2) - 1).div_ceil(BLOCK))
}

/// The largest radius `verdict_radii` gives the renderers' walks (blocks),
/// so that its distance transform stays a few passes over the blocks.
pub const RADIUS_CAP: u8 = 8;

/// Per block, how far its verdict in `mask` (`count` blocks a side, x
/// fastest) reaches: the L∞ distance in blocks to the nearest block of the
/// other verdict, at most `cap` (so at least 1). Every block within
/// radius − 1 of a block shares its verdict, so the composite walks
/// (raycast.wgsl `march_radius`, voxray-cpu `RayContext::march_radius`)
/// cross that many blocks with one look-up where a DDA looks at each. Blocks past the grid's faces count as sharing
/// the verdict: a sample beyond a face reads the edge's block.
pub fn verdict_radii(count: [usize; 3], mask: &[bool], cap: u8) -> Vec<u8> {
    let [nx, ny, nz] = count;
    assert_eq!(mask.len(), nx * ny * nz, "one verdict per block");
    let cap = cap.max(1);
    // L∞ distance to the nearest block whose verdict is `to`, capped: along
    // x by two sweeps, then y and z by the separable min-max rule
    // d(p) = min over q of max(|p − q| on this axis, d so far at q).
    let distance = |to: bool| -> Vec<u8> {
        let mut d: Vec<u8> = mask
            .iter()
            .map(|&m| if m == to { 0 } else { cap })
            .collect();
        for row in d.chunks_mut(nx) {
            for x in 1..nx {
                row[x] = row[x].min(row[x - 1].saturating_add(1).min(cap));
            }
            for x in (0..nx.saturating_sub(1)).rev() {
                row[x] = row[x].min(row[x + 1].saturating_add(1).min(cap));
            }
        }
        let reach = cap as usize - 1;
        for (n, stride) in [(ny, nx), (nz, nx * ny)] {
            let before = d.clone();
            for (i, v) in d.iter_mut().enumerate() {
                if *v <= 1 {
                    continue;
                }
                let c = (i / stride) % n;
                let base = i - c * stride;
                let (lo, hi) = (c.saturating_sub(reach), (c + reach).min(n - 1));
                for cc in lo..=hi {
                    let far = c.abs_diff(cc) as u8;
                    let w = before[base + cc * stride].max(far);
                    *v = (*v).min(w);
                }
            }
        }
        d
    };
    let (to_true, to_false) = rayon::join(|| distance(true), || distance(false));
    mask.iter()
        .enumerate()
        .map(|(i, &m)| if m { to_false[i] } else { to_true[i] })
        .collect()
}

/// The volume's blocks, `BLOCK` cells a side, with each block's value range
/// (x fastest, then y, then z); see the module docs.
#[derive(Debug)]
pub struct Blocks {
    /// Blocks per axis.
    pub count: [usize; 3],
    /// Value range of the voxels each block's samples can read, widened where
    /// f32 interpolation of the stored type may round past it.
    pub min: Vec<f32>,
    /// Top of each block's range (see `min`).
    pub max: Vec<f32>,
    /// Every voxel of the block is exactly 0.
    pub zero: Vec<bool>,
}

impl Blocks {
    /// Errors for a volume no renderer can take (`settings::check_volume`).
    pub fn new(volume: &Volume) -> crate::Result<Blocks> {
        crate::settings::check_volume(volume)?;
        let dims = volume.dims;
        let count = block_count(dims);
        let per_slab: Vec<Vec<(f32, f32, bool)>> = with_voxels!(&volume.data, v => {
            (0..count[2]).into_par_iter().map(|bz| slab_ranges(v, dims, count, bz)).collect()
        });
        Ok(Blocks::assemble(count, volume.scalar_type(), per_slab))
    }

    /// The blocks of a grid of `dims` voxels of which a part is held
    /// (`part`: `part.dims` voxels from voxel `origin`), for a sort-last
    /// frame of that part: the blocks `held` (ranges of block indices per
    /// axis) get the ranges `new` would find in the whole, read from the
    /// part, which must hold them and their one-voxel apron (an error
    /// otherwise); every other block an empty range (min +∞, max −∞; NaN
    /// for the types with a rounding margin), which the part's walk never
    /// consults (it passes over the blocks it does not own).
    pub fn of_part(
        dims: [usize; 3],
        part: &Volume,
        origin: [usize; 3],
        held: [std::ops::Range<usize>; 3],
    ) -> crate::Result<Blocks> {
        crate::volume::check_dims("the whole volume", dims)?;
        let count = block_count(dims);
        for a in 0..3 {
            let r = &held[a];
            if r.start > r.end || r.end > count[a] {
                return Err(crate::Error::invalid(format!(
                    "blocks {}..{} along {} of a grid of {} blocks",
                    r.start, r.end, ["x", "y", "z"][a], count[a]
                )));
            }
            if r.start < r.end {
                let (lo, _) = block_span(r.start, dims[a]);
                let (_, hi) = block_span(r.end - 1, dims[a]);
                if lo < origin[a] || hi >= origin[a] + part.dims[a] {
                    return Err(crate::Error::invalid(format!(
                        "{}: voxels {}..{} along {} do not hold blocks {}..{} (voxels {lo}..={hi})",
                        part.name,
                        origin[a],
                        origin[a] + part.dims[a],
                        ["x", "y", "z"][a],
                        r.start,
                        r.end
                    )));
                }
            }
        }
        let local = part.dims;
        let per_slab: Vec<Vec<(f32, f32, bool)>> = with_voxels!(&part.data, v => {
            (0..count[2]).into_par_iter().map(|bz| {
                let in_z = held[2].contains(&bz);
                slab_ranges_part(v, local, origin, dims, count, bz, |[bx, by]| {
                    in_z && held[0].contains(&bx) && held[1].contains(&by)
                })
            }).collect()
        });
        Ok(Blocks::assemble(count, part.scalar_type(), per_slab))
    }

    /// The blocks of one level of a bricked volume, from its bricks (`bricks[id]`
    /// for every brick of `grid`): the same ranges `new` finds in the dense
    /// level, since each block's cells and apron lie in its brick.
    pub fn from_bricks(
        grid: &crate::bricks::BrickGrid,
        scalar_type: ScalarType,
        bricks: &[std::sync::Arc<crate::bricks::Brick>],
    ) -> crate::Result<Blocks> {
        let some: Vec<_> = bricks.iter().cloned().map(Some).collect();
        Blocks::from_some_bricks(grid, scalar_type, &some, None)
    }

    /// `from_bricks` where only some bricks were read: a block of a brick
    /// not read takes its group's range from `ranges` (a superset of its
    /// own, so it is skipped less often but never wrongly).
    pub fn from_some_bricks(
        grid: &crate::bricks::BrickGrid,
        scalar_type: ScalarType,
        bricks: &[Option<std::sync::Arc<crate::bricks::Brick>>],
        ranges: Option<&Ranges>,
    ) -> crate::Result<Blocks> {
        let dims = grid.dims;
        crate::volume::check_dims("bricked volume", dims)?;
        if bricks.len() != grid.len()
            || bricks
                .iter()
                .flatten()
                .any(|b| b.data.len() != grid.stored())
        {
            return Err(crate::Error::invalid(format!(
                "{} bricks for a grid of {} bricks of {} voxels",
                bricks.len(),
                grid.len(),
                grid.stored()
            )));
        }
        let count = block_count(dims);
        if let Some(r) = ranges {
            r.check(dims)?;
        } else if bricks.iter().any(|b| b.is_none()) {
            return Err(crate::Error::invalid(
                "a brick was not read and no stored ranges stand in for it",
            ));
        }
        let side = grid.side();
        let per_slab: Vec<Vec<(f32, f32, bool)>> = (0..count[2])
            .into_par_iter()
            .map(|bz| {
                let span = |b: usize, axis: usize| block_span(b, dims[axis]);
                let mut out = Vec::with_capacity(count[0] * count[1]);
                let (z0, z1) = span(bz, 2);
                for by in 0..count[1] {
                    let (y0, y1) = span(by, 1);
                    for bx in 0..count[0] {
                        let (x0, x1) = span(bx, 0);
                        // The brick holding the block's cells, and the block's
                        // first voxel in its storage.
                        let b = [bx, by, bz].map(|c| c * BLOCK / grid.edge);
                        let o = grid.origin(b);
                        let Some(brick) = &bricks[grid.id(b)] else {
                            let r = ranges.expect("checked above");
                            let g = r.index([bx, by, bz].map(|c| c / GROUP));
                            out.push((r.min[g], r.max[g], r.zero[g]));
                            continue;
                        };
                        let local = |v: usize, a: usize| (v as i64 - o[a]) as usize;
                        let (mut lo, mut hi, mut zero) = (f32::INFINITY, f32::NEG_INFINITY, true);
                        with_voxels!(&brick.data, v => {
                            for z in z0..=z1 {
                                for y in y0..=y1 {
                                    let row = (local(z, 2) * side + local(y, 1)) * side;
                                    for x in &v[row + local(x0, 0)..=row + local(x1, 0)] {
                                        let x = x.to_f32();
                                        lo = lo.min(x);
                                        hi = hi.max(x);
                                        zero &= x == 0.0;
                                    }
                                }
                            }
                        });
                        out.push((lo, hi, zero));
                    }
                }
                out
            })
            .collect();
        Ok(Blocks::assemble(count, scalar_type, per_slab))
    }

    /// Blocks known only from stored ranges: each block takes its group's.
    /// What a frame decides which bricks to read with, before reading any.
    pub fn from_ranges(scalar_type: ScalarType, ranges: &Ranges) -> crate::Result<Blocks> {
        let count = block_count(ranges.dims);
        let per_slab = (0..count[2])
            .map(|bz| {
                let mut out = Vec::with_capacity(count[0] * count[1]);
                for by in 0..count[1] {
                    for bx in 0..count[0] {
                        let g = ranges.index([bx, by, bz].map(|c| c / GROUP));
                        out.push((ranges.min[g], ranges.max[g], ranges.zero[g]));
                    }
                }
                out
            })
            .collect();
        Ok(Blocks::assemble(count, scalar_type, per_slab))
    }

    /// Blocks from their raw ranges, slab by slab, with the rounding margin
    /// of types whose interpolation may round past their range.
    fn assemble(
        count: [usize; 3],
        scalar_type: ScalarType,
        per_slab: Vec<Vec<(f32, f32, bool)>>,
    ) -> Blocks {
        let exact = matches!(
            scalar_type,
            ScalarType::U8 | ScalarType::I8 | ScalarType::U16 | ScalarType::I16
        );
        let n = count[0] * count[1] * count[2];
        let (mut min, mut max, mut zero) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for (lo, hi, z) in per_slab.into_iter().flatten() {
            // Integers up to 16 bits are exact in f32, and so is their
            // trilinear interpolation's range; other types get a margin.
            let m = if exact {
                0.0
            } else {
                1e-6 * lo.abs().max(hi.abs()) + f32::MIN_POSITIVE
            };
            min.push(lo - m);
            max.push(hi + m);
            zero.push(z);
        }
        Blocks {
            count,
            min,
            max,
            zero,
        }
    }

    /// The blocks for the cubic B-spline (`bspline`), whose samples read
    /// voxels up to two away, past a block's one-voxel apron: each block
    /// takes the union of its own range and its 26 neighbours' (which hold
    /// every voxel within eight of it), widened by a rounding margin for the
    /// spline's float weights (a convex combination may round past its
    /// inputs, whatever the voxel type). Zero only where all of them are.
    pub fn dilated(&self) -> Blocks {
        let [nx, ny, nz] = self.count;
        let (mut min, mut max, mut zero) = (self.min.clone(), self.max.clone(), self.zero.clone());
        // The 3×3×3 union is three unions of three along one axis each.
        for (n, stride) in [(nx, 1), (ny, nx), (nz, nx * ny)] {
            let (lo0, hi0, z0) = (min.clone(), max.clone(), zero.clone());
            for i in 0..min.len() {
                let c = (i / stride) % n;
                for cc in c.saturating_sub(1)..=(c + 1).min(n - 1) {
                    let j = i - c * stride + cc * stride;
                    min[i] = min[i].min(lo0[j]);
                    max[i] = max[i].max(hi0[j]);
                    zero[i] &= z0[j];
                }
            }
        }
        for (lo, hi) in min.iter_mut().zip(max.iter_mut()) {
            let m = 1e-5 * lo.abs().max(hi.abs()) + f32::MIN_POSITIVE;
            *lo -= m;
            *hi += m;
        }
        Blocks {
            count: self.count,
            min,
            max,
            zero,
        }
    }

    /// The block holding index-space point `p`: its coordinates and linear index.
    #[inline(always)]
    pub fn locate(&self, p: Vec3) -> ([usize; 3], usize) {
        // Positions lie in the box up to rounding; the clamp keeps the index
        // conversion in range for any input.
        let b = [
            block_of(p.x, self.count[0]),
            block_of(p.y, self.count[1]),
            block_of(p.z, self.count[2]),
        ];
        (b, b[0] + self.count[0] * (b[1] + self.count[1] * b[2]))
    }

    /// `transparent_mask` for pre-integrated segments (`preint`) of `step`
    /// voxels: a block whose samples end only transparent segments. A
    /// segment's front sample lies within `step` voxels of its back one, so
    /// in a block at most ⌈step / BLOCK⌉ blocks away; when that block and
    /// all within that reach are transparent, the segment runs through
    /// values of their ranges only, which overlap (neighbours share their
    /// apron voxels) and so leave no gap an opaque value could sit in.
    pub fn segment_mask(
        &self,
        base: &[[f32; 4]; 256],
        window: (f32, f32),
        step: f32,
    ) -> Vec<bool> {
        let mut mask = self.transparent_mask(base, window);
        let reach = (step / BLOCK as f32).ceil().max(1.0) as usize;
        let [nx, ny, nz] = self.count;
        // Erosion, one axis at a time: a block stays transparent when every
        // block within `reach` along the axis is.
        for (n, stride) in [(nx, 1), (ny, nx), (nz, nx * ny)] {
            let before = mask.clone();
            for (i, m) in mask.iter_mut().enumerate() {
                if !*m {
                    continue;
                }
                let c = (i / stride) % n;
                let (lo, hi) = (c.saturating_sub(reach), (c + reach).min(n - 1));
                *m = (lo..=hi).all(|cc| before[i - c * stride + cc * stride]);
            }
        }
        mask
    }

    /// Per block: true when every value it can hold is fully transparent, that
    /// is outside the window or mapped to zero opacity by the table.
    pub fn transparent_mask(&self, table: &[[f32; 4]; 256], window: (f32, f32)) -> Vec<bool> {
        // opaque_before[i]: how many of the entries 0..i have opacity.
        let mut opaque_before = [0u32; 257];
        for i in 0..256 {
            opaque_before[i + 1] = opaque_before[i] + (table[i][3] > 0.0) as u32;
        }
        let (lo, hi) = window;
        self.min
            .iter()
            .zip(&self.max)
            .map(|(&bmin, &bmax)| {
                let (a, b) = (bmin.max(lo), bmax.min(hi));
                if a > b {
                    return true;
                }
                let map = WindowMap::new(lo, hi);
                // One entry of margin each side: interpolation reads neighbours.
                let i0 = (map.coord(a).floor() as i64 - 1).clamp(0, 255) as usize;
                let i1 = (map.coord(b).ceil() as i64 + 1).clamp(0, 255) as usize;
                opaque_before[i1 + 1] == opaque_before[i0]
            })
            .collect()
    }
}

/// A walk through the blocks a ray crosses (Amanatides and Woo's 3-D DDA):
/// each step gives the next block and the distance at which the ray leaves it.
pub struct Dda {
    b: [i32; 3],
    step: [i32; 3],
    t_max: [f32; 3],
    t_delta: [f32; 3],
    count: [i32; 3],
}

impl Dda {
    /// Starts at the block holding the ray's point at distance `t` (index
    /// space: origin `o`, direction `d` per unit of distance).
    pub fn new(blocks: &Blocks, o: Vec3, d: Vec3, t: f32) -> Dda {
        let (b, _) = blocks.locate(o + d * t);
        let mut dda = Dda {
            b: b.map(|x| x as i32),
            step: [0; 3],
            t_max: [f32::INFINITY; 3],
            t_delta: [f32::INFINITY; 3],
            count: blocks.count.map(|c| c as i32),
        };
        for a in 0..3 {
            let (oa, da) = (o.get(a), d.get(a));
            let size = BLOCK as f32;
            if da > 0.0 {
                dda.step[a] = 1;
                dda.t_max[a] = ((b[a] + 1) as f32 * size - oa) / da;
                dda.t_delta[a] = size / da;
            } else if da < 0.0 {
                dda.step[a] = -1;
                dda.t_max[a] = (b[a] as f32 * size - oa) / da;
                dda.t_delta[a] = -size / da;
            }
        }
        dda
    }

    /// The current block, per axis.
    #[inline(always)]
    pub fn coords(&self) -> [i32; 3] {
        self.b
    }

    /// Linear index of the current block.
    #[inline(always)]
    pub fn index(&self) -> usize {
        (self.b[0] + self.count[0] * (self.b[1] + self.count[1] * self.b[2])) as usize
    }

    /// Distance at which the ray leaves the current block.
    #[inline(always)]
    pub fn exit(&self) -> f32 {
        self.t_max[0].min(self.t_max[1]).min(self.t_max[2])
    }

    /// Moves to the next block; false once the ray has left the grid.
    #[inline(always)]
    pub fn advance(&mut self) -> bool {
        let a = if self.t_max[0] <= self.t_max[1] {
            if self.t_max[0] <= self.t_max[2] {
                0
            } else {
                2
            }
        } else if self.t_max[1] <= self.t_max[2] {
            1
        } else {
            2
        };
        self.b[a] += self.step[a];
        self.t_max[a] += self.t_delta[a];
        self.b[a] >= 0 && self.b[a] < self.count[a] && self.t_max[a].is_finite()
    }
}

/// Ranges of the blocks in one z-slab of blocks.
/// The voxels (first and last, inclusive) block `b` of an axis of `n`
/// voxels reads: its cells plus an apron of one voxel. Any sample within a
/// voxel of the block reads only these, so a ray's samples can be assigned to
/// blocks by distance along the ray, with no exact test per sample.
fn block_span(b: usize, n: usize) -> (usize, usize) {
    (
        (b * BLOCK).saturating_sub(1),
        ((b + 1) * BLOCK + 1).min(n - 1),
    )
}

fn slab_ranges<T: Scalar>(
    v: &[T],
    dims: [usize; 3],
    count: [usize; 3],
    bz: usize,
) -> Vec<(f32, f32, bool)> {
    slab_ranges_part(v, dims, [0; 3], dims, count, bz, |_| true)
}

/// `slab_ranges` of the blocks of a grid of `dims` for which `owned([bx,
/// by])` holds, from the part of it (`local` voxels from `origin`) that
/// holds their voxels; the others get an empty range.
fn slab_ranges_part<T: Scalar>(
    v: &[T],
    local: [usize; 3],
    origin: [usize; 3],
    dims: [usize; 3],
    count: [usize; 3],
    bz: usize,
    owned: impl Fn([usize; 2]) -> bool,
) -> Vec<(f32, f32, bool)> {
    let span = |b: usize, axis: usize| {
        let (a, b) = block_span(b, dims[axis]);
        (a - origin[axis], b - origin[axis])
    };
    let mut out = Vec::with_capacity(count[0] * count[1]);
    for by in 0..count[1] {
        for bx in 0..count[0] {
            if !owned([bx, by]) {
                out.push((f32::INFINITY, f32::NEG_INFINITY, false));
                continue;
            }
            let (z0, z1) = span(bz, 2);
            let (y0, y1) = span(by, 1);
            let (x0, x1) = span(bx, 0);
            let (mut lo, mut hi, mut zero) = (f32::INFINITY, f32::NEG_INFINITY, true);
            for z in z0..=z1 {
                for y in y0..=y1 {
                    let row = (z * local[1] + y) * local[0];
                    for x in &v[row + x0..=row + x1] {
                        let x = x.to_f32();
                        lo = lo.min(x);
                        hi = hi.max(x);
                        zero &= x == 0.0;
                    }
                }
            }
            out.push((lo, hi, zero));
        }
    }
    out
}

/// Blocks per edge of a range group (32 cells): the unit of the value
/// ranges stored with a file, the skipping hierarchy's top.
pub const GROUP: usize = 4;

/// A level's value ranges by group of `GROUP`³ blocks: each group's cells
/// and a one-voxel apron (the union of its blocks' ranges), as f32. Stored
/// beside a volume (`to_bytes`), they tell a bricked renderer which bricks
/// any frame can skip without reading them; the bricks it does read give
/// their blocks' exact ranges.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranges {
    /// The level's voxels per axis.
    pub dims: [usize; 3],
    /// Groups per axis.
    pub count: [usize; 3],
    /// Smallest value of each group (x fastest).
    pub min: Vec<f32>,
    /// Largest value of each group.
    pub max: Vec<f32>,
    /// Every voxel of the group is exactly 0.
    pub zero: Vec<bool>,
}

const RANGES_MAGIC: &[u8; 16] = b"voxray-ranges-1\n";

impl Ranges {
    /// Groups per axis of a level of `dims` voxels.
    pub fn count_for(dims: [usize; 3]) -> [usize; 3] {
        block_count(dims).map(|c| c.div_ceil(GROUP))
    }

    /// The linear index of group `g`.
    #[inline]
    pub fn index(&self, g: [usize; 3]) -> usize {
        g[0] + self.count[0] * (g[1] + self.count[1] * g[2])
    }

    /// Errors unless these are ranges of a level of `dims`.
    pub fn check(&self, dims: [usize; 3]) -> crate::Result<()> {
        let n = self.count.iter().product::<usize>();
        if self.dims != dims
            || self.count != Ranges::count_for(dims)
            || [self.min.len(), self.max.len(), self.zero.len()] != [n; 3]
        {
            return Err(crate::Error::invalid(format!(
                "value ranges of a {:?} grid for a level of {dims:?}",
                self.dims
            )));
        }
        Ok(())
    }

    /// The groups' ranges of a volume in memory (any grid, even one no
    /// renderer takes), plane by plane as `RangeBuilder` finds them.
    pub fn of_volume(v: &Volume) -> crate::Result<Ranges> {
        let mut b = RangeBuilder::new(v.dims);
        let plane = v.dims[0] * v.dims[1];
        with_voxels!(&v.data, d => {
            for z in 0..v.dims[2] {
                b.plane(&d[z * plane..(z + 1) * plane])?;
            }
        });
        b.finish()
    }

    /// The groups' ranges from a level's blocks (the union of each group's).
    pub fn from_blocks(dims: [usize; 3], blocks: &Blocks) -> crate::Result<Ranges> {
        if blocks.count != block_count(dims) {
            return Err(crate::Error::invalid(format!(
                "blocks of {:?} for a level of {dims:?}",
                blocks.count
            )));
        }
        let count = Ranges::count_for(dims);
        let n = count.iter().product::<usize>();
        let mut r = Ranges {
            dims,
            count,
            min: vec![f32::INFINITY; n],
            max: vec![f32::NEG_INFINITY; n],
            zero: vec![true; n],
        };
        let c = blocks.count;
        for bz in 0..c[2] {
            for by in 0..c[1] {
                for bx in 0..c[0] {
                    let b = bx + c[0] * (by + c[1] * bz);
                    let g = r.index([bx, by, bz].map(|v| v / GROUP));
                    r.min[g] = r.min[g].min(blocks.min[b]);
                    r.max[g] = r.max[g].max(blocks.max[b]);
                    r.zero[g] &= blocks.zero[b];
                }
            }
        }
        Ok(r)
    }

    /// The stored form: a magic line, the dims (3 × u64), then per group
    /// min and max (f32) and the zero flag (u8), little-endian.
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.min.len();
        let mut out = Vec::with_capacity(RANGES_MAGIC.len() + 24 + 9 * n);
        out.extend_from_slice(RANGES_MAGIC);
        for d in self.dims {
            out.extend_from_slice(&(d as u64).to_le_bytes());
        }
        for i in 0..n {
            out.extend_from_slice(&self.min[i].to_le_bytes());
            out.extend_from_slice(&self.max[i].to_le_bytes());
            out.push(self.zero[i] as u8);
        }
        out
    }

    /// Reads `to_bytes`'s form for a level of `dims`; `path` names the file
    /// in errors. The length is checked before anything is allocated.
    pub fn from_bytes(
        path: &std::path::Path,
        bytes: &[u8],
        dims: [usize; 3],
    ) -> crate::Result<Ranges> {
        let bad = |m: &str| crate::Error::file(path, m.to_string());
        let rest = bytes
            .strip_prefix(RANGES_MAGIC)
            .ok_or_else(|| bad("not a voxray value-range file"))?;
        if rest.len() < 24 {
            return Err(bad("its header is cut short"));
        }
        let mut stored = [0usize; 3];
        for (a, d) in stored.iter_mut().enumerate() {
            let v = u64::from_le_bytes(rest[8 * a..8 * a + 8].try_into().expect("8 bytes"));
            *d = usize::try_from(v).map_err(|_| bad("a size does not fit"))?;
        }
        if stored != dims {
            return Err(bad(&format!(
                "holds the ranges of a {stored:?} grid, not of this level's {dims:?}"
            )));
        }
        let count = Ranges::count_for(dims);
        let n = count
            .iter()
            .try_fold(1usize, |a, &c| a.checked_mul(c))
            .filter(|n| n.checked_mul(9).is_some())
            .ok_or_else(|| bad("its sizes are too large"))?;
        let body = &rest[24..];
        if body.len() != 9 * n {
            return Err(bad(&format!(
                "holds {} bytes of ranges where {n} groups need {}",
                body.len(),
                9 * n
            )));
        }
        let f = |b: &[u8]| f32::from_le_bytes(b.try_into().expect("4 bytes"));
        let (mut min, mut max, mut zero) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for g in body.chunks_exact(9) {
            let (lo, hi) = (f(&g[0..4]), f(&g[4..8]));
            if lo.is_nan() || hi.is_nan() || lo > hi || g[8] > 1 {
                return Err(bad("holds a range that is not one"));
            }
            min.push(lo);
            max.push(hi);
            zero.push(g[8] == 1);
        }
        Ok(Ranges {
            dims,
            count,
            min,
            max,
            zero,
        })
    }
}

/// Builds a level's `Ranges` from its planes in order, holding only the
/// groups' running ranges: how a streaming writer stores them.
pub struct RangeBuilder {
    ranges: Ranges,
    next: usize,
}

impl RangeBuilder {
    /// For a level of `dims` voxels.
    pub fn new(dims: [usize; 3]) -> RangeBuilder {
        let count = Ranges::count_for(dims);
        let n = count.iter().product::<usize>();
        RangeBuilder {
            ranges: Ranges {
                dims,
                count,
                min: vec![f32::INFINITY; n],
                max: vec![f32::NEG_INFINITY; n],
                zero: vec![true; n],
            },
            next: 0,
        }
    }

    /// The groups (first, last) of an axis of `n` voxels whose voxels
    /// (cells plus apron: `32g − 1 ..= 32g + 33`) include voxel `v`.
    fn groups_of(v: usize, count: usize) -> (usize, usize) {
        let e = BLOCK * GROUP;
        let first = (v.saturating_sub(e + 1)).div_ceil(e);
        let last = ((v + 1) / e).min(count - 1);
        (first.min(last), last)
    }

    /// The next plane (z fastest-last: plane `z` of the level, x fastest).
    pub fn plane<T: Scalar>(&mut self, plane: &[T]) -> crate::Result<()> {
        let r = &mut self.ranges;
        let [nx, ny, nz] = r.dims;
        let z = self.next;
        if z >= nz || plane.len() != nx * ny {
            return Err(crate::Error::invalid(format!(
                "plane {z} of {} voxels for a level of {:?}",
                plane.len(),
                r.dims
            )));
        }
        self.next += 1;
        let c = r.count;
        // Per row: the range of each x group (its voxels 32g − 1 ..= 32g + 33,
        // as `groups_of` says, in one tight loop each); then into the row's y groups.
        let e = BLOCK * GROUP;
        let spans: Vec<(usize, usize)> = (0..c[0])
            .map(|g| {
                // The last group also takes the voxels past its span (`groups_of` clamps to it).
                let hi = if g + 1 == c[0] {
                    nx - 1
                } else {
                    (e * g + e + 1).min(nx - 1)
                };
                ((e * g).saturating_sub(1).min(hi), hi)
            })
            .collect();
        let mut row = vec![(f32::INFINITY, f32::NEG_INFINITY, true); c[0]];
        let mut acc = vec![(f32::INFINITY, f32::NEG_INFINITY, true); c[0] * c[1]];
        for y in 0..ny {
            let voxels = &plane[y * nx..(y + 1) * nx];
            for (r, &(lo, hi)) in row.iter_mut().zip(&spans) {
                let (mut min, mut max, mut nan) = (f32::INFINITY, f32::NEG_INFINITY, false);
                for v in &voxels[lo..=hi] {
                    let v = v.to_f32();
                    // NaN takes no part in the range (as f32::min), but is not zero.
                    min = if v < min { v } else { min };
                    max = if v > max { v } else { max };
                    nan |= v.is_nan();
                }
                // All zero: the range is 0..0 (-0.0 counts as zero, as `v == 0.0` does).
                *r = (min, max, !nan && min == 0.0 && max == 0.0);
            }
            let (h0, h1) = Self::groups_of(y, c[1]);
            for gy in h0..=h1 {
                for (gx, e) in row.iter().enumerate() {
                    let a = &mut acc[gx + c[0] * gy];
                    a.0 = a.0.min(e.0);
                    a.1 = a.1.max(e.1);
                    a.2 &= e.2;
                }
            }
        }
        let (k0, k1) = Self::groups_of(z, c[2]);
        for gz in k0..=k1 {
            for (i, a) in acc.iter().enumerate() {
                let g = i + c[0] * c[1] * gz;
                r.min[g] = r.min[g].min(a.0);
                r.max[g] = r.max[g].max(a.1);
                r.zero[g] &= a.2;
            }
        }
        Ok(())
    }

    /// The ranges, once every plane has come.
    pub fn finish(self) -> crate::Result<Ranges> {
        if self.next != self.ranges.dims[2] {
            return Err(crate::Error::invalid(format!(
                "{} planes of a level of {:?}",
                self.next, self.ranges.dims
            )));
        }
        Ok(self.ranges)
    }
}

/// The fuzz target's entry: `data` as a stored ranges file for the level
/// its own header names (each size clamped to 4096, so that the body's
/// length check, not the sizes, decides). The number of groups read.
pub fn fuzz_ranges(data: &[u8]) -> crate::Result<usize> {
    let dims = [0, 1, 2].map(|a| {
        let at = RANGES_MAGIC.len() + 8 * a;
        data.get(at..at + 8).map_or(1, |b| {
            u64::from_le_bytes(b.try_into().expect("8 bytes")).clamp(1, 4096) as usize
        })
    });
    Ranges::from_bytes(std::path::Path::new("fuzz.ranges"), data, dims).map(|r| r.min.len())
}

#[cfg(test)]
mod tests {
    use super::verdict_radii;

    /// `verdict_radii` against its definition, block by block, on masks of
    /// every density (runs, speckle, one verdict only) and odd grid sizes.
    #[test]
    fn verdict_radii_are_the_distance_to_the_other_verdict() {
        let mut seed = 0x9e37_79b9_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for (count, density, cap) in [
            ([7, 5, 3], 50, 8),
            ([16, 9, 11], 3, 8),
            ([16, 9, 11], 97, 8),
            ([1, 13, 6], 20, 4),
            ([12, 12, 12], 0, 8),
            ([12, 1, 1], 30, 1),
        ] {
            let [nx, ny, nz] = count;
            let mask: Vec<bool> = (0..nx * ny * nz).map(|_| next() % 100 < density).collect();
            let radii = verdict_radii(count, &mask, cap);
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let i = x + nx * (y + ny * z);
                        let mut want = cap as usize;
                        for (j, &m) in mask.iter().enumerate() {
                            if m != mask[i] {
                                let (cx, cy, cz) = (j % nx, (j / nx) % ny, j / (nx * ny));
                                let d = x.abs_diff(cx).max(y.abs_diff(cy)).max(z.abs_diff(cz));
                                want = want.min(d);
                            }
                        }
                        assert_eq!(
                            radii[i] as usize, want,
                            "block {x},{y},{z} of {count:?}, cap {cap}"
                        );
                    }
                }
            }
        }
    }
}
