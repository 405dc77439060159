//! Rendered images: float RGBA, row 0 at the top. Colour is already composited
//! over the background; alpha is the accumulated opacity.

use crate::error::{Error, Result};
use std::path::Path;

/// A rendered image: `width`×`height` float RGBA pixels, each channel 0..1.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGBA per pixel, row by row from the top: colour composited over the
    /// background, alpha the accumulated opacity.
    pub pixels: Vec<[f32; 4]>,
}

impl Image {
    /// A `width`×`height` image of transparent black.
    pub fn new(width: u32, height: u32) -> Self {
        Image {
            width,
            height,
            pixels: vec![[0.0; 4]; width as usize * height as usize],
        }
    }
    /// Pixel (x, y), row 0 at the top.
    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }
    /// 8-bit RGB, rounded, clamped.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.pixels
            .iter()
            .flat_map(|p| [p[0], p[1], p[2]].map(to_u8))
            .collect()
    }
    /// 8-bit RGBA, rounded, clamped: colour and opacity, what golden images hold.
    pub fn to_rgba8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|p| p.map(to_u8)).collect()
    }
    /// An 8-bit RGB PNG (the colour is already composited over the background).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        write_png_rgb8(path, self.width, self.height, &self.to_rgb8())
    }
    /// A PNG with the alpha channel (the accumulated opacity) kept.
    pub fn save_png_rgba(&self, path: impl AsRef<Path>) -> Result<()> {
        write_png_rgba8(path, self.width, self.height, &self.to_rgba8())
    }
    /// float32 H×W×4 in numpy's .npy format (version 1.0).
    pub fn save_npy(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut header = format!(
            "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}, 4), }}",
            self.height, self.width
        );
        // Magic (6) + version (2) + length (2) + header + '\n' pads to 64 bytes.
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = Vec::with_capacity(10 + header.len() + self.pixels.len() * 16);
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        for p in &self.pixels {
            for c in p {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        std::fs::write(path, out).map_err(|e| Error::io(path, e))
    }
    /// Saves as PNG or .npy by the extension.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => self.save_png(path),
            Some("npy") => self.save_npy(path),
            _ => Err(Error::file(path, "output must end in .png or .npy")),
        }
    }
}

/// A channel in [0, 1] as 8 bits: `(v.clamp(0, 1) × 255).round()` (half
/// away from zero; NaN → 0), computed without `round`, which is a library
/// call on baseline x86-64: the truncation and the fraction are exact for
/// values below 256, so the result is the same to the bit (a test checks).
/// Through i32, which SSE2 converts four at a time (u32 it cannot).
#[inline]
pub fn to_u8(v: f32) -> u8 {
    let y = v.clamp(0.0, 1.0) * 255.0;
    let i = y as i32; // truncates; NaN → 0
    let up = (y - i as f32 >= 0.5) as i32;
    (i + up) as u8
}

/// Writes 8-bit RGB samples (`width`×`height`×3, rows from the top) as a PNG.
pub fn write_png_rgb8(path: impl AsRef<Path>, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_png(path, width, height, rgb, png::ColorType::Rgb)
}

/// Writes 8-bit RGBA samples (`width`×`height`×4, rows from the top) as a PNG.
pub fn write_png_rgba8(path: impl AsRef<Path>, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    write_png(path, width, height, rgba, png::ColorType::Rgba)
}

fn write_png(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    data: &[u8],
    color: png::ColorType,
) -> Result<()> {
    let path = path.as_ref();
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(color);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .map_err(|e| Error::file(path, e.to_string()))?;
    w.write_image_data(data)
        .map_err(|e| Error::file(path, e.to_string()))?;
    w.finish().map_err(|e| Error::file(path, e.to_string()))?;
    Ok(())
}

/// A decoded 8-bit PNG: size, samples per pixel (1 grey, 2 grey + alpha,
/// 3 RGB, 4 RGBA) and the samples, row by row.
struct DecodedPng {
    width: u32,
    height: u32,
    channels: usize,
    samples: Vec<u8>,
}

