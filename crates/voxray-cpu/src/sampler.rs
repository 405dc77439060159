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
    /// Eight samples of a ray at once, at `base + dp·(k + i)` for i in
    /// 0..8, each with the bits `sample_at(Point::along(base, dp, k + i))`
    /// gives; None where there is no wide path (or not for these points),
    /// and the caller takes them one at a time.
    #[inline(always)]
    fn sample8(&self, _base: Point, _dp: Point, _k: u32) -> Option<[f32; 8]> {
        None
    }
    /// `gradient` at the same eight points as `sample8`, each with the bits
    /// `gradient(Point::along(base, dp, k + i).vec3(), inv_spacing)` gives,
    /// as the eight x, y and z components (lane i of each is point i's);
    /// None where there is no wide path (or not for these points).
    #[inline(always)]
    fn gradient8(
        &self,
        _base: Point,
        _dp: Point,
        _k: u32,
        _inv_spacing: Vec3,
    ) -> Option<[[f32; 8]; 3]> {
        None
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
    /// Whether `sample8` runs (AVX2 here, a voxel type it can gather, and
    /// every index within i32).
    wide: bool,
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
            wide: false,
        })
    }

    /// Turns the eight-wide path (`Sampler::sample8`) on where this CPU and
    /// voxel type have it; off gives the same bits, one sample at a time.
    pub fn with_wide(mut self, on: bool) -> Self {
        self.wide =
            on && T::GATHER != Gather::None && self.data.len() < (i32::MAX as usize) / 2 && {
                #[cfg(target_arch = "x86_64")]
                {
                    std::arch::is_x86_feature_detected!("avx2")
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    false
                }
            };
        self
    }

    /// Whether `sample8` runs.
    pub fn wide(&self) -> bool {
        self.wide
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
    fn sample8(&self, base: Point, dp: Point, k: u32) -> Option<[f32; 8]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR && self.wide {
            // SAFETY: `wide` is set only where the CPU has AVX2 (`with_wide`).
            return unsafe { self.sample8_avx2(base.v, dp.v, k, [0.0; 3]) };
        }
        let _ = (base, dp, k);
        None
    }
    #[inline(always)]
    fn gradient8(
        &self,
        base: Point,
        dp: Point,
        k: u32,
        inv_spacing: Vec3,
    ) -> Option<[[f32; 8]; 3]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR && self.wide {
            // SAFETY: `wide` is set only where the CPU has AVX2 (`with_wide`).
            return unsafe { self.gradient8_avx2(base.v, dp.v, k, inv_spacing, [0.0; 3]) };
        }
        let _ = (base, dp, k, inv_spacing);
        None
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

