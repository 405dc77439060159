//! Rendered images: float RGBA, row 0 at the top. Colour is already composited
//! over the background; alpha is the accumulated opacity.

use crate::error::{Error, Result};
use std::path::Path;

#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 4]>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Image {
            width,
            height,
            pixels: vec![[0.0; 4]; width as usize * height as usize],
        }
    }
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
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        write_png_rgb8(path, self.width, self.height, &self.to_rgb8())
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

#[inline]
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

pub fn write_png_rgb8(path: impl AsRef<Path>, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_png(path, width, height, rgb, png::ColorType::Rgb)
}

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

/// Reads a PNG as 8-bit RGB (alpha dropped): (width, height, bytes).
pub fn read_png_rgb8(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<u8>)> {
    let path = path.as_ref();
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
    let rgb = match channels {
        3 => buf,
        4 => buf.chunks(4).flat_map(|c| [c[0], c[1], c[2]]).collect(),
        1 => buf.iter().flat_map(|&g| [g, g, g]).collect(),
        2 => buf.chunks(2).flat_map(|c| [c[0], c[0], c[0]]).collect(),
        _ => return Err(Error::file(path, "unexpected PNG layout")),
    };
    Ok((info.width, info.height, rgb))
}

/// The two-part image tolerance: a channel differs when it is more than
/// `channel_delta` (of 255) off; at most `max_share` of the pixels may have
/// such a channel.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    pub channel_delta: u8,
    pub max_share: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct Comparison {
    pub max_delta: u8,
    pub mean_abs: f64,
    /// Share of pixels with a channel past the tolerance's delta.
    pub share_over: f64,
}

pub fn compare_rgb8(a: &[u8], b: &[u8], channel_delta: u8) -> Comparison {
    assert_eq!(a.len(), b.len());
    let (mut max_delta, mut sum, mut over) = (0u8, 0u64, 0usize);
    for (pa, pb) in a.chunks(3).zip(b.chunks(3)) {
        let mut px_over = false;
        for k in 0..3 {
            let d = pa[k].abs_diff(pb[k]);
            max_delta = max_delta.max(d);
            sum += d as u64;
            px_over |= d > channel_delta;
        }
        over += px_over as usize;
    }
    let n = (a.len() / 3).max(1);
    Comparison {
        max_delta,
        mean_abs: sum as f64 / a.len().max(1) as f64,
        share_over: over as f64 / n as f64,
    }
}

/// A difference image for people: black where equal, brighter where the
/// channels differ more (×8), red where past the tolerance.
pub fn diff_image_rgb8(a: &[u8], b: &[u8], channel_delta: u8) -> Vec<u8> {
    a.chunks(3)
        .zip(b.chunks(3))
        .flat_map(|(pa, pb)| {
            let d = (0..3).map(|k| pa[k].abs_diff(pb[k])).max().unwrap();
            if d > channel_delta {
                [255, 0, 0]
            } else {
                let g = (d as u32 * 8).min(255) as u8;
                [g, g, g]
            }
        })
        .collect()
}

/// Compares `image` with the golden PNG at `golden`. When they differ past
/// `tol`, writes `<name>.rendered.png`, `<name>.expected.png` and
/// `<name>.diff.png` into `failures_dir` and returns an error saying where.
/// With `VOXRAY_BLESS=1` in the environment, (re)writes the golden instead.
pub fn check_golden(
    image: &Image,
    golden: &Path,
    failures_dir: &Path,
    tol: Tolerance,
) -> std::result::Result<Comparison, String> {
    let rgb = image.to_rgb8();
    if std::env::var("VOXRAY_BLESS").as_deref() == Ok("1") {
        std::fs::create_dir_all(golden.parent().unwrap()).map_err(|e| e.to_string())?;
        image.save_png(golden).map_err(|e| e.to_string())?;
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
    let write_failure = |expected: Option<&[u8]>| -> String {
        let _ = std::fs::create_dir_all(failures_dir);
        let r = failures_dir.join(format!("{name}.rendered.png"));
        let _ = write_png_rgb8(&r, image.width, image.height, &rgb);
        if let Some(e) = expected {
            let _ = write_png_rgb8(
                failures_dir.join(format!("{name}.expected.png")),
                image.width,
                image.height,
                e,
            );
            let d = diff_image_rgb8(&rgb, e, tol.channel_delta);
            let _ = write_png_rgb8(
                failures_dir.join(format!("{name}.diff.png")),
                image.width,
                image.height,
                &d,
            );
        }
        format!("images written to {}", failures_dir.display())
    };
    let (w, h, expected) = match read_png_rgb8(golden) {
        Ok(x) => x,
        Err(e) => {
            return Err(format!(
                "cannot read golden image: {e}; {} (bless with VOXRAY_BLESS=1)",
                write_failure(None)
            ))
        }
    };
    if (w, h) != (image.width, image.height) {
        return Err(format!(
            "golden {} is {w}×{h}, rendered {}×{}; {}",
            golden.display(),
            image.width,
            image.height,
            write_failure(None)
        ));
    }
    let cmp = compare_rgb8(&rgb, &expected, tol.channel_delta);
    if cmp.share_over > tol.max_share {
        return Err(format!(
            "{}: {:.3}% of pixels differ by more than {}/255 (allowed {:.3}%), max delta {}; {}",
            golden.display(),
            cmp.share_over * 100.0,
            tol.channel_delta,
            tol.max_share * 100.0,
            cmp.max_delta,
            write_failure(Some(&expected))
        ));
    }
    Ok(cmp)
}