fn read_png(path: &Path) -> Result<DecodedPng> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec
        .read_info()
        .map_err(|e| Error::file(path, e.to_string()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| Error::file(path, e.to_string()))?;
    buf.truncate(info.buffer_size());
    let channels = info.color_type.samples();
    if !(1..=4).contains(&channels) {
        return Err(Error::file(path, "unexpected PNG layout"));
    }
    Ok(DecodedPng {
        width: info.width,
        height: info.height,
        channels,
        samples: buf,
    })
}

/// Reads a PNG as 8-bit RGB (alpha dropped): (width, height, bytes).
pub fn read_png_rgb8(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<u8>)> {
    let png = read_png(path.as_ref())?;
    let rgb = match png.channels {
        3 => png.samples,
        4 => png
            .samples
            .chunks(4)
            .flat_map(|c| [c[0], c[1], c[2]])
            .collect(),
        1 => png.samples.iter().flat_map(|&g| [g, g, g]).collect(),
        _ => png
            .samples
            .chunks(2)
            .flat_map(|c| [c[0], c[0], c[0]])
            .collect(),
    };
    Ok((png.width, png.height, rgb))
}

/// Reads a PNG as 8-bit RGBA (opaque where the file has no alpha): (width,
/// height, bytes).
pub fn read_png_rgba8(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<u8>)> {
    let png = read_png(path.as_ref())?;
    Ok((png.width, png.height, rgba_of(png.channels, png.samples)))
}

fn rgba_of(channels: usize, samples: Vec<u8>) -> Vec<u8> {
    match channels {
        4 => samples,
        3 => samples
            .chunks(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        1 => samples.iter().flat_map(|&g| [g, g, g, 255]).collect(),
        _ => samples
            .chunks(2)
            .flat_map(|c| [c[0], c[0], c[0], c[1]])
            .collect(),
    }
}

/// The image tolerance, in three parts: a channel *differs* when it is more
/// than `channel_delta` (of 255) off; at most `max_share` of the pixels may
/// have a channel that differs; and no channel of any pixel may be more than
/// `max_delta` off. The share bounds a drift spread over the picture, the cap
/// a few pixels gone badly wrong (without it, `max_share` of the pixels could
/// differ by any amount).
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// A channel differs when it is more than this off, of 255.
    pub channel_delta: u8,
    /// The largest share of pixels (0..1) that may have a channel that differs.
    pub max_share: f64,
    /// No channel of any pixel may be more than this off, of 255.
    pub max_delta: u8,
}

impl Tolerance {
    /// The same bytes.
    pub const EXACT: Tolerance = Tolerance {
        channel_delta: 0,
        max_share: 0.0,
        max_delta: 0,
    };
}

/// How two 8-bit images differ (`compare_u8`).
#[derive(Clone, Copy, Debug)]
pub struct Comparison {
    /// The largest difference of any channel of any pixel, of 255.
    pub max_delta: u8,
    /// Mean absolute difference per channel, of 255.
    pub mean_abs: f64,
    /// Share of pixels with a channel past the tolerance's delta.
    pub share_over: f64,
}

impl Comparison {
    /// Whether this comparison is within `tol`.
    pub fn within(&self, tol: Tolerance) -> bool {
        self.share_over <= tol.max_share && self.max_delta <= tol.max_delta
    }
}

/// Compares two 8-bit images of `channels` samples per pixel, sample by sample.
pub fn compare_u8(a: &[u8], b: &[u8], channels: usize, channel_delta: u8) -> Comparison {
    assert_eq!(a.len(), b.len());
    let (mut max_delta, mut sum, mut over) = (0u8, 0u64, 0usize);
    for (pa, pb) in a.chunks(channels).zip(b.chunks(channels)) {
        let mut px_over = false;
        for (x, y) in pa.iter().zip(pb) {
            let d = x.abs_diff(*y);
            max_delta = max_delta.max(d);
            sum += d as u64;
            px_over |= d > channel_delta;
        }
        over += px_over as usize;
    }
    let n = (a.len() / channels).max(1);
    Comparison {
        max_delta,
        mean_abs: sum as f64 / a.len().max(1) as f64,
        share_over: over as f64 / n as f64,
    }
}

