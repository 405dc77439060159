//! The math both renderers share: vectors, ray–box entry and exit points, the
//! sampling scheme along a ray, opacity correction, transfer-function lookup,
//! Phong shading and the jitter hash. The GPU renderer mirrors these functions
//! in WGSL; keep the two in step (see ARCHITECTURE.md).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A 3-vector of f32: a point, a direction or a size (world units in the box frame).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    /// The x component.
    pub x: f32,
    /// The y component.
    pub y: f32,
    /// The z component.
    pub z: f32,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    /// The vector (x, y, z).
    pub const fn new(x: f32, y: f32, z: f32) -> Self {
        Vec3 { x, y, z }
    }
    /// The vector (v, v, v).
    pub fn splat(v: f32) -> Self {
        Vec3 { x: v, y: v, z: v }
    }
    /// The vector `[x, y, z]`.
    pub fn from_array(a: [f32; 3]) -> Self {
        Vec3::new(a[0], a[1], a[2])
    }
    /// The components as `[x, y, z]`.
    pub fn to_array(self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }
    /// Dot product.
    pub fn dot(self, o: Vec3) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product (right-handed).
    pub fn cross(self, o: Vec3) -> Vec3 {
        Vec3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Euclidean length.
    pub fn length(self) -> f32 {
        self.dot(self).sqrt()
    }
    /// The unit vector along `self`; the zero vector stays zero rather than NaN.
    pub fn normalize(self) -> Vec3 {
        let l = self.length();
        if l > 0.0 {
            self / l
        } else {
            self
        }
    }
    /// Component-wise product.
    pub fn mul_elem(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
    /// Component-wise quotient.
    pub fn div_elem(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x / o.x, self.y / o.y, self.z / o.z)
    }
    /// The smallest component.
    pub fn min_elem(self) -> f32 {
        self.x.min(self.y).min(self.z)
    }
    /// The largest component.
    pub fn max_elem(self) -> f32 {
        self.x.max(self.y).max(self.z)
    }
    /// Component `axis`: 0 is x, 1 is y, anything else z.
    pub fn get(self, axis: usize) -> f32 {
        match axis {
            0 => self.x,
            1 => self.y,
            _ => self.z,
        }
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl Mul<f32> for Vec3 {
    type Output = Vec3;
    fn mul(self, s: f32) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}
impl Div<f32> for Vec3 {
    type Output = Vec3;
    fn div(self, s: f32) -> Vec3 {
        Vec3::new(self.x / s, self.y / s, self.z / s)
    }
}
impl Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

/// Entry and exit distances of the ray `origin + t·dir` through the box
/// `[lo, hi]` (slab method), clipped to `t ≥ 0` so an eye inside the box
/// starts at the eye. `None` when the ray misses or only grazes the box.
pub fn ray_box(origin: Vec3, dir: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32)> {
    ray_box_face(origin, dir, lo, hi).map(|(a, b, _)| (a, b))
}

/// `ray_box` with the face the ray enters through: `2·axis` for the low
/// face of that axis, `2·axis + 1` for the high one, −1 when the entry is
/// the eye (t = 0). The face is the last that raised the entry distance.
pub fn ray_box_face(origin: Vec3, dir: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, i32)> {
    let mut t_entry = 0.0f32;
    let mut t_exit = f32::INFINITY;
    let mut face = -1;
    for axis in 0..3 {
        let o = origin.get(axis);
        let d = dir.get(axis);
        let (l, h) = (lo.get(axis), hi.get(axis));
        if d == 0.0 {
            // Parallel to this pair of faces: inside the slab or never.
            if o < l || o > h {
                return None;
            }
            continue;
        }
        let (mut t1, mut t2) = ((l - o) / d, (h - o) / d);
        let mut side = 0;
        if t1 > t2 {
            std::mem::swap(&mut t1, &mut t2);
            side = 1;
        }
        // `t_entry.max(t1)`, noting the face (a NaN leaves both as they are).
        if t1 > t_entry {
            t_entry = t1;
            face = 2 * axis as i32 + side;
        }
        t_exit = t_exit.min(t2);
    }
    (t_exit > t_entry).then_some((t_entry, t_exit, face))
}

/// How deep below a cut surface the cap lights samples with the surface's
/// normal (`RenderSettings::cap`), in unit steps: one voxel.
pub const CAP_DEPTH: f32 = 1.0;

/// Where rays take samples: a box (the volume's, or its crop box) cut by up
/// to six half-spaces n·x < d (`RenderSettings::clip_planes`), in world
/// coordinates. A ray's entry and exit are where it crosses these exactly,
/// and its samples are counted from that entry; raycast.wgsl's `clip_ray`
/// mirrors `Clip::ray`.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    /// The box's low corner.
    pub lo: Vec3,
    /// The box's high corner.
    pub hi: Vec3,
    /// `[nx, ny, nz, d]`: n·x < d is kept.
    pub planes: Vec<[f32; 4]>,
    /// Which faces of the box cut the volume (a crop face inside the
    /// volume's own box): bit `2·axis` the low face, `2·axis + 1` the high.
    pub cut_faces: u32,
}

impl Clip {
    /// The whole box `[0, size]`, no planes.
    pub fn whole(size: Vec3) -> Self {
        Clip {
            lo: Vec3::ZERO,
            hi: size,
            planes: Vec::new(),
            cut_faces: 0,
        }
    }

    /// Entry and exit distances of the ray `origin + t·dir` (t ≥ 0) through
    /// the box and every plane's half-space; None when nothing is left.
    pub fn ray(&self, origin: Vec3, dir: Vec3) -> Option<(f32, f32)> {
        self.ray_cut(origin, dir).map(|(a, b, _)| (a, b))
    }

    /// `ray` with the outward unit normal of the cut surface the ray enters
    /// through: a clip plane's, or a crop face's that lies inside the
    /// volume's box; None where it enters through the volume's own face or
    /// starts at the eye. What the cap (`RenderSettings::cap`) lights with.
    pub fn ray_cut(&self, origin: Vec3, dir: Vec3) -> Option<(f32, f32, Option<Vec3>)> {
        let (mut t_entry, mut t_exit, face) = ray_box_face(origin, dir, self.lo, self.hi)?;
        let mut cut = if face >= 0 && self.cut_faces & (1 << face) != 0 {
            let mut n = [0.0f32; 3];
            n[face as usize / 2] = if face % 2 == 0 { -1.0 } else { 1.0 };
            Some(Vec3::from_array(n))
        } else {
            None
        };
        for p in &self.planes {
            // Written out (not `dot`) in the order the shader uses.
            let facing = p[0] * dir.x + p[1] * dir.y + p[2] * dir.z;
            let room = p[3] - (p[0] * origin.x + p[1] * origin.y + p[2] * origin.z);
            if facing == 0.0 {
                // Parallel to the plane: wholly kept or wholly cut.
                if !(room > 0.0) {
                    return None;
                }
                continue;
            }
            let t = room / facing;
            if facing > 0.0 {
                t_exit = t_exit.min(t);
            } else if t > t_entry {
                t_entry = t;
                cut = Some(plane_normal(p));
            }
        }
        (t_exit > t_entry).then_some((t_entry, t_exit, cut))
    }
}

/// A clip plane's unit normal, pointing out of the half-space it keeps.
pub fn plane_normal(p: &[f32; 4]) -> Vec3 {
    let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    Vec3::new(p[0] / l, p[1] / l, p[2] / l)
}

/// The samples of one ray. The stretch from entry to exit is cut into segments
/// of one step each, the last one shorter; each segment is represented by one
/// sample at `offset` (0.5 = its middle; a random fraction with jitter) of its
/// length, and weighs its own length. This makes the X-ray sum exact for a
/// constant box and the composited opacity of a constant slab independent of
/// the step (with opacity correction), whatever the box length.
#[derive(Clone, Copy, Debug)]
pub struct RaySegments {
    /// Distance of the entry point (world units).
    pub t_entry: f32,
    /// Step in world units.
    pub dt: f32,
    /// Number of segments (= samples).
    pub count: u32,
    /// Length of the last segment in world units (0 < last ≤ dt).
    pub last: f32,
    /// Where in its segment each sample sits, in [0, 1).
    pub offset: f32,
}

impl RaySegments {
    /// At most `max_count` segments (`Resolved::max_samples`): a ray longer
    /// than the box's diagonal can only come from rounding or a degenerate
    /// camera, and is cut short rather than walked for ever.
    pub fn new(t_entry: f32, t_exit: f32, dt: f32, offset: f32, max_count: u32) -> Self {
        let length = (t_exit - t_entry).max(0.0);
        // `as` saturates (NaN → 0), so the count is always in 1..=max_count.
        let count = ((length / dt).ceil() as u32).clamp(1, max_count.max(1));
        let last = (length - (count - 1) as f32 * dt).clamp(0.0, dt);
        RaySegments {
            t_entry,
            dt,
            count,
            last,
            offset,
        }
    }
    /// Distance along the ray of sample `k`.
    #[inline(always)]
    pub fn t(&self, k: u32) -> f32 {
        let start = self.t_entry + k as f32 * self.dt;
        if k + 1 < self.count {
            start + self.offset * self.dt
        } else {
            start + self.offset * self.last
        }
    }
    /// Distance of the exit point.
    #[inline(always)]
    pub fn t_exit(&self) -> f32 {
        self.t_entry + (self.count - 1) as f32 * self.dt + self.last
    }
    /// Length of segment `k` in world units.
    #[inline(always)]
    pub fn length(&self, k: u32) -> f32 {
        if k + 1 < self.count {
            self.dt
        } else {
            self.last
        }
    }
    /// How many of the first samples lie within `depth` (world units) of
    /// the entry point, and at least the first: those the cap lights with
    /// the cut's normal (so a coarse step still caps).
    #[inline]
    pub fn samples_within(&self, depth: f32) -> u32 {
        let mut k = 1;
        while k < self.count && self.t(k) - self.t_entry <= depth {
            k += 1;
        }
        k
    }
    /// The first index k whose full-segment sample distance
    /// `t_entry + (k + offset)·dt` is at or beyond `t` (used to split a ray's
    /// samples among the blocks it crosses).
    #[inline(always)]
    pub fn first_at_or_after(&self, t: f32) -> u32 {
        let x = (t - self.t_entry) / self.dt - self.offset;
        // ceil by hand: baseline x86-64 has no rounding instruction, and this
        // runs once per block a ray crosses.
        let k = if x > 0.0 {
            let x = x.min(4.0e9);
            let i = x as u32;
            if (i as f32) < x {
                i + 1
            } else {
                i
            }
        } else {
            0
        };
        k
    }
}

/// Opacity correction: an opacity `alpha` given per unit step, applied over a
/// segment of `length` steps: α' = 1 − (1 − α)^length.
#[inline]
pub fn correct_opacity(alpha: f32, length: f32) -> f32 {
    1.0 - (1.0 - alpha.clamp(0.0, 1.0)).powf(length)
}

/// Linear lookup in a 256-entry RGBA table at table coordinate `x` in
/// [0, 255] (entry i sits at x = i), the same rule as a linearly filtered 1-D
/// texture whose texel centres sit at the ends.
#[inline(always)]
pub fn table_lookup(table: &[[f32; 4]; 256], x: f32) -> [f32; 4] {
    let x = x.clamp(0.0, 255.0);
    let i = (x as i32).min(254);
    let f = x - i as f32;
    let (a, b) = (table[i as usize], table[i as usize + 1]);
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
        a[3] + (b[3] - a[3]) * f,
    ]
}

