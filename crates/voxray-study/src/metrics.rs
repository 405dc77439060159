//! Image error metrics against a reference: PSNR and SSIM on 8-bit RGB, and
//! the pictures that show where two images differ.

/// PSNR written to files and plots in place of +∞ (identical images).
pub const PSNR_CAP_DB: f64 = 100.0;

/// Peak signal-to-noise ratio in dB over the three 8-bit channels
/// (MAX = 255). +∞ when the images are identical.
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len(), "PSNR needs images of one size");
    let se: u64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x as i64 - y as i64;
            (d * d) as u64
        })
        .sum();
    if se == 0 {
        return f64::INFINITY;
    }
    let mse = se as f64 / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// PSNR with +∞ replaced by [`PSNR_CAP_DB`], for tables, files and plots.
pub fn capped(psnr_db: f64) -> f64 {
    psnr_db.min(PSNR_CAP_DB)
}

/// Luma of 8-bit RGB (Rec. 709 weights on the stored values, 0..255).
pub fn luminance(rgb: &[u8]) -> Vec<f64> {
    rgb.chunks_exact(3)
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect()
}

/// The Gaussian window of Wang et al. (2004): 11 taps, σ = 1.5, normalised.
fn gaussian_taps(n: usize, sigma: f64) -> Vec<f64> {
    let c = (n as f64 - 1.0) / 2.0;
    let w: Vec<f64> = (0..n)
        .map(|i| (-((i as f64 - c).powi(2)) / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|x| x / s).collect()
}

/// Separable "valid" filtering: the output covers only the positions where
/// the whole window lies inside the image, as in the reference implementation.
fn filter_valid(img: &[f64], w: usize, h: usize, taps: &[f64]) -> (Vec<f64>, usize, usize) {
    let n = taps.len();
    let (ow, oh) = (w + 1 - n, h + 1 - n);
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        let line = &img[y * w..(y + 1) * w];
        for x in 0..ow {
            rows[y * ow + x] = taps.iter().zip(&line[x..x + n]).map(|(t, v)| t * v).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            out[y * ow + x] = taps
                .iter()
                .enumerate()
                .map(|(k, t)| t * rows[(y + k) * ow + x])
                .sum();
        }
    }
    (out, ow, oh)
}

/// Mean structural similarity (Wang, Bovik, Sheikh, Simoncelli 2004) of two
/// 8-bit RGB images on their luma: Gaussian 11×11 window with σ = 1.5,
/// K1 = 0.01, K2 = 0.03, L = 255. Images smaller than the window use one
/// as wide as the smaller side. Lies in [−1, 1]; 1 only for equal images.
pub fn ssim(a: &[u8], b: &[u8], width: u32, height: u32) -> f64 {
    let (w, h) = (width as usize, height as usize);
    assert_eq!(a.len(), w * h * 3, "SSIM: first image is not {w}×{h} RGB");
    assert_eq!(b.len(), w * h * 3, "SSIM: second image is not {w}×{h} RGB");
    if w == 0 || h == 0 {
        return 1.0;
    }
    let n = 11.min(w).min(h);
    let taps = gaussian_taps(n, 1.5 * n as f64 / 11.0);
    let (x, y) = (luminance(a), luminance(b));
    let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
    let yy: Vec<f64> = y.iter().map(|v| v * v).collect();
    let xy: Vec<f64> = x.iter().zip(&y).map(|(p, q)| p * q).collect();
    let (mx, _, _) = filter_valid(&x, w, h, &taps);
    let (my, _, _) = filter_valid(&y, w, h, &taps);
    let (sxx, _, _) = filter_valid(&xx, w, h, &taps);
    let (syy, _, _) = filter_valid(&yy, w, h, &taps);
    let (sxy, _, _) = filter_valid(&xy, w, h, &taps);
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let total: f64 = (0..mx.len())
        .map(|i| {
            let (ux, uy) = (mx[i], my[i]);
            let vx = sxx[i] - ux * ux;
            let vy = syy[i] - uy * uy;
            let cxy = sxy[i] - ux * uy;
            ((2.0 * ux * uy + c1) * (2.0 * cxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
        })
        .sum();
    (total / mx.len() as f64).clamp(-1.0, 1.0)
}

/// Mean of the alpha channel: how opaque an image is on average.
pub fn mean_alpha(image: &voxray_core::Image) -> f64 {
    let n = image.pixels.len().max(1) as f64;
    image.pixels.iter().map(|p| p[3] as f64).sum::<f64>() / n
}

/// A difference image for reading by eye: the largest channel difference
/// per pixel, amplified ×`gain` and coloured black → red → yellow → white,
/// so small errors show and large ones stand out.
pub fn diff_heat(a: &[u8], b: &[u8], gain: f32) -> Vec<u8> {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .flat_map(|(p, q)| {
            let d = (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0);
            heat((d as f32 * gain / 255.0).min(1.0))
        })
        .collect()
}

/// Black (0) → red (1/3) → yellow (2/3) → white (1).
pub fn heat(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) * 3.0;
    let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [c(t), c(t - 1.0), c(t - 2.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(n: usize, seed: u32) -> Vec<u8> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1664525).wrapping_add(1013904223);
                (s >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn psnr_of_an_image_with_itself_is_infinite() {
        let a = noise(32 * 32 * 3, 1);
        assert_eq!(psnr(&a, &a), f64::INFINITY);
        assert_eq!(capped(psnr(&a, &a)), PSNR_CAP_DB);
    }

    #[test]
    fn psnr_of_a_known_error() {
        // Every channel off by 1: MSE 1, PSNR = 20·log10(255).
        let a = vec![100u8; 300];
        let b = vec![101u8; 300];
        assert!((psnr(&a, &b) - 20.0 * 255f64.log10()).abs() < 1e-9);
    }

    #[test]
    fn ssim_is_one_for_equal_images_and_in_range_otherwise() {
        let a = noise(40 * 30 * 3, 7);
        assert!((ssim(&a, &a, 40, 30) - 1.0).abs() < 1e-12);
        let b = noise(40 * 30 * 3, 8);
        let s = ssim(&a, &b, 40, 30);
        assert!((-1.0..1.0).contains(&s), "{s}");
        // The negative of an image correlates negatively with it.
        let inv: Vec<u8> = a.iter().map(|v| 255 - v).collect();
        let s = ssim(&a, &inv, 40, 30);
        assert!((-1.0..0.0).contains(&s), "{s}");
    }

    #[test]
    fn ssim_falls_as_noise_grows() {
        let a: Vec<u8> = (0..64 * 64)
            .flat_map(|i| {
                let v = ((i % 64) * 4) as u8;
                [v, v, v]
            })
            .collect();
        let n = noise(a.len(), 3);
        let noisy = |amp: i32| -> Vec<u8> {
            a.iter()
                .zip(&n)
                .map(|(&v, &r)| (v as i32 + (r as i32 - 128) * amp / 128).clamp(0, 255) as u8)
                .collect()
        };
        let (s1, s2) = (ssim(&a, &noisy(5), 64, 64), ssim(&a, &noisy(40), 64, 64));
        assert!(s1 > s2 && s1 < 1.0, "{s1} {s2}");
    }

    #[test]
    fn tiny_images_use_a_smaller_window() {
        let a = noise(5 * 4 * 3, 2);
        assert!((ssim(&a, &a, 5, 4) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn heat_ramp_ends() {
        assert_eq!(heat(0.0), [0, 0, 0]);
        assert_eq!(heat(1.0), [255, 255, 255]);
        assert_eq!(heat(1.0 / 3.0), [255, 0, 0]);
    }
}
