//! Tricubic B-spline reconstruction (`--interp cubic`) as eight trilinear
//! fetches (Sigg and Hadwiger, GPU Gems 2, ch. 20): along each axis the four
//! cubic B-spline weights of a sample's neighbourhood are folded into two
//! linear fetches, so a 4×4×4 filter costs 2×2×2 trilinear samples. The GPU
//! takes them from the texture unit's linear filtering; the CPU, and the
//! shader where it interpolates itself, from the same trilinear sampler as
//! `--interp linear`. Both renderers compute the weights here (and in its
//! WGSL mirror, `bspline_axes` in raycast.wgsl) with the same operations.
//!
//! The filter is the approximating cubic B-spline (smooth, C², it does not
//! pass through the voxel values: a lone voxel of value 1 reads (2/3)³ at its
//! centre) which reproduces constant and linear fields exactly. Outside the
//! grid the values are those of the nearest voxel (clamp to edge), because
//! the trilinear fetches clamp their positions to [0, dims − 1].
//!
//! Gradients (shading) are the derivative of the same spline, with the same
//! trick: along the differentiated axis the two derivative weights of each
//! pair share a sign, so they fold into one fetch as well (24 fetches for the
//! three components).
//!
//! A sample in cell i reads voxels i − 1 to i + 2: the blocks' one-voxel
//! apron holds them for samples inside a block, but not for one up to a
//! voxel past it (float rounding; what the apron is there for with linear
//! sampling), so empty-space skipping uses `Blocks::dilated`.

use crate::Vec3;

/// Along one axis: the two linear fetch positions (index coordinates) and
/// their weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Where the two fetches sit.
    pub h: [f32; 2],
    /// What each fetch weighs.
    pub g: [f32; 2],
}

/// The cell holding `x` (clamped to [0, max]) and the fraction across it.
#[inline(always)]
fn cell_of(x: f32, max: f32) -> (f32, f32) {
    let c = x.clamp(0.0, max);
    let i = c.floor();
    (i, c - i)
}

/// Four tap weights over voxels i − 1 .. i + 2 as two fetches: each pair's
/// weights share a sign, so each pair is one linear fetch between its voxels.
#[inline(always)]
fn fold(i: f32, w: [f32; 4]) -> Axis {
    let g0 = w[0] + w[1];
    let g1 = w[2] + w[3];
    Axis {
        h: [i - 1.0 + w[1] / g0, i + 1.0 + w[3] / g1],
        g: [g0, g1],
    }
}

/// The fetches of the B-spline along an axis of `max + 1` voxels, at index
/// coordinate `x` (clamped to [0, max]).
#[inline(always)]
pub fn value_axis(x: f32, max: f32) -> Axis {
    let (i, a) = cell_of(x, max);
    let b = 1.0 - a;
    let a2 = a * a;
    // w0 = (1 − a)³/6, w1 = (3a³ − 6a² + 4)/6, w2 = (−3a³ + 3a² + 3a + 1)/6,
    // w3 = a³/6; w0 + w1 ≥ 1/6 and w2 + w3 ≥ 1/6 on [0, 1]: no division by zero.
    fold(
        i,
        [
            b * b * b * (1.0 / 6.0),
            ((3.0 * a - 6.0) * a2 + 4.0) * (1.0 / 6.0),
            (((-3.0 * a + 3.0) * a + 3.0) * a + 1.0) * (1.0 / 6.0),
            a2 * a * (1.0 / 6.0),
        ],
    )
}

/// The fetches of the B-spline's derivative (per voxel) along an axis, as
/// `value_axis`: the first weight is negative, the second its opposite.
#[inline(always)]
pub fn derivative_axis(x: f32, max: f32) -> Axis {
    let (i, a) = cell_of(x, max);
    let b = 1.0 - a;
    // The weights' derivatives: −(1 − a)²/2, 3a²/2 − 2a, −3a²/2 + a + 1/2,
    // a²/2; the first pair sums to a² − a − 1/2 in [−3/4, −1/2].
    fold(
        i,
        [
            -0.5 * b * b,
            (1.5 * a - 2.0) * a,
            (-1.5 * a + 1.0) * a + 0.5,
            0.5 * a * a,
        ],
    )
}