/// Maps data values onto the table through a window: values in [lo, hi]
/// land on table coordinates [0, 255]; values outside are outside the window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowMap {
    /// Data value at table coordinate 0 (the window's low end, in data units).
    pub lo: f32,
    /// Data value at table coordinate 255 (the window's high end, in data units).
    pub hi: f32,
    /// 255 / (hi − lo), or 0 for a window of zero width.
    pub scale: f32,
}

impl WindowMap {
    /// The map of the window [lo, hi], in data units.
    pub fn new(lo: f32, hi: f32) -> Self {
        WindowMap {
            lo,
            hi,
            scale: if hi > lo { 255.0 / (hi - lo) } else { 0.0 },
        }
    }
    /// True when `v` lies in the window [lo, hi] (NaN does not).
    #[inline(always)]
    pub fn contains(&self, v: f32) -> bool {
        v >= self.lo && v <= self.hi
    }
    /// The table coordinate of `v`, clamped to [0, 255]. A zero-width window
    /// is a threshold: 255 at or above it, 0 below.
    #[inline(always)]
    pub fn coord(&self, v: f32) -> f32 {
        if self.scale > 0.0 {
            // Comparisons rather than f32::clamp: one max and one min.
            let x = (v - self.lo) * self.scale;
            let x = if x > 0.0 { x } else { 0.0 };
            if x < 255.0 {
                x
            } else {
                255.0
            }
        } else if v >= self.hi {
            255.0
        } else {
            0.0
        }
    }
}

