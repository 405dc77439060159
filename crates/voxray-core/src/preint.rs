//! Pre-integrated transfer functions (Engel, Kraus and Ertl 2001): a 2-D
//! table of what a whole ray segment contributes, indexed by the values at
//! its two ends, so that a thin feature of the transfer function between
//! two samples still shows (no "slicing" rings at coarse steps).
//!
//! Entry (front, back) is the colour and opacity of a segment one step
//! long along which the value runs linearly from table coordinate `front`
//! to `back`, integrated with self-attenuation: the segment is cut at every
//! half table coordinate it crosses (one sub-segment per table entry it
//! passes, one for a segment of one value), each sub-segment takes the
//! transfer function's α there with the opacity correction for its length,
//! and they are composited front to back. On the diagonal (a segment of one
//! value) an entry is the one-dimensional table's, opacity-corrected for
//! the step: `correct_opacity(α, step)`, colour × that opacity.
//!
//! Colours are premultiplied (the segment's colour weighted by its own
//! opacity); a renderer adds `transmittance × colour` and multiplies the
//! transmittance by 1 − α, as for one sample.

use crate::math::{correct_opacity, table_lookup};
use crate::tf::TABLE_SIZE;
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// Entries per axis of the pre-integrated table.
pub const SIZE: usize = TABLE_SIZE;

/// A pre-integrated table for one transfer function and step.
#[derive(Clone, PartialEq)]
pub struct Preintegrated {
    /// Entry (front, back) at `front * SIZE + back`: premultiplied RGB, α.
    pub entries: Vec<[f32; 4]>,
    /// The one-dimensional table it was built from (α with the exponent,
    /// not corrected): which values have opacity at all.
    pub base: [[f32; 4]; TABLE_SIZE],
    /// The segment length the table integrates, in the base table's unit
    /// of opacity (the step with opacity correction, else 1).
    pub length: f32,
}

impl std::fmt::Debug for Preintegrated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Preintegrated {{ {SIZE}×{SIZE}, length {} }}", self.length)
    }
}

impl Preintegrated {
    /// The table for `base` (α per unit step, exponent applied, not
    /// corrected) over segments of `length` units. The same inputs give the
    /// same bits (rows in parallel, each entry on its own).
    pub fn build(base: &[[f32; 4]; TABLE_SIZE], length: f32) -> Preintegrated {
        // The sub-segments sit at half coordinates h + 0.5 (h = 0..254):
        // there, the colour and ln(1 − α), so each sub-segment costs one exp.
        let half: Vec<([f32; 3], f32)> = (0..SIZE - 1)
            .map(|h| {
                let e = table_lookup(base, h as f32 + 0.5);
                ([e[0], e[1], e[2]], ln_transmittance(e[3]))
            })
            .collect();
        let mut entries = vec![[0.0f32; 4]; SIZE * SIZE];
        entries
            .par_chunks_mut(SIZE)
            .enumerate()
            .for_each(|(front, row)| {
                for (back, e) in row.iter_mut().enumerate() {
                    *e = if front == back {
                        let b = base[front];
                        let a = correct_opacity(b[3], length);
                        [b[0] * a, b[1] * a, b[2] * a, a]
                    } else {
                        segment(&half, front, back, length)
                    };
                }
            });
        Preintegrated {
            entries,
            base: *base,
            length,
        }
    }

    /// The table for `base` and `length`, from a small cache of recent
    /// ones: a table costs tens of milliseconds, and a viewer resolves
    /// its settings every frame.
    pub fn cached(base: &[[f32; 4]; TABLE_SIZE], length: f32) -> Arc<Preintegrated> {
        static CACHE: Mutex<Vec<Arc<Preintegrated>>> = Mutex::new(Vec::new());
        let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = cache
            .iter()
            .position(|t| t.length.to_bits() == length.to_bits() && bits_equal(&t.base, base))
        {
            let t = cache.remove(i);
            cache.push(t.clone());
            return t;
        }
        let t = Arc::new(Preintegrated::build(base, length));
        if cache.len() >= 4 {
            cache.remove(0);
        }
        cache.push(t.clone());
        t
    }