/// The eight fetches weighted and summed, x innermost, then y, then z (the
/// order the shader keeps): `fetch` is the trilinear sample at a point.
#[inline(always)]
pub fn combine(mut fetch: impl FnMut(Vec3) -> f32, x: &Axis, y: &Axis, z: &Axis) -> f32 {
    let mut zs = [0.0f32; 2];
    for (k, out) in zs.iter_mut().enumerate() {
        let mut ys = [0.0f32; 2];
        for (j, row) in ys.iter_mut().enumerate() {
            let f0 = fetch(Vec3::new(x.h[0], y.h[j], z.h[k]));
            let f1 = fetch(Vec3::new(x.h[1], y.h[j], z.h[k]));
            *row = x.g[0] * f0 + x.g[1] * f1;
        }
        *out = y.g[0] * ys[0] + y.g[1] * ys[1];
    }
    z.g[0] * zs[0] + z.g[1] * zs[1]
}

/// The B-spline's value at `p` (index coordinates) of a grid whose largest
/// index is `max`, from trilinear `fetch`es.
#[inline(always)]
pub fn value(fetch: impl FnMut(Vec3) -> f32, p: Vec3, max: Vec3) -> f32 {
    combine(
        fetch,
        &value_axis(p.x, max.x),
        &value_axis(p.y, max.y),
        &value_axis(p.z, max.z),
    )
}