impl<T: CellLoad, const LINEAR: bool> Grid<'_, T, LINEAR> {
    /// `sample_sse_v` for eight points at once, lane by lane the same
    /// operations in the same order (no fused multiply-add), so the same
    /// bits; the corners come by AVX2 gathers, two voxels (an x pair) a
    /// lane. None when a gather could read past the data's end (the 8-bit
    /// types read two bytes past the pair; in the last cells of a volume).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn sample8_avx2(
        &self,
        base: __m128,
        dp: __m128,
        k: u32,
        origin: [f32; 3],
    ) -> Option<[f32; 8]> {
        let c = self.points8(base, dp, k, origin);
        let mut limit = [0.0f32; 4];
        _mm_storeu_ps(limit.as_mut_ptr(), self.limit_v);
        let (mut fr, mut idx) = ([_mm256_setzero_ps(); 3], [_mm256_setzero_si256(); 3]);
        for a in 0..3 {
            // The corner floor(min(c, n − 1.5)), as `sample_sse_v` takes it.
            let corner = _mm256_cvttps_epi32(_mm256_min_ps(c[a], _mm256_set1_ps(limit[a])));
            fr[a] = _mm256_sub_ps(c[a], _mm256_cvtepi32_ps(corner));
            idx[a] = _mm256_min_epu32(corner, _mm256_set1_epi32(self.max_cell_u[a] as i32));
        }
        let b = self.linear8(idx);
        if !self.gatherable8(b) {
            return None;
        }
        let mut out = [0.0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), self.cell8(b, fr));
        Some(out)
    }

    /// `gradient_linear` for eight points at once: per lane the same
    /// operations in the same order, so the same bits.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gradient8_avx2(
        &self,
        base: __m128,
        dp: __m128,
        k: u32,
        inv_spacing: Vec3,
        origin: [f32; 3],
    ) -> Option<[[f32; 8]; 3]> {
        let c = self.points8(base, dp, k, origin);
        let zero = _mm256_setzero_si256();
        let (mut fr, mut idx) = ([_mm256_setzero_ps(); 3], [zero; 3]);
        for a in 0..3 {
            // The corner min(floor(c), n − 2), as `gradient_linear` takes it.
            let i = _mm256_min_epi32(
                _mm256_cvttps_epi32(c[a]),
                _mm256_set1_epi32(self.max_cell[a]),
            );
            fr[a] = _mm256_sub_ps(c[a], _mm256_cvtepi32_ps(i));
            idx[a] = i;
        }
        let b = self.linear8(idx);
        let (sy, sz) = (self.sy as i32, self.sz as i32);
        let strides = [1, sy, sz];
        let inv = [inv_spacing.x, inv_spacing.y, inv_spacing.z];
        let one = _mm256_set1_epi32(1);
        // 1 where there is a cell below (above) along each axis, else 0.
        let down: [__m256i; 3] =
            std::array::from_fn(|a| _mm256_and_si256(_mm256_cmpgt_epi32(idx[a], zero), one));
        let up: [__m256i; 3] = std::array::from_fn(|a| {
            _mm256_and_si256(
                _mm256_cmpgt_epi32(_mm256_set1_epi32(self.max_cell[a]), idx[a]),
                one,
            )
        });
        for a in 0..3 {
            if !self.gatherable8(_mm256_add_epi32(
                b,
                _mm256_mullo_epi32(up[a], _mm256_set1_epi32(strides[a])),
            )) {
                return None;
            }
        }
        // The neighbouring cells along y and z share two of their four rows
        // with the sample's own cell (or, at the border, are that cell): those
        // rows are interpolated once and picked per lane. Each cell is then
        // `cell8`'s arithmetic on the same row values, so the same bits.
        let ptr = self.data.as_ptr();
        let row = |at: __m256i| {
            let (lo, hi) = pairs8(ptr, at);
            _mm256_add_ps(lo, _mm256_mul_ps(_mm256_sub_ps(hi, lo), fr[0]))
        };
        let off = |at: __m256i, o: i32| _mm256_add_epi32(at, _mm256_set1_epi32(o));
        let cell = |c00: __m256, c10: __m256, c01: __m256, c11: __m256| {
            let c0 = _mm256_add_ps(c00, _mm256_mul_ps(_mm256_sub_ps(c10, c00), fr[1]));
            let c1 = _mm256_add_ps(c01, _mm256_mul_ps(_mm256_sub_ps(c11, c01), fr[1]));
            _mm256_add_ps(c0, _mm256_mul_ps(_mm256_sub_ps(c1, c0), fr[2]))
        };
        // pick(m, if_set, if_clear) per lane, m being 0 or 1.
        let pick = |m: __m256i, set: __m256, clear: __m256| {
            _mm256_blendv_ps(clear, set, _mm256_castsi256_ps(_mm256_cmpgt_epi32(m, zero)))
        };
        // The 8- and 16-bit types read each of the cell's four x rows once,
        // as a window of four voxels from the lower x neighbour on (two
        // 32-bit loads for 16 bits), which holds the row's pair and both x
        // neighbours' pairs: 4 loads a lane for what took 12. The pairs are
        // picked from it per lane, so each row is `row`'s arithmetic on the
        // same values.
        let low = _mm256_sub_epi32(b, down[0]);
        let windowed = T::WINDOW && self.windowable8(low);
        let (r00, r10, r01, r11, x_cells) = if windowed {
            let take_own = _mm256_castsi256_ps(_mm256_cmpgt_epi32(down[0], zero));
            let reach = _mm256_add_epi32(down[0], up[0]);
            let far1 = _mm256_castsi256_ps(_mm256_cmpgt_epi32(reach, zero));
            let far2 = _mm256_castsi256_ps(_mm256_cmpgt_epi32(reach, one));
            let lerp = |lo: __m256, hi: __m256| {
                _mm256_add_ps(lo, _mm256_mul_ps(_mm256_sub_ps(hi, lo), fr[0]))
            };
            // (own, lower, upper) rows of the window at `at`.
            let rows = |at: __m256i| -> (__m256, __m256, __m256) {
                let [v0, v1, v2, v3] = windows8(ptr, at);
                let own = lerp(
                    _mm256_blendv_ps(v0, v1, take_own),
                    _mm256_blendv_ps(v1, v2, take_own),
                );
                let h0 = _mm256_blendv_ps(_mm256_blendv_ps(v0, v1, far1), v2, far2);
                let h1 = _mm256_blendv_ps(_mm256_blendv_ps(v1, v2, far1), v3, far2);
                (own, lerp(v0, v1), lerp(h0, h1))
            };
            let (w00, w10, w01, w11) = (
                rows(low),
                rows(off(low, sy)),
                rows(off(low, sz)),
                rows(off(low, sz + sy)),
            );
            let hi = cell(w00.2, w10.2, w01.2, w11.2);
            let lo = cell(w00.1, w10.1, w01.1, w11.1);
            (w00.0, w10.0, w01.0, w11.0, Some((hi, lo)))
        } else {
            (
                row(b),
                row(off(b, sy)),
                row(off(b, sz)),
                row(off(b, sz + sy)),
                None,
            )
        };
        let step = |m: __m256i, s: i32| _mm256_mullo_epi32(m, _mm256_set1_epi32(s));
        let cells_along = |a: usize| -> (__m256, __m256) {
            match a {
                0 if x_cells.is_some() => x_cells.unwrap(),
                0 => {
                    let (h, l) = (_mm256_add_epi32(b, up[0]), _mm256_sub_epi32(b, down[0]));
                    (
                        cell(
                            row(h),
                            row(off(h, sy)),
                            row(off(h, sz)),
                            row(off(h, sz + sy)),
                        ),
                        cell(
                            row(l),
                            row(off(l, sy)),
                            row(off(l, sz)),
                            row(off(l, sz + sy)),
                        ),
                    )
                }
                1 => {
                    let (u, d) = (step(up[1], sy), step(down[1], sy));
                    let hi = cell(
                        pick(up[1], r10, r00),
                        row(_mm256_add_epi32(off(b, sy), u)),
                        pick(up[1], r11, r01),
                        row(_mm256_add_epi32(off(b, sz + sy), u)),
                    );
                    let lo = cell(
                        row(_mm256_sub_epi32(b, d)),
                        pick(down[1], r00, r10),
                        row(_mm256_sub_epi32(off(b, sz), d)),
                        pick(down[1], r01, r11),
                    );
                    (hi, lo)
                }
                _ => {
                    let (u, d) = (step(up[2], sz), step(down[2], sz));
                    let hi = cell(
                        pick(up[2], r01, r00),
                        pick(up[2], r11, r10),
                        row(_mm256_add_epi32(off(b, sz), u)),
                        row(_mm256_add_epi32(off(b, sz + sy), u)),
                    );
                    let lo = cell(
                        row(_mm256_sub_epi32(b, d)),
                        row(_mm256_sub_epi32(off(b, sy), d)),
                        pick(down[2], r00, r01),
                        pick(down[2], r10, r11),
                    );
                    (hi, lo)
                }
            }
        };
        let mut g = [_mm256_setzero_ps(); 3];
        for a in 0..3 {
            let (hi, lo) = cells_along(a);
            let n = _mm256_add_epi32(down[a], up[a]);
            // Divided by the n = 1 or 2 steps the difference spans, as
            // `gradient_linear` does, by multiplying with 1 or 0.5 (a power
            // of two: the same bits as the division, without its latency).
            let halve = _mm256_castsi256_ps(_mm256_cmpgt_epi32(n, one));
            let by = _mm256_blendv_ps(_mm256_set1_ps(1.0), _mm256_set1_ps(0.5), halve);
            let d = _mm256_mul_ps(
                _mm256_mul_ps(_mm256_sub_ps(hi, lo), _mm256_set1_ps(inv[a])),
                by,
            );
            // Two voxels along this axis (no neighbour either way): 0.
            g[a] = _mm256_and_ps(d, _mm256_castsi256_ps(_mm256_cmpgt_epi32(n, zero)));
        }
        let mut xyz = [[0.0f32; 8]; 3];
        for a in 0..3 {
            _mm256_storeu_ps(xyz[a].as_mut_ptr(), g[a]);
        }
        Some(xyz)
    }

    /// The eight points `base + dp·(k + i)` per axis, clamped to [0, n − 1]
    /// (NaN → 0, as maxps takes the second operand): `Point::along` and the
    /// samplers' clamp, lane by lane.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn points8(&self, base: __m128, dp: __m128, k: u32, origin: [f32; 3]) -> [__m256; 3] {
        let (mut b, mut d) = ([0.0f32; 4], [0.0f32; 4]);
        _mm_storeu_ps(b.as_mut_ptr(), base);
        _mm_storeu_ps(d.as_mut_ptr(), dp);
        let ks = _mm256_cvtepi32_ps(_mm256_add_epi32(
            _mm256_set1_epi32(k as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        ));
        std::array::from_fn(|a| {
            let p = _mm256_add_ps(
                _mm256_set1_ps(b[a]),
                _mm256_mul_ps(_mm256_set1_ps(d[a]), ks),
            );
            // Less the origin of the grid's data (a brick's first stored
            // voxel; 0 for a dense grid): exact, the point and the origin
            // being within 2^24 and the origin an integer.
            let p = _mm256_sub_ps(p, _mm256_set1_ps(origin[a]));
            _mm256_min_ps(
                _mm256_max_ps(p, _mm256_setzero_ps()),
                _mm256_set1_ps(self.max[a]),
            )
        })
    }

    /// The linear index of each lane's voxel (i32: `with_wide` checked that
    /// every index fits).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn linear8(&self, idx: [__m256i; 3]) -> __m256i {
        _mm256_add_epi32(
            idx[0],
            _mm256_add_epi32(
                _mm256_mullo_epi32(idx[1], _mm256_set1_epi32(self.sy as i32)),
                _mm256_mullo_epi32(idx[2], _mm256_set1_epi32(self.sz as i32)),
            ),
        )
    }

    /// Whether `cell8` may read the cells whose lower corners are `b`: the
    /// 8-bit types' gathers read past the pair, which in the last cells of
    /// the volume would be past the data's end.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gatherable8(&self, b: __m256i) -> bool {
        if T::OVERREAD == 0 {
            return true;
        }
        // The last pair read is at b + sz + sy; its gather reads OVERREAD more.
        let last =
            self.data.len() as i64 - 2 - T::OVERREAD as i64 - self.sy as i64 - self.sz as i64;
        last >= 0
            && _mm256_movemask_epi8(_mm256_cmpgt_epi32(b, _mm256_set1_epi32(last as i32))) == 0
    }

    /// Whether `windows8` may read the four voxels from `low` on in each
    /// of a cell's four x rows, for every lane.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn windowable8(&self, low: __m256i) -> bool {
        let last = self.data.len() as i64 - 4 - self.sy as i64 - self.sz as i64;
        last >= 0
            && _mm256_movemask_epi8(_mm256_cmpgt_epi32(low, _mm256_set1_epi32(last as i32))) == 0
    }

    /// `cell_sse` for eight cells (lower corners `b`) at fractions `fr`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn cell8(&self, b: __m256i, fr: [__m256; 3]) -> __m256 {
        let ptr = self.data.as_ptr();
        let (sy, sz) = (self.sy as i32, self.sz as i32);
        let row = |off: i32| {
            let (lo, hi) = pairs8(ptr, _mm256_add_epi32(b, _mm256_set1_epi32(off)));
            _mm256_add_ps(lo, _mm256_mul_ps(_mm256_sub_ps(hi, lo), fr[0]))
        };
        let (c00, c10, c01, c11) = (row(0), row(sy), row(sz), row(sz + sy));
        let c0 = _mm256_add_ps(c00, _mm256_mul_ps(_mm256_sub_ps(c10, c00), fr[1]));
        let c1 = _mm256_add_ps(c01, _mm256_mul_ps(_mm256_sub_ps(c11, c01), fr[1]));
        _mm256_add_ps(c0, _mm256_mul_ps(_mm256_sub_ps(c1, c0), fr[2]))
    }
}

