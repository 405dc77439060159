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
        let count = dims.map(|d| (d.max(2) - 1).div_ceil(BLOCK));
        let per_slab: Vec<Vec<(f32, f32, bool)>> = with_voxels!(&volume.data, v => {
            (0..count[2]).into_par_iter().map(|bz| slab_ranges(v, dims, count, bz)).collect()
        });
        Ok(Blocks::assemble(count, volume.scalar_type(), per_slab))
    }

    /// The blocks of one level of a bricked volume, from its bricks (`bricks[id]`
    /// for every brick of `grid`): the same ranges `new` finds in the dense
    /// level, since each block's cells and apron lie in its brick.
    pub fn from_bricks(
        grid: &crate::bricks::BrickGrid,
        scalar_type: ScalarType,
        bricks: &[std::sync::Arc<crate::bricks::Brick>],
    ) -> crate::Result<Blocks> {
        let dims = grid.dims;
        crate::volume::check_dims("bricked volume", dims)?;
        if bricks.len() != grid.len() || bricks.iter().any(|b| b.data.len() != grid.stored()) {
            return Err(crate::Error::invalid(format!(
                "{} bricks of {} voxels for a grid of {} bricks of {}",
                bricks.len(),
                bricks.first().map_or(0, |b| b.data.len()),
                grid.len(),
                grid.stored()
            )));
        }
        let count = dims.map(|d| (d.max(2) - 1).div_ceil(BLOCK));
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
                        let brick = &bricks[grid.id(b)];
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
    let span = |b: usize, axis: usize| block_span(b, dims[axis]);
    let mut out = Vec::with_capacity(count[0] * count[1]);
    let (z0, z1) = span(bz, 2);
    for by in 0..count[1] {
        let (y0, y1) = span(by, 1);
        for bx in 0..count[0] {
            let (x0, x1) = span(bx, 0);
            let (mut lo, mut hi, mut zero) = (f32::INFINITY, f32::NEG_INFINITY, true);
            for z in z0..=z1 {
                for y in y0..=y1 {
                    let row = (z * dims[1] + y) * dims[0];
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
