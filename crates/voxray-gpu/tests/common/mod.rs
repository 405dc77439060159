//! What the bricked GPU tests share: the contexts (lavapipe's texture unit,
//! or the shader's own filtering), the settings of every mode, and image
//! comparisons.
#![allow(dead_code)]

use std::sync::OnceLock;
use voxray_core::{Image, Interpolation, Mode, RenderSettings};
use voxray_gpu::{GpuContext, GpuOptions};

pub fn open(options: GpuOptions) -> Option<GpuContext> {
    match GpuContext::with_options(options) {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("VOXRAY_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("VOXRAY_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("skipping GPU tests: {e}");
            None
        }
    }
}

pub fn shader_context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| {
        open(GpuOptions {
            shader_filtering: true,
            ..Default::default()
        })
    })
    .as_ref()
}

pub fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| open(GpuOptions::default())).as_ref()
}

pub fn settings() -> Vec<RenderSettings> {
    let mut out = Vec::new();
    for mode in Mode::ALL {
        for (shade, interp) in [
            (false, Interpolation::Linear),
            (true, Interpolation::Linear),
            (false, Interpolation::Nearest),
        ] {
            if shade && mode != Mode::Composite {
                continue;
            }
            out.push(RenderSettings {
                mode,
                shade,
                interpolation: interp,
                transfer_function: (mode == Mode::Composite)
                    .then(|| voxray_core::tf::preset("ct-bone").unwrap()),
                window: (mode != Mode::Xray).then_some((20.0, 255.0)),
                ..RenderSettings::default()
            });
        }
    }
    out
}

pub fn bits(img: &Image) -> Vec<u32> {
    img.pixels
        .iter()
        .flat_map(|p| p.map(f32::to_bits))
        .collect()
}

/// Mean and largest channel difference over the pixels either ray met.
pub fn diff(a: &Image, b: &Image) -> (f64, f32) {
    let (mut sum, mut n, mut max) = (0.0f64, 0usize, 0.0f32);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        if p[3] <= 0.0 && q[3] <= 0.0 {
            continue;
        }
        for c in 0..4 {
            let d = (p[c].clamp(0.0, 1.0) - q[c].clamp(0.0, 1.0)).abs();
            sum += d as f64;
            max = max.max(d);
        }
        n += 4;
    }
    (sum / n.max(1) as f64, max)
}