/// A value mapped through a window to [0, 1], clamped. A window of zero width
/// is a threshold. What is not a number (∞/∞: an infinite value in a window
/// as wide as f32 allows) maps to 0.
#[inline(always)]
pub fn window_unit(v: f32, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        let t = (v - lo) / (hi - lo);
        if t > 0.0 {
            t.min(1.0)
        } else {
            0.0
        }
    } else if v >= hi {
        1.0
    } else {
        0.0
    }
}

/// Phong terms, headlight: the light and the eye both sit on the ray, so the
/// light direction and the half vector are both −dir. Two-sided: |n·l|.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Phong {
    /// Light every sample gets whatever its gradient (0 to 10; default 0.2).
    pub ambient: f32,
    /// Weight of the diffuse term |n·l| (0 to 10; default 0.7).
    pub diffuse: f32,
    /// Weight of the highlight, added to every colour channel (0 to 10; default 0.3).
    pub specular: f32,
    /// Exponent of the highlight: larger is tighter (0 to 10 000; default 20).
    pub shininess: f32,
}

impl Default for Phong {
    fn default() -> Self {
        // The benchmark scene's terms, which look right on most data.
        Phong {
            ambient: 0.2,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 20.0,
        }
    }
}

impl Phong {
    /// Shades `color` at a point whose gradient is `gradient` (any length),
    /// seen along the unit ray direction `dir`. Where the gradient vanishes
    /// there is no surface to shade: the colour counts as fully lit
    /// (ambient + diffuse) with no highlight, so homogeneous regions do not go dark.
    #[inline]
    pub fn shade(&self, color: [f32; 3], gradient: Vec3, dir: Vec3) -> [f32; 3] {
        let (k, s) = self.terms(gradient, dir);
        [color[0] * k + s, color[1] * k + s, color[2] * k + s]
    }