/// `compare_u8` for 8-bit RGB (3 samples per pixel).
pub fn compare_rgb8(a: &[u8], b: &[u8], channel_delta: u8) -> Comparison {
    compare_u8(a, b, 3, channel_delta)
}

/// `compare_u8` for 8-bit RGBA (4 samples per pixel).
pub fn compare_rgba8(a: &[u8], b: &[u8], channel_delta: u8) -> Comparison {
    compare_u8(a, b, 4, channel_delta)
}

/// A difference image for people, opaque RGBA, by each pixel's largest
/// channel difference d (alpha included): black where equal, grey (brighter
/// with d) where d is within `tol.channel_delta`, yellow where past it but
/// within `tol.max_delta` (a pixel the share counts), red past `tol.max_delta`.
pub fn diff_image_u8(a: &[u8], b: &[u8], channels: usize, tol: Tolerance) -> Vec<u8> {
    a.chunks(channels)
        .zip(b.chunks(channels))
        .flat_map(|(pa, pb)| {
            let d = pa
                .iter()
                .zip(pb)
                .map(|(x, y)| x.abs_diff(*y))
                .max()
                .unwrap();
            let g = (64 + d as u32 * 8).min(255) as u8;
            if d == 0 {
                [0, 0, 0, 255]
            } else if d <= tol.channel_delta {
                [g, g, g, 255]
            } else if d <= tol.max_delta {
                [g, g, 0, 255]
            } else {
                [255, 0, 0, 255]
            }
        })
        .collect()
}

/// Compares `image`'s RGBA bytes with the golden PNG at `golden` (which must
/// be RGBA). When they differ past `tol`, writes `<name>.rendered.png`,
/// `<name>.expected.png` and `<name>.diff.png` (RGBA) into `failures_dir` and
/// returns an error saying how far off and where the images are. With
/// `VOXRAY_BLESS=1` in the environment, (re)writes the golden instead.
pub fn check_golden(
    image: &Image,
    golden: &Path,
    failures_dir: &Path,
    tol: Tolerance,
) -> std::result::Result<Comparison, String> {
    let rgba = image.to_rgba8();
    if std::env::var("VOXRAY_BLESS").as_deref() == Ok("1") {
        std::fs::create_dir_all(golden.parent().unwrap()).map_err(|e| e.to_string())?;
        image.save_png_rgba(golden).map_err(|e| e.to_string())?;
        return Ok(Comparison {
            max_delta: 0,
            mean_abs: 0.0,
            share_over: 0.0,
        });
    }
    let name = golden
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("image")
        .to_string();
    let (w, h) = (image.width, image.height);
    let write_failure = |expected: Option<&[u8]>| -> String {
        let _ = std::fs::create_dir_all(failures_dir);
        let _ = image.save_png_rgba(failures_dir.join(format!("{name}.rendered.png")));
        if let Some(e) = expected {
            let _ = write_png_rgba8(failures_dir.join(format!("{name}.expected.png")), w, h, e);
            let d = diff_image_u8(&rgba, e, 4, tol);
            let _ = write_png_rgba8(failures_dir.join(format!("{name}.diff.png")), w, h, &d);
        }
        format!("images written to {}", failures_dir.display())
    };
    let png = match read_png(golden) {
        Ok(x) => x,
        Err(e) => {
            return Err(format!(
                "cannot read golden image: {e}; {} (bless with VOXRAY_BLESS=1)",
                write_failure(None)
            ))
        }
    };
    if png.channels != 4 {
        return Err(format!(
            "golden {} has no alpha channel (goldens are RGBA; re-bless with VOXRAY_BLESS=1); {}",
            golden.display(),
            write_failure(None)
        ));
    }
    if (png.width, png.height) != (w, h) {
        return Err(format!(
            "golden {} is {}×{}, rendered {w}×{h}; {}",
            golden.display(),
            png.width,
            png.height,
            write_failure(None)
        ));
    }
    let expected = png.samples;
    let cmp = compare_rgba8(&rgba, &expected, tol.channel_delta);
    if !cmp.within(tol) {
        return Err(format!(
            "{}: largest channel difference {}/255 (allowed {}), {:.3}% of pixels differ by more than {}/255 (allowed {:.3}%), mean {:.4}/255; {}",
            golden.display(),
            cmp.max_delta,
            tol.max_delta,
            cmp.share_over * 100.0,
            tol.channel_delta,
            tol.max_share * 100.0,
            cmp.mean_abs,
            write_failure(Some(&expected))
        ));
    }
    Ok(cmp)
}

