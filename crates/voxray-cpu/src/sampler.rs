//! Reading the volume at a point given in voxel-index coordinates (voxel
//! (i, j, k) at (i, j, k)), nearest or trilinear, clamped to the grid.

use voxray_core::volume::MAX_AXIS;
use voxray_core::{Scalar, Vec3};

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Reads the volume at a point in voxel-index coordinates (`Grid`, nearest or trilinear).
pub trait Sampler: Sync {
    /// The value at `p` (voxel-index coordinates, clamped to the grid), in data units.
    fn sample(&self, p: Vec3) -> f32;
    /// The same value for a point already in the sampler's own form.
    #[inline(always)]
    fn sample_at(&self, p: Point) -> f32 {
        self.sample(p.vec3())
    }
    /// The gradient at `p` in data units per world unit (`inv_spacing` = 1 /
    /// spacing): the shading normal's direction.
    #[inline(always)]
    fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        central_differences(self, p, inv_spacing)
    }
}

/// A point in index space in the form the samplers take fastest: an SSE
/// vector (x, y, z, 0) on x86-64, a `Vec3` elsewhere.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    #[cfg(target_arch = "x86_64")]
    v: __m128,
    #[cfg(not(target_arch = "x86_64"))]
    v: Vec3,
}

impl Point {
    /// `p` in the samplers' form.
    #[inline(always)]
    pub fn new(p: Vec3) -> Point {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            Point {
                v: _mm_set_ps(0.0, p.z, p.y, p.x),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Point { v: p }
    }
    /// The point as a `Vec3`.
    #[inline(always)]
    pub fn vec3(self) -> Vec3 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            let mut a = [0.0f32; 4];
            _mm_storeu_ps(a.as_mut_ptr(), self.v);
            Vec3::new(a[0], a[1], a[2])
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.v
    }
    /// `base + step · k`, each component as `Vec3` arithmetic computes it (same bits).
    #[inline(always)]
    pub fn along(base: Point, step: Point, k: f32) -> Point {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            Point {
                v: _mm_add_ps(base.v, _mm_mul_ps(step.v, _mm_set1_ps(k))),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Point {
            v: base.v + step.v * k,
        }
    }
}

/// A typed view of the voxels. `LINEAR` picks trilinear over nearest at
/// compile time so the per-sample loop has no branch for it.
pub struct Grid<'a, T, const LINEAR: bool> {
    /// `max` and the largest lower cell corner plus one half (see
    /// `sample_sse`) as vectors.
    #[cfg(target_arch = "x86_64")]
    max_v: __m128,
    #[cfg(target_arch = "x86_64")]
    limit_v: __m128,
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
    /// The same as indices, for the integer clamp of the SSE path.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    max_cell_u: [usize; 3],
}

impl<'a, T: CellLoad, const LINEAR: bool> Grid<'a, T, LINEAR> {
    /// Errors unless `dims` are 2 to `MAX_AXIS` along each axis and their
    /// product (checked) is `data`'s length: what makes every load in bounds.
    pub fn new(data: &'a [T], dims: [usize; 3]) -> voxray_core::Result<Self> {
        let count = dims[0]
            .checked_mul(dims[1])
            .and_then(|n| n.checked_mul(dims[2]));
        if dims.iter().any(|&d| !(2..=MAX_AXIS).contains(&d)) || count != Some(data.len()) {
            return Err(voxray_core::Error::invalid(format!(
                "cannot sample {}×{}×{} voxels from {} values: each axis needs 2 to {MAX_AXIS} voxels and the counts must match",
                dims[0],
                dims[1],
                dims[2],
                data.len()
            )));
        }
        // Every index below fits i32 (dims ≤ 2^21 per axis), and n − 1.5 is
        // exact in f32 for such n.
        Ok(Grid {
            data,
            dims,
            sy: dims[0],
            sz: dims[0] * dims[1],
            max: dims.map(|d| (d - 1) as f32),
            max_cell: dims.map(|d| (d - 2) as i32),
            // SAFETY: SSE2 is part of x86-64.
            #[cfg(target_arch = "x86_64")]
            max_v: unsafe {
                _mm_set_ps(
                    0.0,
                    (dims[2] - 1) as f32,
                    (dims[1] - 1) as f32,
                    (dims[0] - 1) as f32,
                )
            },
            #[cfg(target_arch = "x86_64")]
            limit_v: unsafe {
                _mm_set_ps(
                    0.0,
                    dims[2] as f32 - 1.5,
                    dims[1] as f32 - 1.5,
                    dims[0] as f32 - 1.5,
                )
            },
            max_cell_u: dims.map(|d| d - 2),
        })
    }