    /// `shade`'s two terms: the colour's factor (ambient + diffuse) and the
    /// specular light added, so that a premultiplied colour C of opacity α
    /// (a pre-integrated segment) shades as C·k + α·s.
    #[inline(always)]
    pub fn terms(&self, gradient: Vec3, dir: Vec3) -> (f32, f32) {
        let g2 = gradient.dot(gradient);
        let (diffuse, specular) = if g2 > 1e-12 {
            let cos = (gradient.dot(dir) / g2.sqrt()).abs().min(1.0);
            (
                cos,
                if self.specular > 0.0 {
                    specular_power(cos, self.shininess)
                } else {
                    0.0
                },
            )
        } else {
            (1.0, 0.0)
        };
        (
            self.ambient + self.diffuse * diffuse,
            self.specular * specular,
        )
    }

    /// `shade` of eight samples, each with the bits `shade` gives, written
    /// lane by lane without branches so that it compiles to vector code:
    /// the colours and gradients as their eight x (red), y (green) and z
    /// (blue) components, lane i of each being sample i's, and so the
    /// result. None for a shininess that is not a whole number
    /// (`specular_power`'s powf path), which the caller shades one sample at
    /// a time.
    #[inline(always)]
    pub fn shade8(
        &self,
        color: &[[f32; 8]; 3],
        gradient: &[[f32; 8]; 3],
        dir: Vec3,
    ) -> Option<[[f32; 8]; 3]> {
        let n = whole_exponent(self.shininess)?;
        let [gx, gy, gz] = gradient;
        let (mut cos, mut lit) = ([0.0f32; 8], [false; 8]);
        for i in 0..8 {
            // Vec3::dot's order.
            let g2 = gx[i] * gx[i] + gy[i] * gy[i] + gz[i] * gz[i];
            let gd = gx[i] * dir.x + gy[i] * dir.y + gz[i] * dir.z;
            lit[i] = g2 > 1e-12;
            cos[i] = (gd / g2.sqrt()).abs().min(1.0);
        }
        // powi_by_squaring, the eight lanes in step (one exponent for all).
        let (mut a, mut e, mut spec) = (cos, n, [1.0f32; 8]);
        loop {
            if e & 1 != 0 {
                for i in 0..8 {
                    spec[i] *= a[i];
                }
            }
            e >>= 1;
            if e == 0 {
                break;
            }
            for x in &mut a {
                *x *= *x;
            }
        }
        let mut out = [[0.0f32; 8]; 3];
        for i in 0..8 {
            let diffuse = if lit[i] { cos[i] } else { 1.0 };
            let specular = if lit[i] && self.specular > 0.0 {
                spec[i]
            } else {
                0.0
            };
            let k = self.ambient + self.diffuse * diffuse;
            let s = self.specular * specular;
            for c in 0..3 {
                out[c][i] = color[c][i] * k + s;
            }
        }
        Some(out)
    }
}