    /// Bilinear lookup at table coordinates `front`, `back` in [0, 255]
    /// (entry i at i), as `table_lookup` along each axis: back first, then
    /// front. The GPU's `preint_lookup` mirrors it operation for operation.
    #[inline(always)]
    pub fn lookup(&self, front: f32, back: f32) -> [f32; 4] {
        let (i, fi) = split(front);
        let (j, fj) = split(back);
        let e = |a: usize, b: usize| self.entries[a * SIZE + b];
        let lerp = |a: [f32; 4], b: [f32; 4], f: f32| {
            [
                a[0] + (b[0] - a[0]) * f,
                a[1] + (b[1] - a[1]) * f,
                a[2] + (b[2] - a[2]) * f,
                a[3] + (b[3] - a[3]) * f,
            ]
        };
        let near = lerp(e(i, j), e(i, j + 1), fj);
        let far = lerp(e(i + 1, j), e(i + 1, j + 1), fj);
        lerp(near, far, fi)
    }

    /// Table coordinates at or below `.0` and at or above `.1` have no
    /// opacity in the base table: a segment whose two ends both lie on one
    /// such side looks up exactly 0 (every entry it reads integrates only
    /// transparent values, or has weight 0).
    pub fn opaque_stretch(&self) -> (f32, f32) {
        match (
            self.base.iter().position(|e| e[3] > 0.0),
            self.base.iter().rposition(|e| e[3] > 0.0),
        ) {
            (Some(first), Some(last)) => (first as f32 - 1.0, last as f32 + 1.0),
            _ => (f32::INFINITY, f32::NEG_INFINITY),
        }
    }
}

/// A segment shorter than the table's (a ray's last): the opacity corrected
/// down to `fraction` of the step and the premultiplied colour scaled with
/// it, the rule both renderers apply.
#[inline(always)]
pub fn shorten(e: [f32; 4], fraction: f32) -> [f32; 4] {
    let a = e[3];
    let short = 1.0 - (1.0 - a).powf(fraction);
    let s = short / a;
    [e[0] * s, e[1] * s, e[2] * s, short]
}

/// `x` in [0, 255] as an entry (at most 254) and the fraction past it.
#[inline(always)]
fn split(x: f32) -> (usize, f32) {
    let x = x.clamp(0.0, 255.0);
    let i = (x as i32).min(254);
    (i as usize, x - i as f32)
}

/// ln(1 − α): the transmittance of one unit, as an exponent (−∞ for α = 1).
fn ln_transmittance(a: f32) -> f32 {
    (1.0 - a.clamp(0.0, 1.0)).ln()
}

/// One entry off the diagonal: the sub-segments from `front` to `back`,
/// one per half coordinate crossed, composited front to back.
fn segment(half: &[([f32; 3], f32)], front: usize, back: usize, length: f32) -> [f32; 4] {
    let n = front.abs_diff(back);
    let sub = length / n as f32;
    let mut rgb = [0.0f32; 3];
    let mut trans = 1.0f32;
    let mut take = |h: usize| {
        let (c, ln_t) = half[h];
        // 1 − exp(x) without the cancellation of small opacities.
        let a = -(ln_t * sub).exp_m1();
        let w = trans * a;
        rgb[0] += w * c[0];
        rgb[1] += w * c[1];
        rgb[2] += w * c[2];
        trans *= 1.0 - a;
    };
    if back > front {
        (front..back).for_each(&mut take);
    } else {
        (back..front).rev().for_each(&mut take);
    }
    [rgb[0], rgb[1], rgb[2], 1.0 - trans]
}