    #[inline(always)]
    fn at(&self, i: usize) -> f32 {
        // SAFETY: every index passed here is built from coordinates clamped
        // to [0, dims − 1] (see `sample`), so it lies inside `data`.
        unsafe { self.data.get_unchecked(i).to_f32() }
    }
}

impl<T: CellLoad, const LINEAR: bool> Sampler for Grid<'_, T, LINEAR> {
    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        #[cfg(target_arch = "x86_64")]
        if LINEAR {
            return self.sample_sse(p);
        }
        self.sample_scalar(p)
    }
    #[inline(always)]
    fn sample_at(&self, p: Point) -> f32 {
        #[cfg(target_arch = "x86_64")]
        if LINEAR {
            return self.sample_sse_v(p.v);
        }
        self.sample_scalar(p.vec3())
    }
    #[inline(always)]
    fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        if LINEAR {
            self.gradient_linear(p, inv_spacing)
        } else {
            central_differences(self, p, inv_spacing)
        }
    }
}

impl<T: CellLoad, const LINEAR: bool> Grid<'_, T, LINEAR> {
    /// Trilinear interpolation in the cell whose lower corner is voxel `b`
    /// (linear index), at fractions `f`: the operations of `sample_scalar`.
    #[inline(always)]
    fn cell(&self, b: usize, f: [f32; 3]) -> f32 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: callers pass the lower corner of a cell inside the grid.
        unsafe {
            self.cell_sse(b, _mm_set1_ps(f[0]), _mm_set1_ps(f[1]), f[2])
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let (sy, sz) = (self.sy, self.sz);
            let c00 = self.at(b) + (self.at(b + 1) - self.at(b)) * f[0];
            let c10 = self.at(b + sy) + (self.at(b + sy + 1) - self.at(b + sy)) * f[0];
            let c01 = self.at(b + sz) + (self.at(b + sz + 1) - self.at(b + sz)) * f[0];
            let c11 =
                self.at(b + sz + sy) + (self.at(b + sz + sy + 1) - self.at(b + sz + sy)) * f[0];
            let c0 = c00 + (c10 - c00) * f[1];
            let c1 = c01 + (c11 - c01) * f[1];
            c0 + (c1 - c0) * f[2]
        }
    }

    /// The gradient of the trilinear field by central differences one voxel
    /// each way: the neighbouring cells at the sample's own fractions, which in
    /// the interior is exactly f(p ± e) − the same six values, read with six
    /// cell loads instead of six full samples. At the border the neighbour
    /// cell is clamped and the difference becomes one-sided.
    #[inline(always)]
    fn gradient_linear(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        let c = [
            clamp(p.x, self.max[0]),
            clamp(p.y, self.max[1]),
            clamp(p.z, self.max[2]),
        ];
        let i = [0, 1, 2].map(|a| floor_i32(c[a]).min(self.max_cell[a]));
        let f = [0, 1, 2].map(|a| c[a] - i[a] as f32);
        let b = i[0] as usize + i[1] as usize * self.sy + i[2] as usize * self.sz;
        let strides = [1, self.sy, self.sz];
        let inv = [inv_spacing.x, inv_spacing.y, inv_spacing.z];
        let g = [0, 1, 2].map(|a| {
            let (down, up) = ((i[a] > 0) as usize, (i[a] < self.max_cell[a]) as usize);
            if down + up == 0 {
                return 0.0; // two voxels along this axis: one cell, no neighbour
            }
            let hi = self.cell(b + up * strides[a], f);
            let lo = self.cell(b - down * strides[a], f);
            (hi - lo) * inv[a] / (down + up) as f32
        });
        Vec3::new(g[0], g[1], g[2])
    }
}

impl<T: CellLoad, const LINEAR: bool> Grid<'_, T, LINEAR> {
    /// The definition of both samplers, one value at a time. On x86-64 the
    /// trilinear case runs as `sample_sse`, which gives the same bits.
    #[inline(always)]
    pub fn sample_scalar(&self, p: Vec3) -> f32 {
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
            self.at(ix.min(self.dims[0] - 1)
                + iy.min(self.dims[1] - 1) * self.sy
                + iz.min(self.dims[2] - 1) * self.sz)
        }
    }
}