/// The shininess as a whole exponent, where it is one `specular_power`
/// raises to by multiplication.
#[inline(always)]
fn whole_exponent(shininess: f32) -> Option<u32> {
    (shininess.fract() == 0.0 && (0.0..=65536.0).contains(&shininess)).then_some(shininess as u32)
}

/// x^n by repeated squaring: the multiplications of `f32::powi` (compiler
/// builtins' `__powisf2`) in the same order, written out so that the
/// eight-wide shading runs it in vector lanes with the same bits.
#[inline(always)]
pub fn powi_by_squaring(x: f32, n: u32) -> f32 {
    let (mut a, mut n, mut r) = (x, n, 1.0f32);
    loop {
        if n & 1 != 0 {
            r *= a;
        }
        n >>= 1;
        if n == 0 {
            return r;
        }
        a *= a;
    }
}

/// cos^shininess: by repeated multiplication for whole exponents (the usual
/// case, and several times faster than powf), by powf otherwise.
#[inline]
pub fn specular_power(cos: f32, shininess: f32) -> f32 {
    match whole_exponent(shininess) {
        Some(n) => powi_by_squaring(cos, n),
        None => cos.powf(shininess),
    }
}

/// A reproducible per-pixel random fraction in [0, 1) for jitter: an integer
/// hash of the seed and the pixel (u32 arithmetic only, so WGSL gives the same bits).
#[inline]
pub fn jitter_fraction(seed: u32, x: u32, y: u32) -> f32 {
    let mut h = seed ^ x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77);
    for _ in 0..2 {
        h ^= h >> 16;
        h = h.wrapping_mul(0x7FEB_352D);
        h ^= h >> 15;
        h = h.wrapping_mul(0x846C_A68B);
        h ^= h >> 16;
    }
    (h >> 8) as f32 / 16_777_216.0
}