#[cfg(test)]
mod tests {
    #[test]
    fn to_u8_rounds_as_round_does() {
        let slow = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        // Every 5th float from 0 to just past 1, the halves and their neighbours, and the odd ones.
        let mut bits = 0u32;
        while bits <= 1.01f32.to_bits() {
            let v = f32::from_bits(bits);
            assert_eq!(super::to_u8(v), slow(v), "{v:e}");
            bits += 5;
        }
        for k in 0..=255u32 {
            let h = (k as f32 + 0.5) / 255.0;
            for v in [
                h,
                f32::from_bits(h.to_bits() - 1),
                f32::from_bits(h.to_bits() + 1),
            ] {
                assert_eq!(super::to_u8(v), slow(v), "{v:e}");
            }
        }
        for v in [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            -0.0,
            -1.0,
            2.0,
            f32::MAX,
        ] {
            assert_eq!(super::to_u8(v), slow(v), "{v:e}");
        }
    }

    use super::*;

    #[test]
    fn rgba_round_trip_keeps_alpha() {
        let mut img = Image::new(3, 2);
        img.pixels[0] = [1.0, 0.5, 0.0, 0.25];
        img.pixels[5] = [0.2, 0.4, 0.6, 1.0];
        let p = std::env::temp_dir().join(format!("voxray-image-rgba-{}.png", std::process::id()));
        img.save_png_rgba(&p).unwrap();
        let (w, h, rgba) = read_png_rgba8(&p).unwrap();
        let (_, _, rgb) = read_png_rgb8(&p).unwrap();
        let _ = std::fs::remove_file(&p);
        assert_eq!((w, h), (3, 2));
        assert_eq!(rgba, img.to_rgba8());
        assert_eq!(&rgba[..4], &[255, 128, 0, 64]);
        assert_eq!(rgb, img.to_rgb8());
    }

    #[test]
    fn the_tolerance_has_a_share_and_a_cap() {
        let tol = Tolerance {
            channel_delta: 0,
            max_share: 0.25,
            max_delta: 1,
        };
        let a = [
            10u8, 10, 10, 255, 10, 10, 10, 255, 10, 10, 10, 255, 10, 10, 10, 255,
        ];
        let mut b = a;
        b[0] = 11; // one pixel of four, by 1: within
        let c = compare_rgba8(&a, &b, tol.channel_delta);
        assert!(c.within(tol), "{c:?}");
        b[4] = 11; // two of four: past the share
        assert!(!compare_rgba8(&a, &b, 0).within(tol));
        let mut b = a;
        b[7] = 253; // one alpha by 2: past the cap
        let c = compare_rgba8(&a, &b, 0);
        assert_eq!(c.max_delta, 2);
        assert!(!c.within(tol));
        assert!(compare_rgba8(&a, &a, 0).within(Tolerance::EXACT));
        let d = diff_image_u8(&a, &b, 4, tol);
        assert_eq!(&d[..4], &[0, 0, 0, 255], "equal: black");
        assert_eq!(&d[4..8], &[255, 0, 0, 255], "past the cap: red");
    }
}
