//! Small image helpers: the pixels a ray hit, differences, PNG sizes.

use std::path::Path;
use voxray_core::Image;

/// The pixels whose ray met the box (alpha above 0): (x, y, RGBA).
pub fn hits(img: &Image) -> impl Iterator<Item = (u32, u32, [f32; 4])> + '_ {
    (0..img.height)
        .flat_map(move |y| (0..img.width).map(move |x| (x, y, img.get(x, y))))
        .filter(|p| p.2[3] > 0.0)
}

/// The hit pixels, which must be at least `at_least` (so that a test looping
/// over them cannot pass on an empty image). `what` names the image.
pub fn hits_at_least(img: &Image, at_least: usize, what: &str) -> Vec<(u32, u32, [f32; 4])> {
    let h: Vec<_> = hits(img).collect();
    assert!(
        h.len() >= at_least,
        "{what}: {} pixels hit the volume, expected at least {at_least} (of {}×{})",
        h.len(),
        img.width,
        img.height
    );
    h
}

/// How far two float images are apart, over the colour channels (clamped to
/// [0, 1], as 8-bit output would be).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Difference {
    /// Mean absolute difference per channel.
    pub mean: f64,
    /// The largest difference of any channel.
    pub max: f64,
    /// Share of pixels with a channel more than the given delta off.
    pub share_over: f64,
}

/// `Difference` of the RGB channels of `a` and `b` (the same size), counting
/// pixels with a channel more than `delta` off.
pub fn difference(a: &Image, b: &Image, delta: f32) -> Difference {
    assert_eq!((a.width, a.height), (b.width, b.height), "image sizes");
    let (mut sum, mut max, mut over) = (0.0f64, 0.0f64, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let mut far = false;
        for k in 0..3 {
            let d = (p[k].clamp(0.0, 1.0) - q[k].clamp(0.0, 1.0)).abs();
            sum += d as f64;
            max = max.max(d as f64);
            far |= d > delta;
        }
        over += far as usize;
    }
    let n = a.pixels.len().max(1);
    Difference {
        mean: sum / (n * 3) as f64,
        max,
        share_over: over as f64 / n as f64,
    }
}

/// Mean absolute difference of two byte buffers (8-bit pixels) of one length.
pub fn mean_abs_u8(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y) as f64)
        .sum::<f64>()
        / a.len().max(1) as f64
}

/// Width and height from a PNG's IHDR chunk (the first 24 bytes), checking
/// the signature.
pub fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(b.len() >= 24, "{}: too short for a PNG", path.display());
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG signature",
        path.display()
    );
    assert_eq!(&b[8..12], &13u32.to_be_bytes(), "IHDR length");
    assert_eq!(&b[12..16], b"IHDR", "first chunk must be IHDR");
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    (w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_and_differences() {
        let mut a = Image::new(4, 2);
        a.pixels[1] = [0.5, 0.5, 0.5, 1.0];
        a.pixels[6] = [1.0, 0.0, 0.0, 0.5];
        assert_eq!(
            hits(&a).map(|p| (p.0, p.1)).collect::<Vec<_>>(),
            [(1, 0), (2, 1)]
        );
        assert_eq!(hits_at_least(&a, 2, "a").len(), 2);
        let mut b = a.clone();
        b.pixels[1][0] = 0.75;
        let d = difference(&a, &b, 0.1);
        assert_eq!(d.max, 0.25);
        assert_eq!(d.share_over, 1.0 / 8.0);
        assert!((d.mean - 0.25 / 24.0).abs() < 1e-12);
        assert_eq!(mean_abs_u8(&[0, 10], &[4, 10]), 2.0);
    }

    #[test]
    #[should_panic(expected = "0 pixels hit the volume, expected at least 1")]
    fn an_empty_image_has_no_hits() {
        hits_at_least(&Image::new(3, 3), 1, "empty");
    }
}
