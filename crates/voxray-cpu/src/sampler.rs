//! Reading the volume at a point given in voxel-index coordinates (voxel
//! (i, j, k) at (i, j, k)), nearest or trilinear, clamped to the grid.

use voxray_core::{Scalar, Vec3};

pub trait Sampler: Sync {
    fn sample(&self, p: Vec3) -> f32;
}

/// A typed view of the voxels. `LINEAR` picks trilinear over nearest at
/// compile time so the per-sample loop has no branch for it.
pub struct Grid<'a, T, const LINEAR: bool> {
    data: &'a [T],
    dims: [usize; 3],
    /// Strides of y and z.
    sy: usize,
    sz: usize,
    /// Largest index coordinate per axis (dims − 1).
    max: [f32; 3],
    /// Largest lower cell corner per axis (dims − 2). i32, so that the
    /// fraction's int-to-float conversion is one instruction (usize's is not).
    max_cell: [i32; 3],
}

impl<'a, T: Scalar, const LINEAR: bool> Grid<'a, T, LINEAR> {
    /// `dims` must be at least 2 along each axis and match `data` (the
    /// renderer checks both before it builds a grid).
    pub fn new(data: &'a [T], dims: [usize; 3]) -> Self {
        assert!(dims.iter().all(|&d| d >= 2) && data.len() == dims[0] * dims[1] * dims[2]);
        Grid {
            data,
            dims,
            sy: dims[0],
            sz: dims[0] * dims[1],
            max: dims.map(|d| (d - 1) as f32),
            max_cell: dims.map(|d| (d - 2) as i32),
        }
    }

    #[inline(always)]
    fn at(&self, i: usize) -> f32 {
        // SAFETY: every index passed here is built from coordinates clamped
        // to [0, dims − 1] (see `sample`), so it lies inside `data`.
        unsafe { self.data.get_unchecked(i).to_f32() }
    }
}

impl<T: Scalar, const LINEAR: bool> Sampler for Grid<'_, T, LINEAR> {
    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        let x = clamp(p.x, self.max[0]);
        let y = clamp(p.y, self.max[1]);
        let z = clamp(p.z, self.max[2]);
        if LINEAR {
            // The cell's lower corner, kept one below the last voxel so the
            // upper corner exists; the fraction then reaches 1 at the far face.
            let ix = floor_i32(x).min(self.max_cell[0]);
            let iy = floor_i32(y).min(self.max_cell[1]);
            let iz = floor_i32(z).min(self.max_cell[2]);
            let (fx, fy, fz) = (x - ix as f32, y - iy as f32, z - iz as f32);
            let b = ix as usize + iy as usize * self.sy + iz as usize * self.sz;
            let (sy, sz) = (self.sy, self.sz);
            let c000 = self.at(b);
            let c100 = self.at(b + 1);
            let c010 = self.at(b + sy);
            let c110 = self.at(b + sy + 1);
            let c001 = self.at(b + sz);
            let c101 = self.at(b + sz + 1);
            let c011 = self.at(b + sz + sy);
            let c111 = self.at(b + sz + sy + 1);
            let c00 = c000 + (c100 - c000) * fx;
            let c10 = c010 + (c110 - c010) * fx;
            let c01 = c001 + (c101 - c001) * fx;
            let c11 = c011 + (c111 - c011) * fx;
            let c0 = c00 + (c10 - c00) * fy;
            let c1 = c01 + (c11 - c01) * fy;
            c0 + (c1 - c0) * fz
        } else {
            // Round half up: the voxel whose centre is nearest.
            let ix = floor_index(x + 0.5);
            let iy = floor_index(y + 0.5);
            let iz = floor_index(z + 0.5);
            self.at(ix.min(self.dims[0] - 1) + iy.min(self.dims[1] - 1) * self.sy + iz.min(self.dims[2] - 1) * self.sz)
        }
    }
}

/// `v` clamped to [0, hi]; NaN becomes 0. Written as comparisons so it
/// compiles to one max and one min instruction.
#[inline(always)]
pub fn clamp(v: f32, hi: f32) -> f32 {
    let v = if v > 0.0 { v } else { 0.0 };
    if v < hi {
        v
    } else {
        hi
    }
}

/// floor of a value already clamped to [0, 2^24]: one conversion instruction.
#[inline(always)]
pub fn floor_i32(v: f32) -> i32 {
    debug_assert!((0.0..=16_777_216.0).contains(&v));
    // SAFETY: callers pass values clamped to [0, dims], finite and far below i32::MAX.
    unsafe { v.to_int_unchecked::<i32>() }
}

#[inline(always)]
pub fn floor_index(v: f32) -> usize {
    floor_i32(v) as usize
}

/// Central differences one voxel each way, in data units per world unit:
/// the gradient whose direction is the shading normal.
#[inline(always)]
pub fn gradient<S: Sampler>(s: &S, p: Vec3, inv_two_spacing: Vec3) -> Vec3 {
    let dx = Vec3::new(1.0, 0.0, 0.0);
    let dy = Vec3::new(0.0, 1.0, 0.0);
    let dz = Vec3::new(0.0, 0.0, 1.0);
    Vec3::new(
        (s.sample(p + dx) - s.sample(p - dx)) * inv_two_spacing.x,
        (s.sample(p + dy) - s.sample(p - dy)) * inv_two_spacing.y,
        (s.sample(p + dz) - s.sample(p - dz)) * inv_two_spacing.z,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trilinear_reproduces_a_linear_field() {
        let dims = [3, 4, 5];
        let mut v = Vec::new();
        for k in 0..5 {
            for j in 0..4 {
                for i in 0..3 {
                    v.push((i + 10 * j + 100 * k) as f32);
                }
            }
        }
        let g: Grid<f32, true> = Grid::new(&v, dims);
        let p = Vec3::new(1.25, 2.5, 3.75);
        assert!((g.sample(p) - (1.25 + 25.0 + 375.0)).abs() < 1e-3);
        // Clamped outside, exact at the far corner.
        assert_eq!(g.sample(Vec3::new(9.0, 9.0, 9.0)), 2.0 + 30.0 + 400.0);
        assert_eq!(g.sample(Vec3::new(-1.0, -1.0, -1.0)), 0.0);
        let n: Grid<f32, false> = Grid::new(&v, dims);
        assert_eq!(n.sample(Vec3::new(1.49, 2.5, 3.2)), 1.0 + 30.0 + 300.0);
    }
}
