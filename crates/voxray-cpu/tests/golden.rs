//! Golden images of the bundled lobster, one per mode, compared with a
//! per-channel threshold and a share of pixels allowed past it. A failing
//! comparison writes the rendered, expected and difference images into
//! target/tmp/golden-failures. Re-bless with `VOXRAY_BLESS=1 cargo test`.

use std::path::{Path, PathBuf};
use voxray_core::image::{check_golden, Tolerance};
use voxray_core::{Camera, Interpolation, Mode, RenderSettings, TransferFunction, View};

const TOL: Tolerance = Tolerance {
    channel_delta: 3,
    max_share: 0.005,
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

#[test]
fn lobster_golden_images() {
    let v = voxray_core::sample::lobster();
    let renderer = voxray_cpu::CpuRenderer::new(&v).unwrap();
    let mut failures = Vec::new();
    for (name, settings, view) in scenes() {
        let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
        let img = renderer.render(&settings, &cam, SIZE, SIZE).unwrap().image;
        match check_golden(
            &img,
            &golden_dir().join(format!("{name}.png")),
            &failures_dir(),
            TOL,
        ) {
            Ok(c) => println!(
                "{name}: max delta {}, {:.4}% past {}",
                c.max_delta,
                c.share_over * 100.0,
                TOL.channel_delta
            ),
            Err(e) => failures.push(e),
        }
    }
    assert!(
        failures.is_empty(),
        "golden images differ:\n{}",
        failures.join("\n")
    );
}

#[test]
fn a_failing_comparison_writes_rendered_expected_and_diff_images() {
    if std::env::var("VOXRAY_BLESS").as_deref() == Ok("1") {
        return;
    }
    let v = voxray_core::sample::lobster();
    let (name, settings, view) = scenes().remove(1);
    let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
    let mut img = voxray_cpu::render(&v, &settings, &cam, SIZE, SIZE)
        .unwrap()
        .image;
    // Spoil 2 % of the pixels.
    for p in img.pixels.iter_mut().step_by(50) {
        p[1] = 1.0 - p[1];
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("golden-selftest");
    let _ = std::fs::remove_dir_all(&dir);
    let err = check_golden(&img, &golden_dir().join(format!("{name}.png")), &dir, TOL).unwrap_err();
    assert!(err.contains("differ by more than"), "{err}");
    for suffix in ["rendered", "expected", "diff"] {
        assert!(
            dir.join(format!("{name}.{suffix}.png")).is_file(),
            "{suffix} image written"
        );
    }
}