/// Folds a 64-bit user seed into the 32 bits the shaders use.
pub fn fold_seed(seed: u64) -> u32 {
    (seed as u32) ^ ((seed >> 32) as u32) ^ 0x2545_F491
}

#[cfg(test)]
mod shade8_tests {
    use super::*;

    #[test]
    fn powi_by_squaring_is_powi() {
        let mut x = 0.0f32;
        while x <= 1.0 {
            for n in [0u32, 1, 2, 3, 7, 20, 64, 255, 10000] {
                assert_eq!(
                    powi_by_squaring(x, n).to_bits(),
                    x.powi(n as i32).to_bits(),
                    "{x}^{n}"
                );
            }
            x += 1.0 / 4096.0 + 1e-7;
        }
    }

    #[test]
    fn shade8_is_shade_lane_by_lane() {
        let mut h = 12345u32;
        let mut r = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h as f32 / u32::MAX as f32 * 2.0 - 1.0
        };
        let dir = Vec3::new(0.3, -0.5, 0.81).normalize();
        for shininess in [0.0, 1.0, 20.0, 128.0] {
            for specular in [0.0, 0.3] {
                let p = Phong {
                    ambient: 0.2,
                    diffuse: 0.7,
                    specular,
                    shininess,
                };
                for round in 0..200 {
                    let color: [[f32; 3]; 8] =
                        std::array::from_fn(|_| [r().abs(), r().abs(), r().abs()]);
                    // Some vanishing gradients among them.
                    let g: [Vec3; 8] = std::array::from_fn(|i| {
                        if (i + round) % 5 == 0 {
                            Vec3::ZERO
                        } else {
                            Vec3::new(r(), r(), r()) * (10.0 * r())
                        }
                    });
                    let lanes = |v: [[f32; 3]; 8]| -> [[f32; 8]; 3] {
                        std::array::from_fn(|c| std::array::from_fn(|i| v[i][c]))
                    };
                    let wide = p
                        .shade8(&lanes(color), &lanes(g.map(|g| [g.x, g.y, g.z])), dir)
                        .unwrap();
                    for i in 0..8 {
                        let one = p.shade(color[i], g[i], dir);
                        assert_eq!(
                            [wide[0][i], wide[1][i], wide[2][i]].map(f32::to_bits),
                            one.map(f32::to_bits),
                            "{p:?} {:?}",
                            g[i]
                        );
                    }
                }
            }
        }
        let odd = Phong {
            shininess: 2.5,
            ..Phong::default()
        };
        assert!(odd
            .shade8(&[[0.5; 8]; 3], &[[1.0; 8], [0.0; 8], [0.0; 8]], dir)
            .is_none());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_box_axis_aligned() {
        let lo = Vec3::ZERO;
        let hi = Vec3::new(10.0, 20.0, 30.0);
        let (a, b) = ray_box(Vec3::new(5.0, 5.0, -10.0), Vec3::new(0.0, 0.0, 1.0), lo, hi).unwrap();
        assert_eq!((a, b), (10.0, 40.0));
        assert!(ray_box(
            Vec3::new(-1.0, 5.0, -10.0),
            Vec3::new(0.0, 0.0, 1.0),
            lo,
            hi
        )
        .is_none());
        // Eye inside: entry clipped to 0.
        let (a, b) = ray_box(Vec3::new(5.0, 5.0, 5.0), Vec3::new(1.0, 0.0, 0.0), lo, hi).unwrap();
        assert_eq!((a, b), (0.0, 5.0));
        // Box behind the eye.
        assert!(ray_box(Vec3::new(5.0, 5.0, 50.0), Vec3::new(0.0, 0.0, 1.0), lo, hi).is_none());
    }