impl<T: CellLoad, const LINEAR: bool> Grid<'_, T, LINEAR> {
    /// Trilinear sampling with SSE2 (every x86-64 has it): the same operations
    /// in the same order as `sample_scalar`, four lanes at a time, so the same
    /// result to the bit. The lower corner is floor(min(x, n − 1.5)), which
    /// equals min(floor(x), n − 2) for x in [0, n − 1].
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub fn sample_sse(&self, p: Vec3) -> f32 {
        self.sample_sse_v(Point::new(p).v)
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn sample_sse_v(&self, pv: __m128) -> f32 {
        // SAFETY: SSE2 is part of x86-64; the corner index is clamped into the
        // grid exactly as in `sample_scalar`, so every load is inside `data`.
        unsafe {
            let c = _mm_min_ps(_mm_max_ps(pv, _mm_setzero_ps()), self.max_v);
            let corner = _mm_cvttps_epi32(_mm_min_ps(c, self.limit_v));
            let f = _mm_sub_ps(c, _mm_cvtepi32_ps(corner));
            // The corner is in range by the float clamp above; clamping the
            // integers too makes every load in bounds whatever the float
            // rounding (the loads' safety does not rest on it).
            let ix = (_mm_cvtsi128_si32(corner) as u32 as usize).min(self.max_cell_u[0]);
            let iy = (_mm_cvtsi128_si32(_mm_shuffle_epi32(corner, 0x55)) as u32 as usize)
                .min(self.max_cell_u[1]);
            let iz = (_mm_cvtsi128_si32(_mm_shuffle_epi32(corner, 0xAA)) as u32 as usize)
                .min(self.max_cell_u[2]);
            let b = ix + iy * self.sy + iz * self.sz;
            self.cell_sse(
                b,
                _mm_shuffle_ps(f, f, 0x00),
                _mm_shuffle_ps(f, f, 0x55),
                _mm_cvtss_f32(_mm_shuffle_ps(f, f, 0xAA)),
            )
        }
    }

    /// The interpolation of one cell (lower corner `b`) with the fractions
    /// broadcast in `fx`, `fy`, and `fz`: `sample_scalar`'s operations.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn cell_sse(&self, b: usize, fx: __m128, fy: __m128, fz: f32) -> f32 {
        // lo = [c000, c010, c001, c011], hi = [c100, c110, c101, c111]
        let (lo, hi) = T::corners(self.data.as_ptr().add(b), self.sy, self.sz);
        let v = _mm_add_ps(lo, _mm_mul_ps(_mm_sub_ps(hi, lo), fx)); // [c00, c10, c01, c11]
        let a = _mm_shuffle_ps(v, v, 0b10_00_10_00); // [c00, c01, ..]
        let bb = _mm_shuffle_ps(v, v, 0b11_01_11_01); // [c10, c11, ..]
        let w = _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(bb, a), fy)); // [c0, c1, ..]
        let c0 = _mm_cvtss_f32(w);
        let c1 = _mm_cvtss_f32(_mm_shuffle_ps(w, w, 0x55));
        c0 + (c1 - c0) * fz
    }
}

/// A voxel type whose eight cell corners can be loaded as two SSE vectors.
pub trait CellLoad: Scalar {
    /// The corners of the cell at `p` (its lower corner) as lo = [c000, c010,
    /// c001, c011] and hi = [c100, c110, c101, c111], with y stride `sy` and z
    /// stride `sz`.
    ///
    /// # Safety
    /// `p`, `p + 1`, `p + sy (+1)`, `p + sz (+1)` and `p + sz + sy (+1)` must be in bounds.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn corners(p: *const Self, sy: usize, sz: usize) -> (__m128, __m128) {
        let at = |i: usize| (*p.add(i)).to_f32();
        (
            _mm_set_ps(at(sz + sy), at(sz), at(sy), at(0)),
            _mm_set_ps(at(sz + sy + 1), at(sz + 1), at(sy + 1), at(1)),
        )
    }
}

impl CellLoad for i8 {}
impl CellLoad for i32 {}
impl CellLoad for u32 {}
impl CellLoad for f32 {}
impl CellLoad for f64 {}

impl CellLoad for u8 {
    /// Four 2-byte loads (each an x pair), widened in the vector unit.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn corners(p: *const u8, sy: usize, sz: usize) -> (__m128, __m128) {
        let pair = |i: usize| (p.add(i) as *const u16).read_unaligned() as u64;
        let packed = pair(0) | pair(sy) << 16 | pair(sz) << 32 | pair(sz + sy) << 48;
        // 8 bytes → 8 u16 → 4 lanes of (low, high) pairs.
        let w = _mm_unpacklo_epi8(_mm_cvtsi64_si128(packed as i64), _mm_setzero_si128());
        let lo = _mm_and_si128(w, _mm_set1_epi32(0xFFFF));
        let hi = _mm_srli_epi32(w, 16);
        (_mm_cvtepi32_ps(lo), _mm_cvtepi32_ps(hi))
    }
}