fn bits_equal(a: &[[f32; 4]; TABLE_SIZE], b: &[[f32; 4]; TABLE_SIZE]) -> bool {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> [[f32; 4]; TABLE_SIZE] {
        let mut t = [[0.0f32; 4]; TABLE_SIZE];
        for (i, e) in t.iter_mut().enumerate() {
            let x = i as f32 / 255.0;
            *e = [x, 1.0 - x, 0.5, 0.6 * x];
        }
        t
    }

    #[test]
    fn the_diagonal_is_the_corrected_one_dimensional_table() {
        let base = ramp();
        let p = Preintegrated::build(&base, 2.0);
        for i in [0usize, 1, 77, 200, 255] {
            let e = p.lookup(i as f32, i as f32);
            let a = correct_opacity(base[i][3], 2.0);
            assert!((e[3] - a).abs() < 1e-6, "{i}: {} vs {a}", e[3]);
            assert!((e[0] - base[i][0] * a).abs() < 1e-6);
            assert_eq!(p.entries[i * SIZE + i][3], a);
        }
    }

    #[test]
    fn a_segment_through_a_thin_spike_has_its_opacity_whatever_its_ends() {
        // One opaque entry (128) between transparent ones: a segment from 0 to
        // 255 crosses it; a sample at either end would miss it.
        let mut base = [[0.0f32; 4]; TABLE_SIZE];
        base[128] = [1.0, 0.0, 0.0, 0.5];
        let p = Preintegrated::build(&base, 1.0);
        let up = p.lookup(0.0, 255.0);
        let down = p.lookup(255.0, 0.0);
        // The spike's hat (α 0.25 at 127.5 and 128.5) over 2 of 255 sub-segments.
        let a = 1.0 - (1.0 - correct_opacity(0.25, 1.0 / 255.0)).powi(2);
        assert!((up[3] - a).abs() < 1e-6, "{} vs {a}", up[3]);
        assert_eq!(up[3], down[3], "the opacity does not depend on the direction");
        assert!(up[0] > 0.0 && up[1] == 0.0);
        // Both ends transparent, on one side of the spike: nothing.
        assert_eq!(p.lookup(0.0, 126.0), [0.0; 4]);
        assert_eq!(p.lookup(130.5, 255.0), [0.0; 4]);
        assert_eq!(p.opaque_stretch(), (127.0, 129.0));
    }

    #[test]
    fn the_opacity_of_a_segment_is_that_of_its_values_integrated() {
        // A constant opacity per unit: any segment has the opacity of one
        // value over the segment's length, whatever values it runs through.
        let base = [[0.2f32, 0.4, 0.6, 0.3]; TABLE_SIZE];
        let p = Preintegrated::build(&base, 0.7);
        let a = correct_opacity(0.3, 0.7);
        for (f, b) in [(0.0, 255.0), (10.0, 11.0), (200.0, 3.0), (5.5, 90.25)] {
            let e = p.lookup(f, b);
            // 255 sub-segments composited in f32: a few ulps of rounding each.
            assert!((e[3] - a).abs() < 1e-5, "({f}, {b}): {} vs {a}", e[3]);
            assert!((e[0] - 0.2 * a).abs() < 1e-5);
        }
    }

    #[test]
    fn the_cache_gives_the_table_it_would_build() {
        let base = ramp();
        let a = Preintegrated::cached(&base, 1.5);
        let b = Preintegrated::cached(&base, 1.5);
        assert!(Arc::ptr_eq(&a, &b));
        assert!(*a == Preintegrated::build(&base, 1.5));
        let c = Preintegrated::cached(&base, 2.5);
        assert!(!Arc::ptr_eq(&a, &c));
    }

    #[test]
    fn shortening_matches_the_opacity_correction() {
        let e = [0.25, 0.125, 0.0, 0.5];
        let s = shorten(e, 0.5);
        assert_eq!(s[3], 1.0 - 0.5f32.powf(0.5));
        assert!((s[0] / s[3] - 0.5).abs() < 1e-6);
    }
}
