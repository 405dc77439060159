//! `voxray view --screenshot` in a real window under Xvfb (with lavapipe):
//! the window opens, renders its first full-quality frame, saves itself
//! with the UI, and exits. Skips with a reason where `xvfb-run` is missing,
//! unless VOXRAY_REQUIRE_XVFB=1 (set by .ci/run).

use std::path::PathBuf;
use std::process::Command;

fn xvfb() -> bool {
    let found = Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var("VOXRAY_REQUIRE_XVFB").as_deref() != Ok("1"),
            "VOXRAY_REQUIRE_XVFB=1 but xvfb-run is not installed"
        );
        eprintln!("skipping: xvfb-run is not installed (Debian package xvfb)");
    }
    found
}

fn out_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("voxray-view-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn view(args: &[&str]) -> std::process::Output {
    let xdg = std::env::temp_dir().join(format!("voxray-xdg-{}", std::process::id()));
    std::fs::create_dir_all(&xdg).unwrap();
    Command::new("xvfb-run")
        .args([
            "-a",
            "-s",
            "-screen 0 1280x1024x24",
            env!("CARGO_BIN_EXE_voxray"),
            "view",
        ])
        .args(args)
        .env("XDG_RUNTIME_DIR", &xdg)
        .output()
        .expect("xvfb-run runs")
}

#[test]
fn screenshot_of_the_window_with_the_editor() {
    if !xvfb() {
        return;
    }
    let dir = out_dir("shot");
    let shot = dir.join("viewer.png");
    let out = view(&[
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
    ]);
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
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn screenshot_of_a_bad_file_fails_with_its_name() {
    if !xvfb() {
        return;
    }
    let dir = out_dir("bad");
    let bad = dir.join("truncated.nrrd");
    std::fs::write(
        &bad,
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\nabc",
    )
    .unwrap();
    let out = view(&[
        bad.to_str().unwrap(),
        "--screenshot",
        dir.join("x.png").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("truncated.nrrd"), "{err}");
    assert!(!dir.join("x.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
