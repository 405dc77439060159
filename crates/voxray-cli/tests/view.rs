//! `voxray view --screenshot` in a real window under Xvfb (with lavapipe):
//! the window opens, renders its first full-quality frame, saves itself
//! with the UI, and exits. Skips with a reason where `xvfb-run` is missing,
//! unless VOXRAY_REQUIRE_XVFB=1 (set by .ci/run).

use std::process::Command;
use voxray_testkit::{skip, TempDir};

fn xvfb() -> bool {
    skip::program("xvfb-run", skip::REQUIRE_XVFB, "Debian package xvfb")
}

/// `voxray view ARGS` in a virtual X server; `xdg` serves as XDG_RUNTIME_DIR.
fn view(xdg: &TempDir, args: &[&str]) -> std::process::Output {
    Command::new("xvfb-run")
        .args([
            "-a",
            "-s",
            "-screen 0 1280x1024x24",
            env!("CARGO_BIN_EXE_voxray"),
            "view",
        ])
        .args(args)
        .env("XDG_RUNTIME_DIR", xdg.root())
        .output()
        .expect("xvfb-run runs")
}

#[test]
fn screenshot_of_the_window_with_the_editor() {
    if !xvfb() {
        return;
    }
    let dir = TempDir::new("view-shot");
    let shot = dir.path("viewer.png");
    let out = view(
        &dir,
        &[
            "--sample",
            "--screenshot",
            shot.to_str().unwrap(),
            "--size",
            "400x300",
            "--tf-editor",
            "--tf",
            "ct-bone",
            "--window",
            "40:255",
        ],
    );
    assert!(
        out.status.success(),
        "view --screenshot failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (w, h, rgb) = voxray_core::image::read_png_rgb8(&shot).expect("a PNG");
    // The window: the 400×300 view plus the panels around it.
    assert_eq!((w, h), (700, 364), "window size");
    // The menu bar's text and the rendered volume are both there.
    let px = |x: u32, y: u32| &rgb[((y * w + x) * 3) as usize..((y * w + x) * 3 + 3) as usize];
    let bright_in_view = (40..330)
        .flat_map(|y| (300..700).map(move |x| (x, y)))
        .filter(|&(x, y)| px(x, y).iter().any(|&c| c > 120))
        .count();
    assert!(
        bright_in_view > 500,
        "the volume is drawn: {bright_in_view} bright pixels"
    );
    let menu_text = (0..20)
        .flat_map(|y| (0..300).map(move |x| (x, y)))
        .filter(|&(x, y)| px(x, y).iter().all(|&c| c > 150))
        .count();
    assert!(menu_text > 50, "the menu bar is drawn: {menu_text}");
}

#[test]
fn screenshot_of_a_bad_file_fails_with_its_name() {
    if !xvfb() {
        return;
    }
    let dir = TempDir::new("view-bad");
    let bad = dir.write(
        "truncated.nrrd",
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\nabc",
    );
    let out = view(
        &dir,
        &[
            bad.to_str().unwrap(),
            "--screenshot",
            dir.path("x.png").to_str().unwrap(),
        ],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("truncated.nrrd"), "{err}");
    assert!(!dir.path("x.png").exists());
}

#[test]
fn a_bricked_view_saves_its_converged_frame() {
    if !xvfb() {
        return;
    }
    let dir = TempDir::new("view-bricked");
    let shot = dir.path("bricked.png");
    let out = view(
        &dir,
        &[
            "--sample",
            "--bricked",
            "--brick",
            "16",
            "--screenshot",
            shot.to_str().unwrap(),
            "--size",
            "300x200",
        ],
    );
    assert!(
        out.status.success(),
        "view --bricked --screenshot failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (w, h, rgb) = voxray_core::image::read_png_rgb8(&shot).expect("a PNG");
    assert_eq!((w, h), (600, 264), "window size");
    let bright = rgb.chunks(3).filter(|p| p.iter().any(|&c| c > 120)).count();
    assert!(bright > 500, "the volume is drawn: {bright} bright pixels");
    // Options of bricks without --bricked, and a brick size that cannot be, are refused.
    let out = view(&dir, &["--sample", "--memory-budget", "1G"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--memory-budget acts only with --bricked")
    );
    let out = view(&dir, &["--sample", "--bricked", "--brick", "12"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--brick 12"));
}
