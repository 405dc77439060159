//! Golden images of the bundled lobster: every mode (xray with the default
//! and a fixed window, mip, minip, composite, shaded composite, iso), both
//! interpolations, perspective and orthographic, over black and a coloured
//! background. Compared as RGBA (alpha is the accumulated opacity) with
//! `TOL`. A failing comparison writes the rendered, expected and difference
//! images into target/tmp/golden-failures. Re-bless with `VOXRAY_BLESS=1
//! cargo test -p voxray-cpu --test golden` (then look at the images).

use std::path::{Path, PathBuf};
use voxray_core::image::{check_golden, Tolerance};
use voxray_core::{
    Camera, Image, Interpolation, Mode, Projection, RenderSettings, TransferFunction, View,
};
use voxray_testkit::golden::{blessing, Goldens};

/// The CPU renderer is deterministic: the same bytes on every run and thread
/// count (no FMA, no fast-math; the SSE2 paths do the scalar operations in
/// the scalar order), so on one platform a golden matches exactly. The one
/// thing that may differ elsewhere is the last bit of a libm function (tan
/// and sin/cos for the camera, powf for the opacity correction), which can
/// flip the 8-bit rounding of a channel that sits on a half step: by 1, in
/// a handful of pixels. So: no channel of any pixel more than 1/255 off, and
/// at most 0.1 % of the pixels (37 of 192²) off at all. A renderer 1 % too
/// bright moves most lit pixels (by 1 to 3), a dropped alpha or a hole moves
/// pixels by far more than 1: both fail.
const TOL: Tolerance = Tolerance {
    channel_delta: 0,
    max_share: 0.001,
    max_delta: 1,
};
const SIZE: u32 = 192;

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn failures_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("golden-failures")
}

/// The golden scenes: name, settings, view.
fn scenes() -> Vec<(&'static str, RenderSettings, View)> {
    let front = View::default();
    let oblique = View {
        azimuth: 30.0,
        elevation: 30.0,
        ..View::default()
    };
    let bone = || Some(TransferFunction::resolve("ct-bone").unwrap());
    vec![
        (
            "lobster_xray",
            RenderSettings {
                mode: Mode::Xray,
                ..Default::default()
            },
            front,
        ),
        (
            // A fixed window (the default scales to the image's largest
            // integral, which hides a renderer that is uniformly too bright).
            "lobster_xray_window",
            RenderSettings {
                mode: Mode::Xray,
                window: Some((0.0, XRAY_WINDOW_HI)),
                ..Default::default()
            },
            front,
        ),
        (
            "lobster_mip",
            RenderSettings {
                mode: Mode::Mip,
                ..Default::default()
            },
            front,
        ),
        (
            "lobster_minip",
            RenderSettings {
                mode: Mode::Minip,
                window: Some((30.0, 150.0)),
                clip_range: Some((30.0, 255.0)),
                ..Default::default()
            },
            front,
        ),
        (
            "lobster_mip_hot_metal",
            RenderSettings {
                mode: Mode::Mip,
                transfer_function: Some(TransferFunction::resolve("hot-metal").unwrap()),
                ..Default::default()
            },
            oblique,
        ),
        (
            "lobster_composite",
            RenderSettings {
                mode: Mode::Composite,
                window: Some((40.0, 255.0)),
                transfer_function: bone(),
                ..Default::default()
            },
            oblique,
        ),
        (
            "lobster_composite_nearest",
            RenderSettings {
                mode: Mode::Composite,
                interpolation: Interpolation::Nearest,
                window: Some((40.0, 255.0)),
                transfer_function: bone(),
                ..Default::default()
            },
            oblique,
        ),
        (
            "lobster_composite_shaded",
            RenderSettings {
                mode: Mode::Composite,
                window: Some((40.0, 255.0)),
                transfer_function: bone(),
                shade: true,
                ..Default::default()
            },
            oblique,
        ),
        (
            // Orthographic, over a background: C + (1 − A)·background, and
            // the alpha beside it.
            "lobster_composite_ortho_background",
            RenderSettings {
                mode: Mode::Composite,
                window: Some((40.0, 255.0)),
                transfer_function: Some(TransferFunction::resolve("cool-warm").unwrap()),
                background: [0.2, 0.3, 0.45],
                ..Default::default()
            },
            View {
                projection: Projection::Orthographic,
                azimuth: -40.0,
                elevation: 15.0,
                ..View::default()
            },
        ),
        (
            "lobster_iso",
            RenderSettings {
                mode: Mode::Iso,
                iso_value: Some(60.0),
                iso_color: Some([0.9, 0.75, 0.6]),
                ..Default::default()
            },
            oblique,
        ),
    ]
}

/// The fixed X-ray window's top: a little above the largest line integral
/// of the front view (8541, `CpuRenderer::line_integral_max`), so nothing clips.
const XRAY_WINDOW_HI: f32 = 9000.0;

fn render(name: &str) -> Image {
    let v = voxray_core::sample::lobster();
    let (_, settings, view) = scenes().into_iter().find(|s| s.0 == name).unwrap();
    let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
    voxray_cpu::render(&v, &settings, &cam, SIZE, SIZE)
        .unwrap()
        .image
}