/// Four 4-byte loads (each an x pair) for 16-bit types.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn pairs16(p: *const u8, sy: usize, sz: usize) -> __m128i {
    let pair = |i: usize| (p.add(2 * i) as *const i32).read_unaligned();
    _mm_set_epi32(pair(sz + sy), pair(sz), pair(sy), pair(0))
}

impl CellLoad for u16 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn corners(p: *const u16, sy: usize, sz: usize) -> (__m128, __m128) {
        let w = pairs16(p as *const u8, sy, sz);
        let lo = _mm_and_si128(w, _mm_set1_epi32(0xFFFF));
        let hi = _mm_srli_epi32(w, 16);
        (_mm_cvtepi32_ps(lo), _mm_cvtepi32_ps(hi))
    }
}

impl CellLoad for i16 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn corners(p: *const i16, sy: usize, sz: usize) -> (__m128, __m128) {
        let w = pairs16(p as *const u8, sy, sz);
        let lo = _mm_srai_epi32(_mm_slli_epi32(w, 16), 16);
        let hi = _mm_srai_epi32(w, 16);
        (_mm_cvtepi32_ps(lo), _mm_cvtepi32_ps(hi))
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

/// floor of `v` clamped to [0, 2^24] (NaN → 0): a max, a min and one
/// conversion instruction. Callers pass clamped coordinates, for which the
/// extra clamp changes nothing; it makes the conversion defined for any input.
#[inline(always)]
pub fn floor_i32(v: f32) -> i32 {
    let v = clamp(v, 16_777_216.0);
    // SAFETY: v is finite and in [0, 2^24] here, so the conversion is defined.
    unsafe { v.to_int_unchecked::<i32>() }
}

/// `floor_i32` as an index.
#[inline(always)]
pub fn floor_index(v: f32) -> usize {
    floor_i32(v) as usize
}

/// Central differences one voxel each way of the sampled field, in data
/// units per world unit (the nearest sampler's gradient).
#[inline(always)]
pub fn central_differences<S: Sampler + ?Sized>(s: &S, p: Vec3, inv_spacing: Vec3) -> Vec3 {
    let dx = Vec3::new(1.0, 0.0, 0.0);
    let dy = Vec3::new(0.0, 1.0, 0.0);
    let dz = Vec3::new(0.0, 0.0, 1.0);
    Vec3::new(
        (s.sample(p + dx) - s.sample(p - dx)) * (0.5 * inv_spacing.x),
        (s.sample(p + dy) - s.sample(p - dy)) * (0.5 * inv_spacing.y),
        (s.sample(p + dz) - s.sample(p - dz)) * (0.5 * inv_spacing.z),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SSE path gives the scalar definition's bits, for every type.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn sse_sampling_matches_scalar_bit_for_bit() {
        fn check<T: CellLoad>(make: impl Fn(usize) -> T) {
            let dims = [7, 5, 6];
            let v: Vec<T> = (0..7 * 5 * 6).map(|i| make(i)).collect();
            let g: Grid<T, true> = Grid::new(&v, dims).unwrap();
            let mut s = 12345u32;
            for _ in 0..20000 {
                let mut r = || {
                    s ^= s << 13;
                    s ^= s >> 17;
                    s ^= s << 5;
                    (s % 10000) as f32 / 10000.0 * 8.0 - 0.5
                };
                let p = Vec3::new(r(), r() * 0.7, r() * 0.8);
                assert_eq!(
                    g.sample_sse(p).to_bits(),
                    g.sample_scalar(p).to_bits(),
                    "{p:?}"
                );
            }
            for p in [
                Vec3::new(6.0, 4.0, 5.0),
                Vec3::ZERO,
                Vec3::new(f32::NAN, 1.0, 1.0),
                Vec3::new(5.5, 3.5, 4.5),
            ] {
                assert_eq!(
                    g.sample_sse(p).to_bits(),
                    g.sample_scalar(p).to_bits(),
                    "{p:?}"
                );
            }
        }
        check(|i| (i * 37 % 256) as u8);
        check(|i| ((i * 37 % 256) as i8).wrapping_sub(100));
        check(|i| (i * 4099 % 65536) as u16);
        check(|i| ((i * 4099 % 65536) as i16).wrapping_sub(30000));
        check(|i| (i * 40999) as u32);
        check(|i| ((i * 40999) as i32).wrapping_sub(1_000_000));
        check(|i| (i as f32 * 0.37).sin() * 1000.0);
        check(|i| (i as f64 * 0.37).cos() * 1e6);
    }

    #[test]
    fn gradient_is_central_differences_inside_and_one_sided_at_the_border() {
        let dims = [6, 7, 8];
        let f =
            |i: usize, j: usize, k: usize| (i * i) as f32 + 3.0 * j as f32 - 0.5 * (k * k) as f32;
        let mut v = Vec::new();
        for k in 0..8 {
            for j in 0..7 {
                for i in 0..6 {
                    v.push(f(i, j, k));
                }
            }
        }
        let g: Grid<f32, true> = Grid::new(&v, dims).unwrap();
        let inv = Vec3::new(1.0, 0.5, 0.25);
        for p in [
            Vec3::new(2.3, 3.7, 4.1),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(3.99, 4.5, 5.5),
        ] {
            let a = g.gradient(p, inv);
            let b = central_differences(&g, p, inv);
            assert!((a - b).length() < 1e-4, "{p:?}: {a:?} vs {b:?}");
        }
        // At x = 0 the difference is one-sided: (f(1) − f(0)) / 1 along x.
        let a = g.gradient(Vec3::new(0.0, 3.0, 3.0), Vec3::splat(1.0));
        assert!(
            (a.x - 1.0).abs() < 1e-5 && (a.y - 3.0).abs() < 1e-5,
            "{a:?}"
        );
    }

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
        let g: Grid<f32, true> = Grid::new(&v, dims).unwrap();
        let p = Vec3::new(1.25, 2.5, 3.75);
        assert!((g.sample(p) - (1.25 + 25.0 + 375.0)).abs() < 1e-3);
        // Clamped outside, exact at the far corner.
        assert_eq!(g.sample(Vec3::new(9.0, 9.0, 9.0)), 2.0 + 30.0 + 400.0);
        assert_eq!(g.sample(Vec3::new(-1.0, -1.0, -1.0)), 0.0);
        let n: Grid<f32, false> = Grid::new(&v, dims).unwrap();
        assert_eq!(n.sample(Vec3::new(1.49, 2.5, 3.2)), 1.0 + 30.0 + 300.0);
    }

