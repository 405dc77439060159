//! End-to-end tests of `voxray study` and `voxray gallery`.

use voxray_testkit::{Bin, TempDir};

const VOXRAY: Bin = Bin::new(env!("CARGO_BIN_EXE_voxray"));

#[test]
fn study_quick_on_the_sample_writes_the_report() {
    let dir = TempDir::new("cli-study-quick");
    let (out, o) = (dir.root(), dir.str());
    let stdout = VOXRAY.ok(&[
        "study", "--sample", "--quick", "--native", "64", "--frames", "1", "--no-gpu", "-q",
        "--out", o,
    ]);
    assert!(stdout.contains("report.html"), "{stdout}");
    assert!(stdout.contains("knee"), "{stdout}");
    for f in [
        "report.html",
        "results.csv",
        "results.json",
        "plots/error-vs-time.svg",
        "images/reference.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // Every setting of the CSV is in the report, with its image.
    let image = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "image")
        .expect("an image column");
    for line in csv.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        assert!(
            html.contains(&format!("id=\"{}\"", cols[0])),
            "report lacks {}",
            cols[0]
        );
        assert!(out.join(cols[image]).is_file(), "missing {}", cols[image]);
    }
    // The sample uses the lobster's gallery preset.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["transfer_function"], "lobster-shell");
}

#[test]
fn study_errors_name_the_problem() {
    let dir = TempDir::new("cli-study-errors");
    let (out, o) = (dir.root(), dir.str());
    VOXRAY.fails(
        &["study", "/nonexistent/vol.nrrd", "--out", o, "-q"],
        &["/nonexistent/vol.nrrd", "no such file"],
    );
    VOXRAY.fails(
        &["study", "--sample", "--out", o, "--steps", "0.5,x", "-q"],
        &["--steps"],
    );

    let file = out.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    VOXRAY.fails(
        &["study", "--sample", "--out", file.to_str().unwrap(), "-q"],
        &["a-file"],
    );
    VOXRAY.fails(
        &[
            "study",
            "--sample",
            "--out",
            o,
            "--native",
            "64",
            "--detail",
            "60,60,10,10",
            "-q",
        ],
        &["does not fit"],
    );
}

#[test]
fn gallery_of_the_sample() {
    let dir = TempDir::new("cli-gallery");
    let (out, o) = (dir.root(), dir.str());
    VOXRAY.ok(&["gallery", "--sample", "--size", "48", "-q", "--out", o]);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    for label in ["shell", "mip", "iso", "bone"] {
        let f = format!("images/lobster-{label}.png");
        assert!(out.join(&f).is_file() && html.contains(&f), "{f}");
    }
    assert!(out.join("tf/lobster-shell.json").is_file());
    // The command shown under the shell picture makes the same picture.
    let shots: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gallery.json")).unwrap()).unwrap();
    let shell = shots
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["label"] == "shell")
        .unwrap();
    let cmd = shell["command"].as_str().unwrap();
    let args: Vec<String> = cmd
        .split_whitespace()
        .skip(1)
        .map(|a| match a {
            "shell.png" => out.join("again.png").to_string_lossy().into_owned(),
            a if a.starts_with("tf/") => out.join(a).to_string_lossy().into_owned(),
            a => a.to_string(),
        })
        .collect();
    let args: Vec<&str> = args.iter().map(|s| s.as_str()).chain(["-q"]).collect();
    VOXRAY.ok(&args);
    let (_, _, a) = voxray_core::image::read_png_rgb8(out.join("again.png")).unwrap();
    let (_, _, b) =
        voxray_core::image::read_png_rgb8(out.join("images/lobster-shell.png")).unwrap();
    let c = voxray_core::image::compare_rgb8(&a, &b, 2);
    assert!(c.share_over < 0.01, "{cmd}: {c:?}");

    let bad = out.join("bad.json");
    std::fs::write(&bad, b"{\"volumes\": 3}").unwrap();
    VOXRAY.fails(
        &[
            "gallery",
            "--sample",
            "--presets",
            bad.to_str().unwrap(),
            "--out",
            o,
            "-q",
        ],
        &["bad.json"],
    );
}