/// How a voxel type's x pairs are gathered eight at a time (`pairs8`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gather {
    /// No wide path for this type.
    None,
    /// Unsigned 8-bit: a 32-bit gather at the pair's byte, two bytes read past it.
    U8,
    /// Signed 8-bit, gathered as `U8`.
    I8,
    /// Unsigned 16-bit: a 32-bit gather holds the pair exactly.
    U16,
    /// Signed 16-bit, gathered as `U16`.
    I16,
    /// 32-bit float: two gathers.
    F32,
}

/// The x pairs (v[i], v[i + 1]) at the eight indices `idx` into `data`, as
/// two vectors of f32 (`to_f32` of each: exact for these types).
///
/// # Safety
/// AVX2; every v[i] and v[i + 1] in bounds, and for the 8-bit types the two
/// bytes after them too.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pairs8<T: CellLoad>(data: *const T, idx: __m256i) -> (__m256, __m256) {
    let mut at = [0i32; 8];
    _mm256_storeu_si256(at.as_mut_ptr() as *mut __m256i, idx);
    let word = |scale_bytes: i32| words8(data as *const u8, &at, 0, scale_bytes);
    let cvt = _mm256_cvtepi32_ps;
    match T::GATHER {
        Gather::U8 => {
            let g = word(1);
            let m = _mm256_set1_epi32(0xFF);
            (
                cvt(_mm256_and_si256(g, m)),
                cvt(_mm256_and_si256(_mm256_srli_epi32::<8>(g), m)),
            )
        }
        Gather::I8 => {
            let g = word(1);
            (
                cvt(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<24>(g))),
                cvt(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<16>(g))),
            )
        }
        Gather::U16 => {
            let g = word(2);
            (
                cvt(_mm256_and_si256(g, _mm256_set1_epi32(0xFFFF))),
                cvt(_mm256_srli_epi32::<16>(g)),
            )
        }
        Gather::I16 => {
            let g = word(2);
            (
                cvt(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(g))),
                cvt(_mm256_srai_epi32::<16>(g)),
            )
        }
        Gather::F32 => {
            let p = data as *const f32;
            let v = |i: usize, o: isize| p.offset(at[i] as isize + o).read_unaligned();
            let pair = |o| {
                _mm256_setr_ps(
                    v(0, o),
                    v(1, o),
                    v(2, o),
                    v(3, o),
                    v(4, o),
                    v(5, o),
                    v(6, o),
                    v(7, o),
                )
            };
            (pair(0), pair(1))
        }
        Gather::None => (_mm256_setzero_ps(), _mm256_setzero_ps()),
    }
}

