//! Resizing renderings to the reference's size, cropping and enlarging the
//! region of finest detail.

use voxray_core::Image;

/// Resizes to `w`×`h`. Enlarging is bilinear with pixel centres aligned
/// (x + 0.5 maps to (x + 0.5)·sw/w, edges clamped: OpenGL's and OpenCV's
/// INTER_LINEAR); shrinking by a whole factor averages the k×k boxes
/// (supersampling); any other shrink is bilinear too.
pub fn resize(img: &Image, w: u32, h: u32) -> Image {
    if (w, h) == (img.width, img.height) {
        return img.clone();
    }
    let (sw, sh) = (img.width, img.height);
    if sw % w == 0 && sh % h == 0 && sw / w == sh / h && sw > w {
        return box_shrink(img, sw / w);
    }
    let mut out = Image::new(w, h);
    let (fx, fy) = (sw as f32 / w as f32, sh as f32 / h as f32);
    for y in 0..h {
        let v = ((y as f32 + 0.5) * fy - 0.5).clamp(0.0, (sh - 1) as f32);
        let (y0, ty) = (v.floor() as u32, v.fract());
        let y1 = (y0 + 1).min(sh - 1);
        for x in 0..w {
            let u = ((x as f32 + 0.5) * fx - 0.5).clamp(0.0, (sw - 1) as f32);
            let (x0, tx) = (u.floor() as u32, u.fract());
            let x1 = (x0 + 1).min(sw - 1);
            let (a, b, c, d) = (
                img.get(x0, y0),
                img.get(x1, y0),
                img.get(x0, y1),
                img.get(x1, y1),
            );
            let p = &mut out.pixels[(y * w + x) as usize];
            for k in 0..4 {
                let top = a[k] + (b[k] - a[k]) * tx;
                let bottom = c[k] + (d[k] - c[k]) * tx;
                p[k] = top + (bottom - top) * ty;
            }
        }
    }
    out
}

fn box_shrink(img: &Image, k: u32) -> Image {
    let (w, h) = (img.width / k, img.height / k);
    let mut out = Image::new(w, h);
    let norm = 1.0 / (k * k) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut s = [0.0f32; 4];
            for dy in 0..k {
                for dx in 0..k {
                    let p = img.get(x * k + dx, y * k + dy);
                    for c in 0..4 {
                        s[c] += p[c];
                    }
                }
            }
            out.pixels[(y * w + x) as usize] = s.map(|v| v * norm);
        }
    }
    out
}

/// A rectangle of pixels: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Rect {
    /// Left edge, in pixels from the image's left.
    pub x: u32,
    /// Top edge, in pixels from the image's top.
    pub y: u32,
    /// Width in pixels.
    pub w: u32,
    /// Height in pixels.
    pub h: u32,
}

/// The square of side `side` where the reference has the most fine detail:
/// the largest sum of |Laplacian| of its luma (thin structures such as the
/// lobster's legs score high; smooth shading and single edges score less).
/// Ties go to the first window in reading order, so the choice is stable.
pub fn finest_detail(rgb: &[u8], w: u32, h: u32, side: u32) -> Rect {
    let (wu, hu) = (w as usize, h as usize);
    let side = side.min(w).min(h).max(1);
    let luma = crate::metrics::luminance(rgb);
    let mut lap = vec![0.0f64; wu * hu];
    for y in 1..hu.saturating_sub(1) {
        for x in 1..wu.saturating_sub(1) {
            let i = y * wu + x;
            lap[i] =
                (4.0 * luma[i] - luma[i - 1] - luma[i + 1] - luma[i - wu] - luma[i + wu]).abs();
        }
    }
    // Summed-area table, one row and column of zeros in front.
    let mut sat = vec![0.0f64; (wu + 1) * (hu + 1)];
    for y in 0..hu {
        let mut row = 0.0;
        for x in 0..wu {
            row += lap[y * wu + x];
            sat[(y + 1) * (wu + 1) + x + 1] = sat[y * (wu + 1) + x + 1] + row;
        }
    }
    let sum = |x: usize, y: usize, s: usize| {
        let at = |xx: usize, yy: usize| sat[yy * (wu + 1) + xx];
        at(x + s, y + s) - at(x, y + s) - at(x + s, y) + at(x, y)
    };
    let stride = (side / 8).max(1) as usize;
    let s = side as usize;
    let mut best = (f64::NEG_INFINITY, 0, 0);
    for y in (0..=hu - s).step_by(stride) {
        for x in (0..=wu - s).step_by(stride) {
            let v = sum(x, y, s);
            if v > best.0 {
                best = (v, x, y);
            }
        }
    }
    Rect {
        x: best.1 as u32,
        y: best.2 as u32,
        w: side,
        h: side,
    }
}

/// The pixels of `r` from an RGB image `w` wide, each repeated `k`×`k`
/// times (nearest neighbour: the pixels stay visible as pixels).
pub fn crop_enlarge(rgb: &[u8], w: u32, r: Rect, k: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((r.w * r.h * k * k * 3) as usize);
    for y in 0..r.h * k {
        for x in 0..r.w * k {
            let i = (((r.y + y / k) * w + r.x + x / k) * 3) as usize;
            out.extend_from_slice(&rgb[i..i + 3]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: u32, h: u32) -> Image {
        let mut img = Image::new(w, h);
        for y in 0..h {
            for x in 0..w {
                img.pixels[(y * w + x) as usize] = [x as f32, y as f32, 0.0, 1.0];
            }
        }
        img
    }

    #[test]
    fn bilinear_enlarging_keeps_a_linear_ramp_linear() {
        let big = resize(&ramp(4, 4), 8, 8);
        // Interior output pixel centre x + 0.5 maps to source (x + 0.5)/2 − 0.5.
        for x in 1..7 {
            let expect = ((x as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, 3.0);
            assert!((big.get(x, 3)[0] - expect).abs() < 1e-6);
        }
        assert_eq!(big.get(0, 0)[0], 0.0);
        assert_eq!(big.get(7, 7)[1], 3.0);
    }

    #[test]
    fn whole_factor_shrinking_averages_boxes() {
        let small = resize(&ramp(4, 4), 2, 2);
        assert_eq!(small.get(0, 0), [0.5, 0.5, 0.0, 1.0]);
        assert_eq!(small.get(1, 1), [2.5, 2.5, 0.0, 1.0]);
    }

    #[test]
    fn the_detail_window_finds_the_busy_corner() {
        let (w, h) = (32u32, 32u32);
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        for y in 20..28 {
            for x in 4..12 {
                let v = if (x + y) % 2 == 0 { 255 } else { 0 };
                let i = ((y * w + x) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&[v, v, v]);
            }
        }
        let r = finest_detail(&rgb, w, h, 8);
        assert!(
            r.x <= 8 && r.x + 8 > 8 && r.y <= 24 && r.y + 8 > 24,
            "{r:?}"
        );
    }

    #[test]
    fn crop_enlarge_repeats_pixels() {
        let rgb: Vec<u8> = (0..4 * 4).flat_map(|i| [i as u8, 0, 0]).collect();
        let r = Rect {
            x: 1,
            y: 1,
            w: 2,
            h: 1,
        };
        let out = crop_enlarge(&rgb, 4, r, 2);
        let reds: Vec<u8> = out.chunks(3).map(|p| p[0]).collect();
        assert_eq!(reds, vec![5, 5, 6, 6, 5, 5, 6, 6]);
    }
}