    /// Any input, NaN and infinities included, converts without undefined
    /// behaviour (Miri or a debug build would flag `to_int_unchecked` misuse).
    #[test]
    fn floor_is_defined_for_every_input() {
        for (v, want) in [
            (f32::NAN, 0),
            (f32::INFINITY, 16_777_216),
            (f32::NEG_INFINITY, 0),
            (-1e30, 0),
            (1e30, 16_777_216),
            (2.7, 2),
            (-0.5, 0),
        ] {
            assert_eq!(floor_i32(v), want, "{v}");
        }
        assert_eq!(floor_index(f32::NAN), 0);
    }

    #[test]
    fn grids_that_would_read_out_of_bounds_are_refused() {
        let v = vec![0u8; 8];
        assert!(Grid::<u8, true>::new(&v, [2, 2, 2]).is_ok());
        assert!(
            Grid::<u8, true>::new(&v, [2, 2, 3]).is_err(),
            "too few values"
        );
        assert!(
            Grid::<u8, true>::new(&v, [8, 1, 1]).is_err(),
            "an axis of 1"
        );
        assert!(
            Grid::<u8, true>::new(&v, [usize::MAX, 2, 2]).is_err(),
            "overflowing product"
        );
        let big = vec![0u8; (MAX_AXIS + 1) * 4];
        assert!(
            Grid::<u8, true>::new(&big, [MAX_AXIS + 1, 2, 2]).is_err(),
            "axis too long"
        );
    }

    /// The longest axis voxels allow: samples at and past the far end stay in
    /// the buffer and agree with the scalar definition (an f32 clamp alone
    /// rounded n − 1.5 up to n − 1 past 2^23 and read one value too far).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_longest_axis_samples_in_bounds() {
        let n = MAX_AXIS;
        let v: Vec<u8> = (0..n * 4).map(|i| (i % 251) as u8).collect();
        let g: Grid<u8, true> = Grid::new(&v, [n, 2, 2]).unwrap();
        let far = (n - 1) as f32;
        for x in [
            far,
            far - 0.25,
            far - 0.5,
            far - 1.0,
            far + 10.0,
            f32::INFINITY,
            f32::NAN,
        ] {
            for p in [Vec3::new(x, 0.5, 0.5), Vec3::new(x, 1.0, 1.0)] {
                assert_eq!(
                    g.sample_sse(p).to_bits(),
                    g.sample_scalar(p).to_bits(),
                    "{p:?}"
                );
            }
        }
        assert_eq!(g.sample(Vec3::new(far, 1.0, 1.0)), v[n * 4 - 1] as f32);
    }
}