/// The 32-bit words at bytes `(at[i] + plus) · scale_bytes` of `p`, one a
/// lane. Eight loads rather than a gather instruction: on the processors
/// measured here (Sapphire Rapids, gathers microcoded) they take half the
/// time, and they read the same words.
///
/// # Safety
/// AVX2; every word in bounds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn words8(p: *const u8, at: &[i32; 8], plus: i32, scale_bytes: i32) -> __m256i {
    let w = |i: usize| (p.offset(((at[i] + plus) * scale_bytes) as isize) as *const i32).read_unaligned();
    _mm256_setr_epi32(w(0), w(1), w(2), w(3), w(4), w(5), w(6), w(7))
}

/// The four voxels v[i], …, v[i + 3] at the eight indices `idx` into
/// `data`, as four vectors of f32 (exact for these types): one 32-bit load a
/// lane for the 8-bit types, two for the 16-bit ones.
///
/// # Safety
/// AVX2; `T::WINDOW`; the four voxels in bounds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn windows8<T: CellLoad>(data: *const T, idx: __m256i) -> [__m256; 4] {
    let mut at = [0i32; 8];
    _mm256_storeu_si256(at.as_mut_ptr() as *mut __m256i, idx);
    let word = |scale_bytes: i32, plus: i32| words8(data as *const u8, &at, plus, scale_bytes);
    let cvt = _mm256_cvtepi32_ps;
    match T::GATHER {
        Gather::U8 => {
            let g = word(1, 0);
            let m = _mm256_set1_epi32(0xFF);
            [
                cvt(_mm256_and_si256(g, m)),
                cvt(_mm256_and_si256(_mm256_srli_epi32::<8>(g), m)),
                cvt(_mm256_and_si256(_mm256_srli_epi32::<16>(g), m)),
                cvt(_mm256_srli_epi32::<24>(g)),
            ]
        }
        Gather::I8 => {
            let g = word(1, 0);
            [
                cvt(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<24>(g))),
                cvt(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<16>(g))),
                cvt(_mm256_srai_epi32::<24>(_mm256_slli_epi32::<8>(g))),
                cvt(_mm256_srai_epi32::<24>(g)),
            ]
        }
        Gather::U16 => {
            let (g, h) = (word(2, 0), word(2, 2));
            let m = _mm256_set1_epi32(0xFFFF);
            [
                cvt(_mm256_and_si256(g, m)),
                cvt(_mm256_srli_epi32::<16>(g)),
                cvt(_mm256_and_si256(h, m)),
                cvt(_mm256_srli_epi32::<16>(h)),
            ]
        }
        Gather::I16 => {
            let (g, h) = (word(2, 0), word(2, 2));
            [
                cvt(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(g))),
                cvt(_mm256_srai_epi32::<16>(g)),
                cvt(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(h))),
                cvt(_mm256_srai_epi32::<16>(h)),
            ]
        }
        Gather::F32 | Gather::None => [_mm256_setzero_ps(); 4],
    }
}

