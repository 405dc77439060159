//! A frame rendered in bands of rows (`render_rows`, then `finish_bands`:
//! how the browser page renders without holding its one thread for a whole
//! frame) is the frame `render` gives, bit for bit, in every mode, with
//! nearest and linear sampling, jitter on, and bands of any height.

use std::sync::Arc;
use voxray_core::{Camera, Interpolation, Mode, RenderSettings, View, Volume};
use voxray_cpu::CpuRenderer;

fn banded(
    r: &CpuRenderer,
    s: &RenderSettings,
    cam: &Camera,
    w: u32,
    h: u32,
    band: u32,
) -> Vec<[f32; 4]> {
    let mut pixels = Vec::new();
    let mut y = 0;
    while y < h {
        let end = (y + band).min(h);
        let part = r.render_rows(s, cam, w, h, y..end).unwrap();
        assert_eq!((part.image.width, part.image.height), (w, end - y));
        pixels.extend(part.image.pixels);
        y = end;
    }
    let mut image = voxray_core::Image::new(w, h);
    image.pixels = pixels;
    r.finish_bands(s, cam, &mut image).unwrap();
    image.pixels
}

#[test]
fn a_frame_in_bands_is_the_whole_frame() {
    let volume: Arc<Volume> = Arc::new(voxray_core::synth::marschner_lobb(24).unwrap());
    let r = CpuRenderer::new(volume.clone()).unwrap();
    let (w, h) = (37, 29);
    let cam = Camera::for_volume(
        &volume,
        &View {
            azimuth: 30.0,
            elevation: 20.0,
            ..View::default()
        },
        w as f32 / h as f32,
    )
    .unwrap();
    for mode in [
        Mode::Xray,
        Mode::Mip,
        Mode::Minip,
        Mode::Composite,
        Mode::Iso,
    ] {
        for interpolation in [Interpolation::Nearest, Interpolation::Linear] {
            let s = RenderSettings {
                mode,
                interpolation,
                shade: mode == Mode::Composite,
                jitter: Some(3),
                ..RenderSettings::default()
            };
            let whole = r.render(&s, &cam, w, h).unwrap().image.pixels;
            for band in [1, 5, 16, 29] {
                let parts = banded(&r, &s, &cam, w, h, band);
                // Bit for bit (NaN-free pictures; compare the bits so -0.0 counts too).
                let bits = |p: &[[f32; 4]]| {
                    p.iter()
                        .flat_map(|c| c.map(f32::to_bits))
                        .collect::<Vec<_>>()
                };
                assert!(
                    bits(&parts) == bits(&whole),
                    "{mode:?} {interpolation:?} in bands of {band} rows differs"
                );
            }
        }
    }
}

#[test]
fn rows_outside_the_frame_are_an_error() {
    let volume = Arc::new(voxray_core::synth::marschner_lobb(8).unwrap());
    let r = CpuRenderer::new(volume.clone()).unwrap();
    let cam = Camera::for_volume(&volume, &View::default(), 1.0).unwrap();
    let s = RenderSettings::default();
    assert!(r.render_rows(&s, &cam, 10, 10, 5..11).is_err());
    #[allow(clippy::reversed_empty_ranges)]
    let backwards = 6..5;
    assert!(r.render_rows(&s, &cam, 10, 10, backwards).is_err());
    // An empty band is an empty image.
    assert_eq!(
        r.render_rows(&s, &cam, 10, 10, 4..4)
            .unwrap()
            .image
            .pixels
            .len(),
        0
    );
}