    #[test]
    fn clip_cuts_the_ray_exactly_where_planes_and_crop_box_cross_it() {
        let size = Vec3::new(10.0, 20.0, 30.0);
        let o = Vec3::new(4.0, 5.0, -10.0);
        let d = Vec3::new(0.0, 0.0, 1.0);
        let whole = Clip::whole(size);
        assert_eq!(whole.ray(o, d), ray_box(o, d, Vec3::ZERO, size));
        // z < 12 keeps the first 12 units of the box: exit at t = 22.
        let mut c = Clip::whole(size);
        c.planes.push([0.0, 0.0, 1.0, 12.0]);
        assert_eq!(c.ray(o, d), Some((10.0, 22.0)));
        // −z < −5 (z > 5) as well: entry at t = 15.
        c.planes.push([0.0, 0.0, -1.0, -5.0]);
        assert_eq!(c.ray(o, d), Some((15.0, 22.0)));
        // A plane the ray runs parallel to: kept (x < 6 holds at x = 4), or cut away.
        c.planes.push([1.0, 0.0, 0.0, 6.0]);
        assert_eq!(c.ray(o, d), Some((15.0, 22.0)));
        c.planes.push([1.0, 0.0, 0.0, 3.0]);
        assert_eq!(c.ray(o, d), None);
        // Planes that leave nothing of the ray: z < 12 and z > 13 then z > 20.
        let mut c = Clip::whole(size);
        c.planes.push([0.0, 0.0, 1.0, 12.0]);
        c.planes.push([0.0, 0.0, -1.0, -20.0]);
        assert_eq!(c.ray(o, d), None);
        // A crop box: z from 3 to 9.
        let c = Clip {
            lo: Vec3::new(0.0, 0.0, 3.0),
            hi: Vec3::new(10.0, 20.0, 9.0),
            planes: Vec::new(),
            cut_faces: 0b11_0000,
        };
        assert_eq!(c.ray(o, d), Some((13.0, 19.0)));
        // An oblique plane x + z < 20 along a ray at x = 4: z < 16.
        let mut c = Clip::whole(size);
        c.planes.push([1.0, 0.0, 1.0, 20.0]);
        assert_eq!(c.ray(o, d), Some((10.0, 26.0)));
    }

    #[test]
    fn the_cut_a_ray_enters_through_is_the_plane_or_crop_face_that_set_its_entry() {
        let size = Vec3::new(10.0, 20.0, 30.0);
        let o = Vec3::new(4.0, 5.0, -10.0);
        let d = Vec3::new(0.0, 0.0, 1.0);
        // The volume's own face is no cut; a plane z > 5 is, with its outward normal.
        let mut c = Clip::whole(size);
        assert_eq!(c.ray_cut(o, d), Some((10.0, 40.0, None)));
        c.planes.push([0.0, 0.0, -2.0, -10.0]);
        assert_eq!(
            c.ray_cut(o, d),
            Some((15.0, 40.0, Some(Vec3::new(0.0, 0.0, -1.0))))
        );
        // A plane the ray leaves through changes nothing at the entry.
        c.planes.push([0.0, 0.0, 1.0, 25.0]);
        assert_eq!(
            c.ray_cut(o, d),
            Some((15.0, 35.0, Some(Vec3::new(0.0, 0.0, -1.0))))
        );
        // A crop face inside the volume's box is a cut; the same face at the box is not.
        let crop = |cut_faces| Clip {
            lo: Vec3::new(0.0, 0.0, 3.0),
            hi: size,
            planes: Vec::new(),
            cut_faces,
        };
        assert_eq!(
            crop(0b01_0000).ray_cut(o, d),
            Some((13.0, 40.0, Some(Vec3::new(0.0, 0.0, -1.0))))
        );
        assert_eq!(crop(0).ray_cut(o, d), Some((13.0, 40.0, None)));
        // Entering through the high face: the normal points up the axis.
        let back = Vec3::new(4.0, 5.0, 50.0);
        let c = Clip {
            lo: Vec3::ZERO,
            hi: Vec3::new(10.0, 20.0, 25.0),
            planes: Vec::new(),
            cut_faces: 0b10_0000,
        };
        assert_eq!(
            c.ray_cut(back, -d),
            Some((25.0, 50.0, Some(Vec3::new(0.0, 0.0, 1.0))))
        );
        // An eye inside starts at t = 0: no cut.
        assert_eq!(
            c.ray_cut(Vec3::new(4.0, 5.0, 10.0), d),
            Some((0.0, 15.0, None))
        );
        // Samples within one unit of the entry (step 0.4, sample in the middle: 0.2, 0.6, 1.0).
        let s = RaySegments::new(2.0, 12.0, 0.4, 0.5, 1000);
        assert_eq!(s.samples_within(1.1), 3);
        assert_eq!(s.samples_within(0.1), 1);
    }