/// A voxel type whose eight cell corners can be loaded as two SSE vectors.
pub trait CellLoad: Scalar {
    /// How `sample8` gathers this type's voxels.
    const GATHER: Gather = Gather::None;
    /// Bytes its gather reads past a pair.
    const OVERREAD: usize = 0;
    /// Whether `windows8` reads this type.
    const WINDOW: bool = matches!(
        Self::GATHER,
        Gather::U8 | Gather::I8 | Gather::U16 | Gather::I16
    );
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

impl CellLoad for i8 {
    const GATHER: Gather = Gather::I8;
    const OVERREAD: usize = 2;
}
impl CellLoad for i32 {}
impl CellLoad for u32 {}
impl CellLoad for f32 {
    const GATHER: Gather = Gather::F32;
}
impl CellLoad for f64 {}

impl CellLoad for u8 {
    const GATHER: Gather = Gather::U8;
    const OVERREAD: usize = 2;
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
    const GATHER: Gather = Gather::U16;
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
    const GATHER: Gather = Gather::I16;
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn corners(p: *const i16, sy: usize, sz: usize) -> (__m128, __m128) {
        let w = pairs16(p as *const u8, sy, sz);
        let lo = _mm_srai_epi32(_mm_slli_epi32(w, 16), 16);
        let hi = _mm_srai_epi32(w, 16);
        (_mm_cvtepi32_ps(lo), _mm_cvtepi32_ps(hi))
    }
}

/// A level of a bricked volume (`voxray_core::bricks`) as a sampler: the
/// same values, to the bit, as a `Grid` over the dense level. Each sample
/// finds its cell in the level exactly as `Grid` does, then reads the cell
/// (and, for the gradient, its neighbours) from the brick that holds it,
/// whose apron has every voxel that needs.
pub struct BrickedGrid<'a, T, const LINEAR: bool> {
    /// Each brick's voxels as a grid of `side`³ (x fastest), by brick index.
    bricks: Vec<Grid<'a, T, LINEAR>>,
    dims: [usize; 3],
    edge: usize,
    count: [usize; 3],
    side: usize,
    max: [f32; 3],
    max_cell: [i32; 3],
}

impl<'a, T: CellLoad, const LINEAR: bool> BrickedGrid<'a, T, LINEAR> {
    /// The sampler of the level `grid` describes, from its bricks' voxels
    /// (`bricks[id]`, each `grid.stored()` long). Errors if any is missing
    /// or of the wrong size.
    pub fn new(
        grid: &voxray_core::bricks::BrickGrid,
        bricks: Vec<&'a [T]>,
        wide: bool,
    ) -> voxray_core::Result<Self> {
        if bricks.len() != grid.len() {
            return Err(voxray_core::Error::invalid(format!(
                "{} bricks for a grid of {}",
                bricks.len(),
                grid.len()
            )));
        }
        let side = grid.side();
        let bricks = bricks
            .into_iter()
            .map(|b| Grid::new(b, [side; 3]).map(|g| g.with_wide(wide)))
            .collect::<voxray_core::Result<Vec<_>>>()?;
        let dims = grid.dims;
        Ok(BrickedGrid {
            bricks,
            dims,
            edge: grid.edge,
            count: grid.count,
            side,
            max: dims.map(|d| (d - 1) as f32),
            max_cell: dims.map(|d| (d - 2) as i32),
        })
    }

