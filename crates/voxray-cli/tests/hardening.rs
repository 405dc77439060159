//! What a user types must never hang, crash or be silently ignored: each
//! case from the hardening issue, run through the binary with a time limit,
//! and the defaults that must show the object.

use std::time::{Duration, Instant};
use voxray_testkit::{bin, Bin, TempDir};

const VOXRAY: Bin = Bin::new(env!("CARGO_BIN_EXE_voxray"));

/// Runs `voxray ARGS`, killing it past `limit`: (exit code, stderr, stdout).
fn run_within(args: &[&str], limit: Duration) -> (i32, String, String) {
    let out = VOXRAY.run_within(args, limit);
    (
        out.status.code().unwrap_or(-1),
        bin::text(&out.stderr),
        bin::text(&out.stdout),
    )
}

/// Fails with a clear error, a non-zero exit and no panic, well within the limit.
fn refused(args: &[&str], needle: &str) {
    let out = VOXRAY.run_within(args, Duration::from_secs(20));
    bin::failed(
        &format!("voxray {}", args.join(" ")),
        &out,
        &["voxray: error:", needle],
    );
}

#[test]
fn bad_numbers_are_refused_promptly_never_hang() {
    let dir = TempDir::new("numbers");
    let png = dir.path("t.png");
    let png = png.to_str().unwrap();
    let base = ["render", "--sample", "-o", png];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    // Each of these never returned, or returned a picture of nothing.
    refused(&with(&["--azimuth", "nan"]), "azimuth");
    refused(&with(&["--elevation", "inf"]), "elevation");
    refused(&with(&["--step", "1e-30"]), "step size");
    refused(&with(&["--step", "nan"]), "step size");
    refused(&with(&["--mode", "iso", "--iso", "nan"]), "isovalue");
    refused(&with(&["--zoom", "inf"]), "zoom");
    refused(&with(&["--zoom", "0"]), "zoom");
    refused(&with(&["--fov", "nan"]), "field of view");
    refused(&with(&["--alpha-exponent", "nan"]), "alpha exponent");
    refused(&with(&["--early-termination", "nan"]), "early termination");
    refused(&with(&["--shade", "--shininess", "nan"]), "shininess");
    refused(&with(&["--shade", "--ambient=-1"]), "ambient");
    refused(&with(&["--mode", "mip", "--window", "nan:3"]), "--window");
    refused(&with(&["--size", "0x5"]), "--size");
    refused(&with(&["--size", "20000x20000"]), "--size");
    assert!(!std::path::Path::new(png).exists(), "no picture is written");
}

#[test]
fn bench_arguments_are_checked_not_panicked() {
    refused(&["bench", "--volume-size", "0"], "--volume-size");
    refused(&["bench", "--volume-size", "1"], "--volume-size");
    refused(&["bench", "--frames", "0"], "--frames");
    refused(&["bench", "--mode", "mip", "--shade"], "--shade");
    refused(&["bench", "--shade"], "--shade");
    // The scene fixes its settings: a render option would do nothing.
    refused(&["bench", "--step", "2"], "--step");
    refused(&["bench", "--tf", "grey"], "--tf");
    refused(
        &["bench", "--sample", "--volume-size", "64"],
        "--volume-size",
    );
    refused(
        &["bench", "--backend", "cpu", "--gpu-stage", "compute"],
        "--gpu-stage",
    );
    refused(&["bench", "--size", "0x5"], "--size");
    refused(&["bench", "--view", "anterior"], "--view");
    // The scene camera is for a given volume, and replaces the orbit camera's options.
    refused(&["bench", "--scene-camera"], "--scene-camera");
    refused(
        &["bench", "--sample", "--scene-camera", "--fov", "40"],
        "--fov",
    );
    refused(
        &["bench", "--sample", "--scene-camera", "--azimuth", "10"],
        "--azimuth",
    );
}