#[test]
fn lobster_golden_images() {
    let v = voxray_core::sample::lobster();
    let renderer = voxray_cpu::CpuRenderer::new(&v).unwrap();
    let mut goldens = Goldens::new(golden_dir(), failures_dir(), TOL);
    for (name, settings, view) in scenes() {
        let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
        let img = renderer.render(&settings, &cam, SIZE, SIZE).unwrap().image;
        goldens.check(name, &img);
    }
    goldens.finish();
}

/// `check_golden` on a spoiled copy of the golden `name`: the error, and the
/// three images it must have written.
fn spoiled(name: &str, spoil: impl FnOnce(&mut Image)) -> Result<(), String> {
    let mut img = render(name);
    spoil(&mut img);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("golden-selftest-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let result = check_golden(&img, &golden_dir().join(format!("{name}.png")), &dir, TOL);
    if result.is_err() {
        for suffix in ["rendered", "expected", "diff"] {
            let p = dir.join(format!("{name}.{suffix}.png"));
            let (w, h, _) = voxray_core::image::read_png_rgba8(&p)
                .unwrap_or_else(|e| panic!("{suffix} image written: {e}"));
            assert_eq!((w, h), (SIZE, SIZE), "{}", p.display());
        }
    }
    result.map(|_| ())
}

/// Moves a channel by `steps`/255 (toward the middle, so it stays in range).
fn nudge(c: &mut f32, steps: u8) {
    let d = steps as f32 / 255.0;
    *c += if *c > 0.5 { -d } else { d };
}

#[test]
fn a_spread_difference_fails_by_its_share() {
    if blessing() {
        return;
    }
    // 2 % of the pixels, each by one step.
    let err = spoiled("lobster_mip", |img| {
        for p in img.pixels.iter_mut().step_by(50) {
            nudge(&mut p[1], 1);
        }
    })
    .unwrap_err();
    assert!(
        err.contains("% of pixels differ by more than 0/255 (allowed 0.100%)"),
        "{err}"
    );
    assert!(err.contains("largest channel difference 1/255"), "{err}");
}

#[test]
fn one_pixel_far_off_fails_by_the_cap() {
    if blessing() {
        return;
    }
    // One pixel in 36864, far below the share, but 2/255 off.
    let err = spoiled("lobster_composite", |img| {
        let p = &mut img.pixels[(SIZE * SIZE / 2 + SIZE / 2) as usize];
        nudge(&mut p[0], 2);
    })
    .unwrap_err();
    assert!(
        err.contains("largest channel difference 2/255 (allowed 1)"),
        "{err}"
    );
}

#[test]
fn alpha_is_compared() {
    if blessing() {
        return;
    }
    // The colours as they are, the opacity dropped (as an RGB golden did).
    let err = spoiled("lobster_composite_ortho_background", |img| {
        img.pixels.iter_mut().for_each(|p| p[3] = 1.0)
    })
    .unwrap_err();
    assert!(err.contains("largest channel difference 255/255"), "{err}");
}

#[test]
fn a_renderer_one_percent_too_bright_fails() {
    if blessing() {
        return;
    }
    let err = spoiled("lobster_xray_window", |img| {
        img.pixels.iter_mut().for_each(|p| {
            for c in &mut p[..3] {
                *c *= 1.01;
            }
        })
    })
    .unwrap_err();
    assert!(err.contains("% of pixels differ"), "{err}");
}

#[test]
fn a_last_bit_difference_passes() {
    if blessing() {
        return;
    }
    // What another libm may do: a few channels one step off.
    spoiled("lobster_iso", |img| {
        for p in img.pixels.iter_mut().step_by(1500) {
            nudge(&mut p[2], 1);
        }
    })
    .unwrap();
}

#[test]
fn the_goldens_show_the_lobster() {
    // Against an empty golden set or blank goldens: each golden has pixels
    // that the lobster covers and pixels it does not.
    for (name, settings, _) in scenes() {
        let (w, h, rgba) =
            voxray_core::image::read_png_rgba8(golden_dir().join(format!("{name}.png")))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((w, h), (SIZE, SIZE), "{name}");
        // MinIP is dark (the smallest values of the shell, near the window's
        // bottom): 0.6 % of its pixels are 10/255 off the background; the
        // others 4 to 15 % are 40/255 off.
        let (dark, least) = if settings.mode == Mode::Minip {
            (10, 0.004)
        } else {
            (40, 0.04)
        };
        // Lit: off the background (the corner pixel's colour) by that much.
        let corner = [rgba[0], rgba[1], rgba[2]];
        let lit = rgba
            .chunks(4)
            .filter(|p| (0..3).any(|k| p[k].abs_diff(corner[k]) > dark))
            .count();
        let share = lit as f64 / (w * h) as f64;
        println!("{name}: {:.2}% of pixels lit", share * 100.0);
        assert!(
            (least..0.9).contains(&share),
            "{name}: {:.2}% of pixels lit",
            share * 100.0
        );
    }
}