    /// The brick holding level voxel (or cell corner) `i`, and `i` in its storage.
    #[inline(always)]
    fn locate(&self, i: [usize; 3]) -> (&Grid<'a, T, LINEAR>, usize) {
        let b = [0, 1, 2].map(|a| (i[a] / self.edge).min(self.count[a] - 1));
        // Less the brick's first stored voxel (`BrickGrid::origin`).
        let l = [0, 1, 2]
            .map(|a| i[a] - (b[a] * self.edge).saturating_sub(voxray_core::bricks::APRON_LO));
        let id = b[0] + self.count[0] * (b[1] + self.count[1] * b[2]);
        (
            &self.bricks[id],
            l[0] + self.side * (l[1] + self.side * l[2]),
        )
    }

    /// The clamped point, its cell's lower corner (as `Grid::sample_scalar`
    /// finds it) and the fractions.
    #[inline(always)]
    fn cell_of(&self, p: Vec3) -> ([i32; 3], [f32; 3]) {
        cell_in(p, self.max, self.max_cell)
    }
}

/// `p` clamped to a grid whose largest index is `max` and largest lower cell
/// corner `max_cell`: its cell's lower corner (as `Grid::sample_scalar` finds
/// it) and the fractions. What the samplers of a grid held in pieces
/// (`BrickedGrid`, `PartGrid`) find a point's cell by in the whole grid.
#[inline(always)]
fn cell_in(p: Vec3, max: [f32; 3], max_cell: [i32; 3]) -> ([i32; 3], [f32; 3]) {
    let c = [clamp(p.x, max[0]), clamp(p.y, max[1]), clamp(p.z, max[2])];
    let i = [0, 1, 2].map(|a| floor_i32(c[a]).min(max_cell[a]));
    (i, [0, 1, 2].map(|a| c[a] - i[a] as f32))
}

impl<'a, T: CellLoad, const LINEAR: bool> BrickedGrid<'a, T, LINEAR> {
    /// The brick whose cells hold all eight points `base + dp·(k + i)`, and
    /// its data's origin in the level, where every point lies at least
    /// `margin` voxels inside the level (so that neither the level's clamp
    /// nor its border cells play a part): then the brick's own grid gives the
    /// level's bits. None where the points straddle bricks or come near the
    /// border (the caller takes them one at a time).
    #[inline(always)]
    #[cfg(target_arch = "x86_64")] // only the eight-wide samplers use it
    fn brick_of8(
        &self,
        base: Point,
        dp: Point,
        k: u32,
        margin: f32,
    ) -> Option<(&Grid<'a, T, LINEAR>, [f32; 3])> {
        let (a, b) = (
            Point::along(base, dp, k as f32).vec3(),
            Point::along(base, dp, (k + 7) as f32).vec3(),
        );
        let (a, b) = ([a.x, a.y, a.z], [b.x, b.y, b.z]);
        let mut at = [0usize; 3];
        let mut origin = [0.0f32; 3];
        for ax in 0..3 {
            let (lo, hi) = (a[ax].min(b[ax]), a[ax].max(b[ax]));
            // Not NaN, inside [margin, n − 1 − margin), in one brick's cells.
            if !(lo >= margin && hi < self.max[ax] - margin) {
                return None;
            }
            let c = floor_index(lo) / self.edge;
            if floor_index(hi) / self.edge != c {
                return None;
            }
            at[ax] = c;
            origin[ax] = (c * self.edge).saturating_sub(voxray_core::bricks::APRON_LO) as f32;
        }
        let id = at[0] + self.count[0] * (at[1] + self.count[1] * at[2]);
        Some((&self.bricks[id], origin))
    }
}

impl<T: CellLoad, const LINEAR: bool> Sampler for BrickedGrid<'_, T, LINEAR> {
    #[inline(always)]
    fn sample8(&self, base: Point, dp: Point, k: u32) -> Option<[f32; 8]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR {
            let (g, origin) = self.brick_of8(base, dp, k, 0.0)?;
            if g.wide {
                // SAFETY: `wide` is set only where the CPU has AVX2 (`with_wide`).
                return unsafe { g.sample8_avx2(base.v, dp.v, k, origin) };
            }
        }
        let _ = (base, dp, k);
        None
    }
    #[inline(always)]
    fn gradient8(
        &self,
        base: Point,
        dp: Point,
        k: u32,
        inv_spacing: Vec3,
    ) -> Option<[[f32; 8]; 3]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR {
            // One voxel in from the border: every cell has both neighbours,
            // as it has inside its brick.
            let (g, origin) = self.brick_of8(base, dp, k, 1.0)?;
            if g.wide {
                // SAFETY: `wide` is set only where the CPU has AVX2 (`with_wide`).
                return unsafe { g.gradient8_avx2(base.v, dp.v, k, inv_spacing, origin) };
            }
        }
        let _ = (base, dp, k, inv_spacing);
        None
    }
    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        if LINEAR {
            let (i, f) = self.cell_of(p);
            let (g, b) = self.locate(i.map(|v| v as usize));
            g.cell(b, f)
        } else {
            let x = clamp(p.x, self.max[0]);
            let y = clamp(p.y, self.max[1]);
            let z = clamp(p.z, self.max[2]);
            let i = [
                floor_index(x + 0.5).min(self.dims[0] - 1),
                floor_index(y + 0.5).min(self.dims[1] - 1),
                floor_index(z + 0.5).min(self.dims[2] - 1),
            ];
            let (g, b) = self.locate(i);
            g.at(b)
        }
    }
    #[inline(always)]
    fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        if !LINEAR {
            return central_differences(self, p, inv_spacing);
        }
        // `Grid::gradient_linear`, with the neighbour cells read from the
        // apron of the sample's brick.
        let (i, f) = self.cell_of(p);
        let (g, b) = self.locate(i.map(|v| v as usize));
        let strides = [1, self.side, self.side * self.side];
        let inv = [inv_spacing.x, inv_spacing.y, inv_spacing.z];
        let d = [0, 1, 2].map(|a| {
            let (down, up) = ((i[a] > 0) as usize, (i[a] < self.max_cell[a]) as usize);
            if down + up == 0 {
                return 0.0;
            }
            let hi = g.cell(b + up * strides[a], f);
            let lo = g.cell(b - down * strides[a], f);
            (hi - lo) * inv[a] / (down + up) as f32
        });
        Vec3::new(d[0], d[1], d[2])
    }
}