#[test]
fn bench_shade_on_composite_times_the_shaded_scene() {
    let (code, err, out) = run_within(
        &[
            "bench",
            "--mode",
            "composite",
            "--shade",
            "--frames",
            "1",
            "--volume-size",
            "16",
            "--backend",
            "cpu",
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("\"mode\":\"composite-shaded\""),
        "--shade must time shaded compositing: {out}"
    );
    assert!(!out.contains("\"mode\":\"composite\""), "{out}");
}

#[test]
fn options_that_would_do_nothing_in_the_mode_are_refused() {
    let dir = TempDir::new("act");
    let png = dir.path("t.png");
    let png = png.to_str().unwrap();
    for (extra, needle) in [
        (&["--mode", "mip", "--shade"][..], "--shade"),
        (&["--mode", "xray", "--iso", "3"][..], "--iso"),
        (
            &["--mode", "composite", "--iso-color", "1,0,0"][..],
            "--iso-color",
        ),
        (
            &["--mode", "composite", "--clip-range", "1:2"][..],
            "--clip-range",
        ),
        (
            &["--mode", "mip", "--alpha-exponent", "2"][..],
            "--alpha-exponent",
        ),
        (
            &["--mode", "iso", "--opacity-correction", "off"][..],
            "--opacity-correction",
        ),
        (
            &["--mode", "mip", "--early-termination", "0.5"][..],
            "--early-termination",
        ),
        (&["--mode", "mip", "--specular", "0.5"][..], "--specular"),
        (&["--backend", "gpu", "--threads", "2"][..], "--threads"),
    ] {
        let args: Vec<&str> = ["render", "--sample", "-o", png]
            .iter()
            .copied()
            .chain(extra.iter().copied())
            .collect();
        refused(&args, needle);
    }
}

/// The detached header names /dev/zero (or a folder) as its data file: an
/// error naming both, at once, with no read of an endless file.
#[test]
fn a_header_whose_data_file_is_a_device_or_a_folder_fails_at_once() {
    let dir = TempDir::new("devzero");
    for (name, data_file) in [("zero.nhdr", "/dev/zero"), ("folder.nhdr", "/tmp")] {
        let p = dir.path(name);
        std::fs::write(
            &p,
            format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4096 4096 4096\nencoding: raw\ndata file: {data_file}\n"),
        )
        .unwrap();
        let start = Instant::now();
        refused(&["info", p.to_str().unwrap()], name);
        refused(&["info", p.to_str().unwrap()], data_file);
        assert!(start.elapsed() < Duration::from_secs(10));
    }
}

/// The object shows: a real share of the pixels is lit, not all of them,
/// and some are well above the background.
fn assert_object_visible(path: &std::path::Path, what: &str) {
    let (w, h, px) = voxray_core::image::read_png_rgb8(path).unwrap();
    let lum: Vec<f64> = px
        .chunks(3)
        .map(|c| (c[0] as f64 + c[1] as f64 + c[2] as f64) / 3.0)
        .collect();
    let lit = lum.iter().filter(|&&l| l > 25.0).count() as f64 / (w * h) as f64;
    let mut sorted = lum.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let p99 = sorted[(sorted.len() as f64 * 0.99) as usize];
    assert!(
        (0.03..0.9).contains(&lit) && p99 > 50.0,
        "{what}: the object should show: {:.1}% of pixels lit, 99th percentile {p99}",
        lit * 100.0
    );
}

#[test]
fn every_mode_shows_the_object_with_its_defaults() {
    let dir = TempDir::new("defaults");
    // The sample (its gallery presets where it has them) and the same
    // voxels from a file (the defaults from the histogram: Otsu's threshold).
    let file = dir.path("lobster.nrrd");
    std::fs::write(
        &file,
        std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../voxray-core/data/lobster.nrrd"
        ))
        .unwrap(),
    )
    .unwrap();
    for mode in ["xray", "mip", "minip", "composite", "iso"] {
        for (source, input) in [("sample", "--sample"), ("file", file.to_str().unwrap())] {
            let out = dir.path(&format!("{source}-{mode}.png"));
            let (code, err, _) = run_within(
                &[
                    "render",
                    input,
                    "--mode",
                    mode,
                    "--size",
                    "128x128",
                    "-o",
                    out.to_str().unwrap(),
                ],
                Duration::from_secs(60),
            );
            assert_eq!(code, 0, "{mode} {source}: {err}");
            assert_object_visible(&out, &format!("{mode} of the {source} with its defaults"));
        }
    }
}

#[test]
fn the_sample_opens_with_its_gallery_preset() {
    let dir = TempDir::new("preset");
    let plain = dir.path("plain.png");
    let readme = dir.path("readme.png");
    let size = ["--size", "96x96"];
    let (code, err, _) = run_within(
        &[
            "render",
            "--sample",
            size[0],
            size[1],
            "-o",
            plain.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{err}");
    // The README picture, spelled out.
    let (code, err, _) = run_within(
        &[
            "render",
            "--sample",
            size[0],
            size[1],
            "-o",
            readme.to_str().unwrap(),
            "--tf",
            "ct-bone",
            "--window",
            "40:255",
            "--shade",
            "--azimuth",
            "30",
            "--elevation",
            "30",
            "--zoom",
            "1.6",
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(&plain).unwrap(),
        std::fs::read(&readme).unwrap(),
        "`render --sample` gives the README picture"
    );
    // A typed option wins over the preset.
    let turned = dir.path("turned.png");
    let (code, err, _) = run_within(
        &[
            "render",
            "--sample",
            size[0],
            size[1],
            "--azimuth",
            "120",
            "-o",
            turned.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, 0, "{err}");
    assert_ne!(
        std::fs::read(&plain).unwrap(),
        std::fs::read(&turned).unwrap()
    );
}