    #[test]
    fn ray_box_diagonal() {
        let d = Vec3::new(1.0, 1.0, 1.0).normalize();
        let (a, b) = ray_box(Vec3::splat(-1.0), d, Vec3::ZERO, Vec3::splat(1.0)).unwrap();
        assert!((a - 3f32.sqrt()).abs() < 1e-5 && (b - 2.0 * 3f32.sqrt()).abs() < 1e-5);
    }

    #[test]
    fn segments_cover_the_ray_exactly() {
        for &(len, dt) in &[
            (10.0f32, 0.3f32),
            (10.0, 0.5),
            (10.0, 2.0),
            (0.1, 1.0),
            (7.25, 5.0),
        ] {
            let s = RaySegments::new(2.0, 2.0 + len, dt, 0.5, u32::MAX);
            let total: f32 = (0..s.count).map(|k| s.length(k)).sum();
            assert!((total - len).abs() < 1e-4, "len {len} dt {dt}: {total}");
            for k in 0..s.count {
                let t = s.t(k);
                assert!(t >= 2.0 && t <= 2.0 + len);
            }
        }
    }

    #[test]
    fn first_at_or_after_is_consistent() {
        let s = RaySegments::new(1.0, 50.0, 0.5, 0.25, u32::MAX);
        for target in [1.0f32, 3.3, 10.0, 49.9] {
            let k = s.first_at_or_after(target);
            assert!(s.t(k) >= target || k >= s.count);
            if k > 1 {
                assert!(s.t(k - 1) < target);
            }
        }
    }

    #[test]
    fn opacity_correction_composes() {
        let a = 0.3;
        let half = correct_opacity(a, 0.5);
        let two = 1.0 - (1.0 - half) * (1.0 - half);
        assert!((two - a).abs() < 1e-6);
        assert_eq!(correct_opacity(a, 1.0), a);
    }

    #[test]
    fn table_lookup_interpolates() {
        let mut t = [[0.0f32; 4]; 256];
        for (i, e) in t.iter_mut().enumerate() {
            *e = [i as f32, 0.0, 0.0, 1.0];
        }
        assert_eq!(table_lookup(&t, 0.0)[0], 0.0);
        assert_eq!(table_lookup(&t, 255.0)[0], 255.0);
        assert!((table_lookup(&t, 127.5)[0] - 127.5).abs() < 1e-4);
        let w = WindowMap::new(100.0, 355.0);
        assert_eq!(w.coord(100.0), 0.0);
        assert_eq!(w.coord(355.0), 255.0);
        assert_eq!(w.coord(1000.0), 255.0);
        assert!(!w.contains(99.0) && w.contains(200.0));
    }

    #[test]
    fn jitter_is_uniform_enough() {
        let n = 10000;
        let mean: f32 = (0..n)
            .map(|i| jitter_fraction(7, i % 100, i / 100))
            .sum::<f32>()
            / n as f32;
        assert!((mean - 0.5).abs() < 0.02);
        assert!((0..n).all(|i| (0.0..1.0).contains(&jitter_fraction(3, i, 0))));
    }
}