/// A part of a grid sampled in the whole grid's index coordinates: the
/// voxels from `origin` on (a part of a sort-last frame, `crate::part`,
/// with an apron around the cells it owns). Each sample finds its cell in
/// the whole grid exactly as `Grid` does, then reads it from the part
/// (`BrickedGrid`'s rule with one brick), so wherever a cell and, for the
/// gradient, its neighbours lie in the part, the bits are those of a `Grid`
/// over the whole. Outside the part it reads the part's nearest cell
/// (never out of bounds); the caller's apron keeps samples away from there.
pub struct PartGrid<'a, T, const LINEAR: bool> {
    grid: Grid<'a, T, LINEAR>,
    /// The whole grid's voxel of the part's first one.
    origin: [usize; 3],
    /// As f32, for the eight-wide paths (exact: below 2^21).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    origin_f: [f32; 3],
    /// The whole grid's voxels, largest index and largest lower cell corner.
    dims: [usize; 3],
    max: [f32; 3],
    max_cell: [i32; 3],
}

impl<'a, T: CellLoad, const LINEAR: bool> PartGrid<'a, T, LINEAR> {
    /// The part `data` (`local` voxels, x fastest) of a grid of `dims`,
    /// starting at voxel `origin`. Errors unless it lies inside the whole.
    pub fn new(
        data: &'a [T],
        local: [usize; 3],
        origin: [usize; 3],
        dims: [usize; 3],
        wide: bool,
    ) -> voxray_core::Result<Self> {
        if (0..3).any(|a| origin[a] + local[a] > dims[a] || dims[a] < 2 || dims[a] > MAX_AXIS) {
            return Err(voxray_core::Error::invalid(format!(
                "a part of {}×{}×{} voxels at ({}, {}, {}) does not lie in a grid of {}×{}×{}",
                local[0],
                local[1],
                local[2],
                origin[0],
                origin[1],
                origin[2],
                dims[0],
                dims[1],
                dims[2]
            )));
        }
        Ok(PartGrid {
            grid: Grid::new(data, local)?.with_wide(wide),
            origin,
            origin_f: origin.map(|o| o as f32),
            dims,
            max: dims.map(|d| (d - 1) as f32),
            max_cell: dims.map(|d| (d - 2) as i32),
        })
    }

    /// The whole grid's clamped point, its cell's lower corner and the fractions.
    #[inline(always)]
    fn cell_of(&self, p: Vec3) -> ([i32; 3], [f32; 3]) {
        cell_in(p, self.max, self.max_cell)
    }

    /// Whole-grid cell corner (or voxel) `i` in the part: its coordinates,
    /// clamped to the part's cells (`last` = the largest allowed).
    #[inline(always)]
    fn local(&self, i: [usize; 3], last: [usize; 3]) -> [usize; 3] {
        [0, 1, 2].map(|a| i[a].saturating_sub(self.origin[a]).min(last[a]))
    }

    #[inline(always)]
    fn linear(&self, l: [usize; 3]) -> usize {
        l[0] + l[1] * self.grid.sy + l[2] * self.grid.sz
    }
}