/// The B-spline's gradient at `p` in data units per world unit
/// (`inv_spacing` = 1 / spacing), from trilinear `fetch`es.
#[inline(always)]
pub fn gradient(mut fetch: impl FnMut(Vec3) -> f32, p: Vec3, max: Vec3, inv_spacing: Vec3) -> Vec3 {
    let v = [
        value_axis(p.x, max.x),
        value_axis(p.y, max.y),
        value_axis(p.z, max.z),
    ];
    let d = [
        derivative_axis(p.x, max.x),
        derivative_axis(p.y, max.y),
        derivative_axis(p.z, max.z),
    ];
    Vec3::new(
        combine(&mut fetch, &d[0], &v[1], &v[2]) * inv_spacing.x,
        combine(&mut fetch, &v[0], &d[1], &v[2]) * inv_spacing.y,
        combine(&mut fetch, &v[0], &v[1], &d[2]) * inv_spacing.z,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four weights of the spline at fraction `a`, straight from their
    /// definition, over the four voxels i − 1 .. i + 2.
    fn weights(a: f64) -> [f64; 4] {
        let b = 1.0 - a;
        [
            b * b * b / 6.0,
            (3.0 * a * a * a - 6.0 * a * a + 4.0) / 6.0,
            (-3.0 * a * a * a + 3.0 * a * a + 3.0 * a + 1.0) / 6.0,
            a * a * a / 6.0,
        ]
    }

    /// A 1-D signal read the eight-fetch way (linear fetches, clamped)
    /// against the four-tap filter with the edge voxel repeated.
    #[test]
    fn two_fetches_are_the_four_taps() {
        let s: Vec<f32> = vec![3.0, -1.0, 4.0, 1.0, -5.0, 9.0, 2.0];
        let max = (s.len() - 1) as f32;
        let lin = |x: f32| {
            let c = x.clamp(0.0, max);
            let i = (c.floor() as usize).min(s.len() - 2);
            let f = c - i as f32;
            s[i] + (s[i + 1] - s[i]) * f
        };
        let at = |i: i64| s[i.clamp(0, s.len() as i64 - 1) as usize] as f64;
        for n in 0..=60 {
            let x = n as f32 * 0.1;
            let ax = value_axis(x, max);
            let got = ax.g[0] * lin(ax.h[0]) + ax.g[1] * lin(ax.h[1]);
            let i = x.floor() as i64;
            let w = weights((x - x.floor()) as f64);
            let want: f64 = (0..4).map(|t| w[t] * at(i - 1 + t as i64)).sum();
            assert!((got as f64 - want).abs() < 1e-5, "x {x}: {got} against {want}");
            // The derivative the same way, against the derivative weights.
            let d = derivative_axis(x, max);
            let got = d.g[0] * lin(d.h[0]) + d.g[1] * lin(d.h[1]);
            let a = (x - x.floor()) as f64;
            let dw = [
                -(1.0 - a) * (1.0 - a) / 2.0,
                1.5 * a * a - 2.0 * a,
                -1.5 * a * a + a + 0.5,
                a * a / 2.0,
            ];
            let want: f64 = (0..4).map(|t| dw[t] * at(i - 1 + t as i64)).sum();
            assert!((got as f64 - want).abs() < 1e-5, "x {x}: d {got} against {want}");
        }
    }

    #[test]
    fn the_fetches_stay_in_their_pairs() {
        // a in [0, 1): at 1 the sample is in the next cell.
        for n in 0..100 {
            let a = n as f32 / 100.0;
            for ax in [value_axis(5.0 + a, 10.0), derivative_axis(5.0 + a, 10.0)] {
                assert!((4.0..=5.0).contains(&ax.h[0]), "{a}: {ax:?}");
                assert!((6.0..=7.0).contains(&ax.h[1]), "{a}: {ax:?}");
            }
            let v = value_axis(5.0 + a, 10.0);
            assert!((v.g[0] + v.g[1] - 1.0).abs() < 1e-6);
            let d = derivative_axis(5.0 + a, 10.0);
            assert!((d.g[0] + d.g[1]).abs() < 1e-6);
        }
    }

    /// A lone voxel of 1 reads (2/3)³ at its centre and (1/6)(2/3)² one
    /// voxel along an axis; a linear field is reproduced, with its gradient.
    #[test]
    fn known_values() {
        let n = 9usize;
        let max = Vec3::splat((n - 1) as f32);
        let grid = |f: &dyn Fn(usize, usize, usize) -> f32| {
            let mut v = vec![0.0f32; n * n * n];
            for z in 0..n {
                for y in 0..n {
                    for x in 0..n {
                        v[x + n * (y + n * z)] = f(x, y, z);
                    }
                }
            }
            v
        };
        let trilinear = |v: &Vec<f32>| {
            let v = v.clone();
            move |p: Vec3| {
                let c = [p.x, p.y, p.z].map(|t| t.clamp(0.0, (n - 1) as f32));
                let i = c.map(|t| (t.floor() as usize).min(n - 2));
                let f = [0, 1, 2].map(|a| c[a] - i[a] as f32);
                let at = |x: usize, y: usize, z: usize| v[x + n * (y + n * z)];
                let mut s = 0.0;
                for dz in 0..2 {
                    for dy in 0..2 {
                        for dx in 0..2 {
                            let w = (if dx == 1 { f[0] } else { 1.0 - f[0] })
                                * (if dy == 1 { f[1] } else { 1.0 - f[1] })
                                * (if dz == 1 { f[2] } else { 1.0 - f[2] });
                            s += w * at(i[0] + dx, i[1] + dy, i[2] + dz);
                        }
                    }
                }
                s
            }
        };
        let spike = grid(&|x, y, z| if (x, y, z) == (4, 4, 4) { 1.0 } else { 0.0 });
        let f = trilinear(&spike);
        let centre = value(&f, Vec3::splat(4.0), max);
        assert!((centre - 8.0 / 27.0).abs() < 1e-6, "{centre}");
        let side = value(&f, Vec3::new(5.0, 4.0, 4.0), max);
        assert!((side - 4.0 / 54.0).abs() < 1e-6, "{side}");
        assert!(value(&f, Vec3::new(6.0, 4.0, 4.0), max).abs() < 1e-7);

        let ramp = grid(&|x, y, z| 2.0 * x as f32 - 3.0 * y as f32 + 0.5 * z as f32 + 1.0);
        let f = trilinear(&ramp);
        for p in [Vec3::new(2.3, 3.7, 4.1), Vec3::new(1.0, 6.5, 2.25), Vec3::splat(4.0)] {
            let want = 2.0 * p.x - 3.0 * p.y + 0.5 * p.z + 1.0;
            let got = value(&f, p, max);
            assert!((got - want).abs() < 1e-4, "{p:?}: {got} against {want}");
            let g = gradient(&f, p, max, Vec3::new(1.0, 0.5, 2.0));
            assert!((g - Vec3::new(2.0, -1.5, 1.0)).length() < 1e-4, "{p:?}: {g:?}");
        }
    }
}