impl<T: CellLoad, const LINEAR: bool> Sampler for PartGrid<'_, T, LINEAR> {
    #[inline(always)]
    fn sample8(&self, base: Point, dp: Point, k: u32) -> Option<[f32; 8]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR && self.grid.wide {
            // The points are made in the whole grid's coordinates, then moved
            // by the integer origin (exact), as `BrickedGrid` does.
            // SAFETY: `wide` is set only where the CPU has AVX2 (`with_wide`).
            return unsafe { self.grid.sample8_avx2(base.v, dp.v, k, self.origin_f) };
        }
        let _ = (base, dp, k);
        None
    }
    #[inline(always)]
    fn gradient8(
        &self,
        base: Point,
        dp: Point,
        k: u32,
        inv_spacing: Vec3,
    ) -> Option<[[f32; 8]; 3]> {
        #[cfg(target_arch = "x86_64")]
        if LINEAR && self.grid.wide {
            // SAFETY: as in `sample8`.
            return unsafe {
                self.grid
                    .gradient8_avx2(base.v, dp.v, k, inv_spacing, self.origin_f)
            };
        }
        let _ = (base, dp, k, inv_spacing);
        None
    }
    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        if LINEAR {
            let (i, f) = self.cell_of(p);
            let l = self.local(i.map(|v| v as usize), self.grid.max_cell_u);
            self.grid.cell(self.linear(l), f)
        } else {
            let x = clamp(p.x, self.max[0]);
            let y = clamp(p.y, self.max[1]);
            let z = clamp(p.z, self.max[2]);
            let i = [
                floor_index(x + 0.5).min(self.dims[0] - 1),
                floor_index(y + 0.5).min(self.dims[1] - 1),
                floor_index(z + 0.5).min(self.dims[2] - 1),
            ];
            let last = self.grid.dims.map(|d| d - 1);
            self.grid.at(self.linear(self.local(i, last)))
        }
    }
    #[inline(always)]
    fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        if !LINEAR {
            // Taps in the whole grid's coordinates, as `Grid` takes them.
            return central_differences(self, p, inv_spacing);
        }
        // `Grid::gradient_linear` with the whole grid's border rule; a
        // neighbour past the part's own cells is not read (the apron should
        // hold it: then both conditions agree).
        let (i, f) = self.cell_of(p);
        let l = self.local(i.map(|v| v as usize), self.grid.max_cell_u);
        let b = self.linear(l);
        let strides = [1, self.grid.sy, self.grid.sz];
        let inv = [inv_spacing.x, inv_spacing.y, inv_spacing.z];
        let d = [0, 1, 2].map(|a| {
            let down = (i[a] > 0 && l[a] > 0) as usize;
            let up = (i[a] < self.max_cell[a] && l[a] < self.grid.max_cell_u[a]) as usize;
            if down + up == 0 {
                return 0.0;
            }
            let hi = self.grid.cell(b + up * strides[a], f);
            let lo = self.grid.cell(b - down * strides[a], f);
            (hi - lo) * inv[a] / (down + up) as f32
        });
        Vec3::new(d[0], d[1], d[2])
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

    /// The eight-wide path gives `sample_sse`'s bits for every type it
    /// gathers, at points inside, at and past the faces, NaN included, and
    /// declines (None) only in the last cells where a gather could read past
    /// the data.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn eight_wide_sampling_matches_one_at_a_time_bit_for_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("skipping: this CPU has no AVX2");
            return;
        }
        fn check<T: CellLoad>(make: impl Fn(usize) -> T) -> (usize, usize) {
            let dims = [9, 6, 7];
            let v: Vec<T> = (0..9 * 6 * 7).map(&make).collect();
            let g: Grid<T, true> = Grid::new(&v, dims).unwrap().with_wide(true);
            assert!(g.wide(), "{}", std::any::type_name::<T>());
            let (mut taken, mut declined) = (0, 0);
            let mut s = 987654321u32;
            let mut r = || {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 20000) as f32 / 10000.0 - 0.3
            };
            for i in 0..4000 {
                let base = Vec3::new(r() * 10.0, r() * 6.0, r() * 7.0);
                let mut dp = Vec3::new(r(), r(), r()) * 0.7;
                if i % 97 == 0 {
                    dp.y = f32::NAN;
                }
                let k = (i % 50) as u32;
                let (b, d) = (Point::new(base), Point::new(dp));
                match g.sample8(b, d, k) {
                    Some(got) => {
                        taken += 1;
                        for (j, x) in got.into_iter().enumerate() {
                            let want = g.sample_at(Point::along(b, d, (k + j as u32) as f32));
                            assert_eq!(x.to_bits(), want.to_bits(), "{base:?} {dp:?} {k}+{j}");
                        }
                    }
                    None => declined += 1,
                }
                let inv = Vec3::new(1.0, 0.5, 0.25);
                if let Some(got) = g.gradient8(b, d, k, inv) {
                    for j in 0..8 {
                        let x = Vec3::new(got[0][j], got[1][j], got[2][j]);
                        let p = Point::along(b, d, (k + j as u32) as f32).vec3();
                        let want = g.gradient(p, inv);
                        for (u, w) in [(x.x, want.x), (x.y, want.y), (x.z, want.z)] {
                            assert_eq!(
                                u.to_bits(),
                                w.to_bits(),
                                "gradient at {p:?}: {x:?} vs {want:?}"
                            );
                        }
                    }
                }
            }
            (taken, declined)
        }
        let (t, d) = check(|i| (i * 37 % 256) as u8);
        assert!(
            t > 1000 && d > 0,
            "u8: {t} taken, {d} declined near the end"
        );
        check(|i| ((i * 37 % 256) as i8).wrapping_sub(100));
        let (t, d) = check(|i| (i * 4099 % 65536) as u16);
        assert_eq!((t, d), (4000, 0), "u16 never reads past its pairs");
        check(|i| ((i * 4099 % 65536) as i16).wrapping_sub(30000));
        check(|i| (i as f32 * 0.37).sin() * 1000.0);
        // Types without a gather, and the switch turned off, take none.
        let v: Vec<f64> = (0..8).map(|i| i as f64).collect();
        assert!(!Grid::<f64, true>::new(&v, [2, 2, 2])
            .unwrap()
            .with_wide(true)
            .wide());
        let v: Vec<u16> = (0..8).collect();
        assert!(!Grid::<u16, true>::new(&v, [2, 2, 2])
            .unwrap()
            .with_wide(false)
            .wide());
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
