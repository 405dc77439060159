//! End-to-end tests of the `voxray` binary: info, render (PNG and .npy, every
//! mode), error exits, tf list/show/export, bench.

use std::path::Path;
use std::process::Stdio;
use voxray_testkit::images::png_size;
use voxray_testkit::{text, Bin, TempDir};

// ---------------------------------------------------------------- helpers

const VOXRAY: Bin = Bin::new(env!("CARGO_BIN_EXE_voxray"));

fn ok(args: &[&str]) -> String {
    VOXRAY.ok(args)
}

fn fails(args: &[&str], needles: &[&str]) -> String {
    VOXRAY.fails(args, needles)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

fn json_of(line: &str) -> serde_json::Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

// ------------------------------------------------------------------- info

#[test]
fn info_sample_json() {
    let out = ok(&["info", "--sample", "--json"]);
    let lines: Vec<&str> = out.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one JSON object on one line: {out}");
    let v = json_of(lines[0]);
    assert!(v.is_object(), "{v}");
    assert_eq!(floats(&v["dims"]), [301.0, 324.0, 56.0]);
    let sp = floats(&v["spacing"]);
    assert_eq!(sp.len(), 3);
    for (got, want) in sp.iter().zip([1.0, 1.0, 1.4]) {
        assert!((got - want).abs() < 1e-9, "spacing {sp:?}");
    }
    assert_eq!(v["type"], "uint8");
    assert_eq!(floats(&v["value_range"]), [0.0, 255.0]);
    assert_eq!(v["voxels"].as_u64(), Some(301 * 324 * 56));
}

#[test]
fn info_sample_text() {
    let out = ok(&["info", "--sample"]);
    assert!(out.contains("301 × 324 × 56"), "{out}");
    assert!(out.contains("uint8"), "{out}");
}

#[test]
fn info_of_a_written_nrrd_and_a_raw_file() {
    let dir = TempDir::new("info-files");
    let mut nrrd =
        b"NRRD0004\ntype: int16\ndimension: 3\nsizes: 3 2 2\nspacings: 0.5 1 2\nendian: little\nencoding: raw\n\n"
            .to_vec();
    for v in [-5i16, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 1000] {
        nrrd.extend_from_slice(&v.to_le_bytes());
    }
    let p = dir.write("small.nrrd", &nrrd);
    let v = json_of(ok(&["info", s(&p), "--json"]).trim());
    assert_eq!(floats(&v["dims"]), [3.0, 2.0, 2.0]);
    assert_eq!(floats(&v["spacing"]), [0.5, 1.0, 2.0]);
    assert_eq!(v["type"], "int16");
    assert_eq!(floats(&v["value_range"]), [-5.0, 1000.0]);
    assert_eq!(v["name"], "small");

    let raw: Vec<u8> = (0..24u16).flat_map(|v| (v * 100).to_be_bytes()).collect();
    let p = dir.write("small.raw", &raw);
    let v = json_of(
        ok(&[
            "info",
            s(&p),
            "--dims",
            "4,3,2",
            "--type",
            "u16",
            "--endian",
            "big",
            "--spacing",
            "1,2,3",
            "--json",
        ])
        .trim(),
    );
    assert_eq!(floats(&v["dims"]), [4.0, 3.0, 2.0]);
    assert_eq!(floats(&v["spacing"]), [1.0, 2.0, 3.0]);
    assert_eq!(v["type"], "uint16");
    assert_eq!(floats(&v["value_range"]), [0.0, 2300.0]);
}

// ----------------------------------------------------------------- render

#[test]
fn render_png_size() {
    let dir = TempDir::new("render-png");
    let out = dir.path("x.png");
    ok(&[
        "render",
        "--sample",
        "-o",
        s(&out),
        "--size",
        "64x48",
        "--quiet",
    ]);
    assert_eq!(png_size(&out), (64, 48));
}

#[test]
fn render_npy_header_and_length() {
    let dir = TempDir::new("render-npy");
    let out = dir.path("x.npy");
    ok(&[
        "render",
        "--sample",
        "-o",
        s(&out),
        "--size",
        "64x48",
        "--quiet",
    ]);
    let b = std::fs::read(&out).unwrap();
    assert!(b.len() >= 10, "too short for .npy");
    assert_eq!(&b[..6], b"\x93NUMPY", "npy magic");
    assert_eq!(b[6], 1, "npy version 1.0");
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = std::str::from_utf8(&b[10..10 + hlen]).expect("npy header is text");
    assert!(header.contains("'descr': '<f4'"), "{header}");
    assert!(header.contains("'fortran_order': False"), "{header}");
    assert!(header.contains("'shape': (48, 64, 4)"), "{header}");
    assert!(header.ends_with('\n'), "{header:?}");
    assert_eq!((10 + hlen) % 16, 0, "npy data should be aligned");
    assert_eq!(
        b.len(),
        10 + hlen + 48 * 64 * 4 * 4,
        "file length = header + H·W·4 float32"
    );
    // The pixels are finite RGBA in [0, 1].
    for c in b[10 + hlen..].chunks_exact(4) {
        let v = f32::from_le_bytes(c.try_into().unwrap());
        assert!(
            v.is_finite() && (-1e-6..=1.0 + 1e-6).contains(&v),
            "pixel component {v}"
        );
    }
}

#[test]
fn render_every_mode() {
    let dir = TempDir::new("render-modes");
    for mode in ["xray", "mip", "minip", "composite", "iso"] {
        let out = dir.path(&format!("{mode}.png"));
        ok(&[
            "render",
            "--sample",
            "--mode",
            mode,
            "--size",
            "32x32",
            "-o",
            s(&out),
            "--quiet",
        ]);
        assert_eq!(png_size(&out), (32, 32), "mode {mode}");
    }
}

#[test]
fn render_pre_integrated() {
    // At step 2 the segments' table changes the picture; outside composite,
    // and on a bricked volume (whose bands each have a step), it is refused.
    let dir = TempDir::new("render-preint");
    let (plain, pre) = (dir.path("plain.npy"), dir.path("pre.npy"));
    let base = ["render", "--sample", "--step", "2", "--size", "24x24", "--quiet"];
    ok(&[&base[..], &["-o", s(&plain)]].concat());
    ok(&[&base[..], &["-o", s(&pre), "--preintegrated"]].concat());
    assert_ne!(std::fs::read(&plain).unwrap(), std::fs::read(&pre).unwrap());
    fails(
        &[&base[..], &["-o", s(&pre), "--preintegrated", "--mode", "mip"]].concat(),
        &["--preintegrated", "composite", "--mode mip"],
    );
    fails(
        &[&base[..], &["-o", s(&pre), "--preintegrated", "--bricked"]].concat(),
        &["pre-integration", "bricked"],
    );
}

#[test]
fn render_cubic() {
    // The B-spline changes the picture, on both renderers alike; a bricked
    // volume (whose bricks' apron is one voxel) refuses it.
    let dir = TempDir::new("render-cubic");
    let (lin, cpu, gpu) = (dir.path("linear.png"), dir.path("cpu.png"), dir.path("gpu.png"));
    let base = ["render", "--sample", "--mode", "mip", "--size", "40x40", "--quiet"];
    ok(&[&base[..], &["-o", s(&lin), "--backend", "cpu"]].concat());
    ok(&[&base[..], &["-o", s(&cpu), "--interp", "cubic", "--backend", "cpu"]].concat());
    let (_, _, pl) = voxray_core::image::read_png_rgb8(&lin).unwrap();
    let (_, _, pc) = voxray_core::image::read_png_rgb8(&cpu).unwrap();
    assert_ne!(pl, pc);
    let out = VOXRAY.run(&[&base[..], &["-o", s(&gpu), "--interp", "cubic", "--backend", "gpu"]].concat());
    if out.status.success() {
        let (_, _, pg) = voxray_core::image::read_png_rgb8(&gpu).unwrap();
        let c = voxray_core::image::compare_rgb8(&pc, &pg, 8);
        assert!(c.mean_abs <= 1.0 && c.share_over <= 0.02, "{c:?}");
    } else {
        voxray_testkit::skip::missing(voxray_testkit::skip::REQUIRE_GPU, text(&out.stderr));
    }
    fails(
        &[&base[..], &["-o", s(&cpu), "--interp", "cubic", "--bricked"]].concat(),
        &["cubic", "bricked"],
    );
    fails(&[&base[..], &["-o", s(&cpu), "--interp", "quadratic"]].concat(), &["--interp", "quadratic"]);
}

#[test]
fn render_capped() {
    // --cap lights the cut of an iso render; it does nothing in mip (refused, named),
    // and bricked volumes refuse it.
    let dir = TempDir::new("render-cap");
    let (open, capped) = (dir.path("open.png"), dir.path("capped.png"));
    let base = ["render", "--sample", "--mode", "iso", "--size", "40x40", "--clip-plane", "1,0,0,150", "--quiet"];
    ok(&[&base[..], &["-o", s(&open)]].concat());
    ok(&[&base[..], &["-o", s(&capped), "--cap"]].concat());
    assert_ne!(std::fs::read(&open).unwrap(), std::fs::read(&capped).unwrap());
    fails(
        &["render", "--sample", "--mode", "mip", "--cap", "-o", s(&open), "--quiet"],
        &["--cap", "mip"],
    );
    fails(&[&base[..], &["-o", s(&capped), "--cap", "--bricked"]].concat(), &["--cap", "bricked"]);
}

#[test]
fn render_dask_checks_its_options_before_calling_python() {
    // What --dask cannot take is refused here, named, before any Python
    // runs (the Python tests render through it on a LocalCluster); an
    // interpreter that is not there is an error naming it.
    let dir = TempDir::new("render-dask");
    let zarr = dir.path("v.ome.zarr");
    ok(&["convert", "--sample", s(&zarr)]);
    let png = dir.path("out.png");
    let at = "tcp://127.0.0.1:1";
    fails(&["render", "--sample", "--dask", at, "-o", s(&png)], &["--dask", "OME-Zarr"]);
    fails(&["render", s(&zarr), "--dask", at, "-o", s(&dir.path("out.npy"))], &["--dask", ".png"]);
    fails(&["render", s(&zarr), "--dask", at, "--turntable", "4", "-o", s(&png)], &["--dask", "--turntable"]);
    fails(&["render", s(&zarr), "--dask", at, "--backend", "gpu", "-o", s(&png)], &["--dask", "--backend"]);
    fails(&["render", s(&zarr), "--dask", at, "--step=-1", "-o", s(&png)], &["step"]);
    let out = VOXRAY
        .command(&["render", s(&zarr), "--dask", at, "-o", s(&png)])
        .env("VOXRAY_PYTHON", dir.path("no-such-python"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no-such-python") && err.contains("VOXRAY_PYTHON"), "{err}");
}

#[test]
fn render_channels_and_labels() {
    // Two files of one grid mix in one ray; a label volume draws inside the
    // first; the options say what is wrong (a grid that differs, a mode that
    // draws one volume, a flag without what it acts on).
    let dir = TempDir::new("render-channels");
    let lobster = voxray_core::sample::lobster();
    let voxray_core::VoxelData::U8(d) = &lobster.data else { panic!("the lobster is 8-bit") };
    let shifted: Vec<u8> = d.iter().map(|&x| 255 - x).collect();
    let other = voxray_core::Volume::new("other", lobster.dims, lobster.spacing, voxray_core::VoxelData::U8(shifted.into())).unwrap();
    let bands: Vec<u8> = d.iter().map(|&x| if x > 150 { 9 } else if x > 60 { 4 } else { 0 }).collect();
    let seg = voxray_core::Volume::new("seg", lobster.dims, lobster.spacing, voxray_core::VoxelData::U8(bands.into())).unwrap();
    let (other_p, seg_p) = (dir.path("other.nrrd"), dir.path("seg.nrrd"));
    voxray_core::formats::write(&other_p, &other, &|_, _| {}).unwrap();
    voxray_core::formats::write(&seg_p, &seg, &|_, _| {}).unwrap();
    let (one, two, labels, hidden) = (dir.path("one.png"), dir.path("two.png"), dir.path("labels.png"), dir.path("hidden.png"));
    let base = ["render", "--sample", "--size", "40x40", "--quiet", "--tf", "ct-bone", "--window", "40:255"];
    ok(&[&base[..], &["-o", s(&one)]].concat());
    ok(&[&base[..], &["-o", s(&two), "--channel", s(&other_p), "--channel-window", "100:255", "--channel-tf", "viridis"]].concat());
    ok(&[&base[..], &["-o", s(&labels), "--labels", s(&seg_p)]].concat());
    ok(&[&base[..], &["-o", s(&hidden), "--labels", s(&seg_p), "--hide-label", "4,9"]].concat());
    let read = |p: &Path| voxray_core::image::read_png_rgb8(p).unwrap().2;
    assert_ne!(read(&one), read(&two));
    assert_ne!(read(&one), read(&labels));
    // Every label hidden: the first volume's own picture (sampled from the
    // packed channels, so within a rounding of it).
    let c = voxray_core::image::compare_rgb8(&read(&one), &read(&hidden), 1);
    assert!(c.share_over == 0.0, "{c:?}");
    let mip = ["render", "--sample", "--size", "40x40", "--quiet", "--mode", "mip"];
    ok(&[&mip[..], &["-o", s(&two), "--channel", s(&other_p)]].concat());
    fails(&[&mip[..], &["-o", s(&two), "--labels", s(&seg_p)]].concat(), &["label", "--mode mip"]);
    fails(&[&base[..], &["-o", s(&two), "--channel", s(&other_p), "--mode", "iso"]].concat(), &["--mode iso"]);
    fails(&[&base[..], &["-o", s(&two), "--channel-tf", "viridis"]].concat(), &["--channel-tf", "0 channels"]);
    fails(&[&base[..], &["-o", s(&two), "--hide-label", "3"]].concat(), &["--hide-label", "--labels"]);
    fails(&[&base[..], &["-o", s(&two), "--channel", "no-such.nrrd"]].concat(), &["no-such.nrrd"]);
    // Channels of one file: a 4-D NRRD whose first axis holds two.
    let mut nrrd = b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 2 12 12 12\nkinds: vector domain domain domain\nencoding: raw\n\n".to_vec();
    for z in 0..12i32 {
        for y in 0..12i32 {
            for x in 0..12i32 {
                let r = |c: i32| ((x - c) * (x - c) + (y - 6) * (y - 6) + (z - 6) * (z - 6)) < 9;
                nrrd.extend([if r(3) { 200 } else { 0 }, if r(8) { 180 } else { 0 }]);
            }
        }
    }
    let two_ch = dir.path("two.nrrd");
    std::fs::write(&two_ch, nrrd).unwrap();
    let (c0, c01) = (dir.path("c0.png"), dir.path("c01.png"));
    let file = ["render", s(&two_ch), "--size", "32x32", "--quiet", "--mode", "mip", "--tf", "hot-metal"];
    ok(&[&file[..], &["-o", s(&c0), "--channel", "0"]].concat());
    ok(&[&file[..], &["-o", s(&c01), "--channel", "0", "--channel", "1"]].concat());
    assert_ne!(read(&c0), read(&c01), "the second channel of the file shows");
    fails(&[&file[..], &["-o", s(&c01), "--channel", "0", "--channel", "5"]].concat(), &["--channel", "5"]);
    for cmd in [&["info", "--sample"][..], &["convert", "--sample", s(&dir.path("x.nrrd"))]] {
        fails(&[cmd, &["--labels", s(&seg_p)]].concat(), &["reads one volume", "--labels"]);
    }
    let odd = dir.path("odd.nrrd");
    voxray_core::formats::write(&odd, &voxray_core::synth::constant([4, 4, 4], [1.0; 3], 1.0).unwrap(), &|_, _| {}).unwrap();
    fails(&[&base[..], &["-o", s(&two), "--channel", s(&odd)]].concat(), &["one grid"]);
    fails(&[&base[..], &["-o", s(&two), "--labels", s(&other_p), "--channel", s(&other_p), "--channel", s(&other_p), "--channel", s(&other_p)]].concat(), &["at most 4"]);
}

#[test]
fn render_with_clip_planes_and_a_crop_box() {
    // The sample is 301 × 324 × 56 voxels: repeated planes and a crop cut it.
    let dir = TempDir::new("render-clip");
    let (whole, cut) = (dir.path("whole.npy"), dir.path("cut.npy"));
    let base = ["render", "--sample", "--mode", "xray", "--size", "24x24", "--quiet"];
    ok(&[&base[..], &["-o", s(&whole)]].concat());
    ok(&[
        &base[..],
        &["-o", s(&cut), "--clip-plane", "1,0,0,150", "--clip-plane", "0,-1,0,-40", "--crop", "0:300,0:323,10:50"],
    ]
    .concat());
    assert_ne!(std::fs::read(&whole).unwrap(), std::fs::read(&cut).unwrap());
    fails(
        &[&base[..], &["-o", s(&cut), "--clip-plane", "0,0,0,3"]].concat(),
        &["--clip-plane", "0,0,0,3", "not zero"],
    );
    fails(
        &[&base[..], &["-o", s(&cut), "--crop", "0:400,0:10,0:10"]].concat(),
        &["crop", "x range", "last voxel, 300"],
    );
    fails(&[&base[..], &["-o", s(&cut), "--crop", "0:10,0:10"]].concat(), &["--crop", "X0:X1,Y0:Y1,Z0:Z1"]);
}

#[test]
fn render_turntables_as_gif_png_sequence_and_mp4() {
    let dir = TempDir::new("turntable");
    let base = ["render", "--sample", "--mode", "mip", "--size", "32x24", "--quiet"];
    // An animated GIF: four frames of the view turning, 10 frames per second.
    let gif_path = dir.path("spin.gif");
    ok(&[&base[..], &["--turntable", "4", "--fps", "10", "-o", s(&gif_path)]].concat());
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options.read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
    let mut frames = Vec::new();
    while let Some(f) = decoder.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height, f.delay), (32, 24, 10));
        frames.push(f.buffer.to_vec());
    }
    assert_eq!(frames.len(), 4);
    assert_ne!(frames[0], frames[1], "the view turns");
    // A PNG sequence: frame i is, byte for byte, the render at its azimuth.
    let seq = dir.path("spin.png");
    ok(&[&base[..], &["--turntable", "3", "--azimuth", "10", "-o", s(&seq)]].concat());
    for (i, az) in [(0, "10"), (1, "130"), (2, "250")] {
        let one = dir.path(&format!("one-{i}.png"));
        ok(&[&base[..], &["--azimuth", az, "-o", s(&one)]].concat());
        let frame = dir.path(&format!("spin-00{i}.png"));
        assert_eq!(std::fs::read(&frame).unwrap(), std::fs::read(&one).unwrap(), "frame {i}");
    }
    assert!(!dir.path("spin-003.png").exists());
    // MP4 through ffmpeg where it is installed, else an error saying so.
    let mp4 = dir.path("spin.mp4");
    let args = [&base[..], &["--turntable", "2", "-o", s(&mp4)]].concat();
    let have_ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|st| st.success());
    if have_ffmpeg {
        ok(&args);
        assert!(std::fs::metadata(&mp4).unwrap().len() > 0);
    } else {
        fails(&args, &["spin.mp4", "needs ffmpeg"]);
    }
    fails(&[&base[..], &["--turntable", "0", "-o", s(&gif_path)]].concat(), &["--turntable must be 1 to 3600"]);
    fails(&[&base[..], &["--turntable", "3", "-o", s(&dir.path("spin.avi"))]].concat(), &["spin.avi", ".gif"]);
    fails(&[&base[..], &["--fps", "10", "-o", s(&seq)]].concat(), &["--fps", "--turntable"]);
    fails(&[&base[..], &["-o", s(&gif_path)]].concat(), &[".gif and .mp4 are for --turntable"]);
}

// ----------------------------------------------------------------- errors

#[test]
fn error_missing_input_file() {
    let dir = TempDir::new("err-missing");
    let p = dir.path("nosuch.nrrd");
    let out = dir.path("o.png");
    fails(&["info", s(&p)], &["nosuch.nrrd", "no such file"]);
    fails(
        &["render", s(&p), "-o", s(&out), "--size", "8x8"],
        &["nosuch.nrrd", "no such file"],
    );
    assert!(!out.exists(), "no output for a failed render");
}

#[test]
fn error_text_file_as_input() {
    let dir = TempDir::new("err-text");
    let p = dir.write("notes.txt", b"hello, this is not a volume\n");
    fails(&["info", s(&p)], &["notes.txt", "unknown volume format"]);
    let p = dir.write("notes.nrrd", b"hello, this is not a volume\n");
    fails(&["info", s(&p)], &["notes.nrrd", "not a NRRD file"]);
}

#[test]
fn error_raw_without_dims() {
    let dir = TempDir::new("err-raw");
    let p = dir.write("scan.raw", &[0u8; 1000]);
    fails(&["info", s(&p)], &["scan.raw", "--dims"]);
    // With --type but no --dims: an error, though it does not name the file
    // (see raw_type_without_dims_names_the_file below).
    fails(&["info", s(&p), "--type", "u8"], &["--dims"]);
}

/// The --dims/--type pairing error names the input file.
#[test]
fn raw_type_without_dims_names_the_file() {
    let dir = TempDir::new("err-raw2");
    let p = dir.write("scan.raw", &[0u8; 1000]);
    fails(&["info", s(&p), "--type", "u8"], &["scan.raw", "--dims"]);
    fails(
        &["info", s(&p), "--dims", "10,10,10"],
        &["scan.raw", "--type"],
    );
}

#[test]
fn error_raw_wrong_length() {
    let dir = TempDir::new("err-rawlen");
    let p = dir.write("scan.raw", &[0u8; 999]);
    fails(
        &["info", s(&p), "--dims", "10,10,10", "--type", "u8"],
        &["scan.raw", "too short", "1000", "999"],
    );
    let p = dir.write("long.raw", &[0u8; 1001]);
    let out = dir.path("o.png");
    fails(
        &[
            "render",
            s(&p),
            "--dims",
            "10,10,10",
            "--type",
            "u8",
            "-o",
            s(&out),
        ],
        &["long.raw", "too long"],
    );
    fails(
        &["info", s(&p), "--dims", "10,0,10", "--type", "u8"],
        &["--dims"],
    );
    fails(
        &["info", s(&p), "--dims", "10,10,10", "--type", "u64"],
        &["--type"],
    );
}

#[test]
fn error_bad_window() {
    let dir = TempDir::new("err-window");
    let out = dir.path("o.png");
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--window",
            "5:1",
        ],
        &["--window", "5:1"],
    );
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--window",
            "nonsense",
        ],
        &["--window"],
    );
    assert!(!out.exists());
}

#[test]
fn error_zero_step() {
    let dir = TempDir::new("err-step");
    let out = dir.path("o.png");
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--step",
            "0",
        ],
        &["step"],
    );
    assert!(!out.exists());
}

#[test]
fn error_output_extension() {
    let dir = TempDir::new("err-ext");
    let out = dir.path("picture.jpg");
    fails(
        &["render", "--sample", "-o", s(&out), "--size", "8x8"],
        &["picture.jpg", ".png"],
    );
    assert!(!out.exists());
}

#[test]
fn error_unknown_transfer_function() {
    let dir = TempDir::new("err-tf");
    let out = dir.path("o.png");
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--tf",
            "nosuch",
        ],
        &["nosuch", "transfer function"],
    );
    let missing = dir.path("missing.json");
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--tf",
            s(&missing),
        ],
        &["missing.json"],
    );
    let bad = dir.write("bad.json", b"{ this is not json");
    fails(
        &[
            "render",
            "--sample",
            "-o",
            s(&out),
            "--size",
            "8x8",
            "--tf",
            s(&bad),
        ],
        &["bad.json"],
    );
    fails(
        &["tf", "show", "nosuch", "-o", s(&dir.path("t.png"))],
        &["nosuch"],
    );
    assert!(!out.exists());
}

#[test]
fn error_usage() {
    // clap's usage errors (exit 2) also say "error".
    fails(&["render", "--sample"], &[]);
    fails(
        &["render", "--sample", "-o", "x.png", "--mode", "nosuch"],
        &["nosuch"],
    );
    fails(&["nosuch-command"], &[]);
    fails(
        &["render", "--sample", "-o", "x.png", "--size", "0x10"],
        &["--size"],
    );
}

/// A closed stdout (`voxray info x.nrrd | head -1`) ends the output quietly.
#[test]
fn closed_stdout_is_not_a_panic() {
    let mut child = VOXRAY
        .command(&["info", "--sample"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // close the read end before voxray has loaded the sample
    let out = child.wait_with_output().unwrap();
    let stderr = text(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

// --------------------------------------------------------------------- tf

#[test]
fn tf_list() {
    let out = ok(&["tf", "list"]);
    let names: Vec<&str> = out
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    for want in [
        "grey",
        "ct-bone",
        "ct-skin-muscle",
        "mr-default",
        "hot-metal",
        "viridis",
    ] {
        assert!(names.contains(&want), "tf list lacks {want}: {out}");
    }
}

#[test]
fn tf_show_writes_png() {
    let dir = TempDir::new("tf-show");
    let out = dir.path("tf.png");
    ok(&["tf", "show", "viridis", "-o", s(&out)]);
    let (w, h) = png_size(&out);
    assert!(w > 0 && h > 0);
    fails(
        &["tf", "show", "viridis", "-o", s(&dir.path("tf.jpg"))],
        &["tf.jpg"],
    );
}

#[test]
fn tf_export_then_render_with_it() {
    let dir = TempDir::new("tf-export");
    let json = dir.path("t.json");
    ok(&[
        "tf",
        "export",
        "ct-bone",
        "-o",
        s(&json),
        "--window",
        "-1000:2000",
    ]);
    let text = std::fs::read_to_string(&json).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("exported tf is not JSON ({e}): {text}"));
    assert!(v.is_array() || v.is_object(), "{v}");
    let img = dir.path("y.png");
    ok(&[
        "render",
        "--sample",
        "--tf",
        s(&json),
        "-o",
        s(&img),
        "--size",
        "16x16",
        "--quiet",
    ]);
    assert_eq!(png_size(&img), (16, 16));
    fails(
        &[
            "tf",
            "export",
            "ct-bone",
            "-o",
            s(&json),
            "--window",
            "2000:-1000",
        ],
        &["--window"],
    );
}

// ------------------------------------------------------------------ bench

#[test]
fn bench_small() {
    let out = ok(&[
        "bench",
        "--volume-size",
        "24",
        "--frames",
        "2",
        "--mode",
        "composite",
    ]);
    let rows: Vec<serde_json::Value> = out
        .lines()
        .filter(|l| l.trim_start().starts_with('{'))
        .map(|l| json_of(l.trim()))
        .collect();
    assert_eq!(rows.len(), 1, "one JSON row for one mode: {out}");
    let r = &rows[0];
    for key in ["mode", "backend", "median_ms", "samples_per_s"] {
        assert!(r.get(key).is_some(), "bench row lacks {key}: {r}");
    }
    assert_eq!(r["mode"], "composite");
    assert_eq!(r["backend"], "cpu");
    assert!(r["median_ms"].as_f64().is_some_and(|m| m >= 0.0), "{r}");
    assert!(r["samples_per_s"].as_f64().is_some_and(|m| m >= 0.0), "{r}");
}

/// A given volume with the benchmark scene's camera and a transfer function
/// file (what scripts/bench_vs_peers.sh times against VTK), and the scene
/// itself at another image size.
#[test]
fn bench_scene_camera_and_size() {
    let tf = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/scenes/ct-bone.json"
    );
    let out = ok(&[
        "bench",
        "--sample",
        "--scene-camera",
        "--tf",
        tf,
        "--window",
        "0:255",
        "--size",
        "48x32",
        "--frames",
        "2",
        "--mode",
        "composite",
    ]);
    let row = out
        .lines()
        .find(|l| l.trim_start().starts_with('{'))
        .map(|l| json_of(l.trim()))
        .expect("a JSON row");
    assert_eq!(row["camera"], "scene", "{row}");
    assert_eq!(row["tf"], "bench-ct-bone", "{row}");
    assert_eq!(row["image"], serde_json::json!([48, 32]), "{row}");
    assert_eq!(row["window"], serde_json::json!([0.0, 255.0]), "{row}");
    let out = ok(&[
        "bench",
        "--volume-size",
        "16",
        "--size",
        "40x40",
        "--frames",
        "1",
        "--mode",
        "mip",
    ]);
    let row = out
        .lines()
        .find(|l| l.trim_start().starts_with('{'))
        .map(|l| json_of(l.trim()))
        .expect("a JSON row");
    assert_eq!(row["image"], serde_json::json!([40, 40]), "{row}");
    assert_eq!(row["camera"], "scene", "{row}");
}

// ------------------------------------------------------------------ backends

/// With no adapter (here: only a backend Linux does not have), `--backend gpu`
/// fails with a clear message and `--backend auto` falls back to the CPU.
#[test]
fn no_gpu_adapter() {
    let dir = TempDir::new("nogpu");
    let out_png = dir.path("x.png");
    let run = |backend: &str| {
        VOXRAY
            .command(&[
                "render",
                "--sample",
                "--size",
                "16x16",
                "-o",
                s(&out_png),
                "--backend",
                backend,
            ])
            .env("WGPU_BACKEND", "dx12")
            .output()
            .unwrap()
    };
    let gpu = run("gpu");
    let err = text(&gpu.stderr);
    assert!(
        !gpu.status.success() && err.contains("no GPU adapter") && err.contains("--backend cpu"),
        "{err}"
    );
    let auto = run("auto");
    let err = text(&auto.stderr);
    assert!(auto.status.success(), "{err}");
    assert!(err.contains("rendering on the CPU"), "{err}");
    assert!(out_png.is_file());
}

/// Where an adapter exists, the GPU backend renders the same PNG as the CPU.
#[test]
fn gpu_backend_renders_like_the_cpu() {
    let dir = TempDir::new("gpu-png");
    let (a, b) = (dir.path("cpu.png"), dir.path("gpu.png"));
    ok(&[
        "render",
        "--sample",
        "--size",
        "48x40",
        "--shade",
        "--window",
        "40:255",
        "-o",
        s(&a),
        "--backend",
        "cpu",
    ]);
    let out = VOXRAY.run(&[
        "render",
        "--sample",
        "--size",
        "48x40",
        "--shade",
        "--window",
        "40:255",
        "-o",
        s(&b),
        "--backend",
        "gpu",
    ]);
    if !out.status.success() {
        let err = text(&out.stderr);
        voxray_testkit::skip::missing(voxray_testkit::skip::REQUIRE_GPU, err);
        return;
    }
    let (wa, ha, pa) = voxray_core::image::read_png_rgb8(&a).unwrap();
    let (wb, hb, pb) = voxray_core::image::read_png_rgb8(&b).unwrap();
    assert_eq!((wa, ha, wb, hb), (48, 40, 48, 40));
    let c = voxray_core::image::compare_rgb8(&pa, &pb, 8);
    assert!(c.mean_abs <= 1.0 && c.share_over <= 0.005, "{c:?}");
    assert!(pa.iter().any(|&v| v > 20), "the picture is not empty");
}

// ---------------------------------------------------------------- bricked

/// A raw file (here an uncompressed NIfTI) is read in place: `render
/// --bricked` draws the dense render's PNG at level 0, builds its pyramid
/// once into the cache folder and reuses it, and `convert` to OME-Zarr
/// streams its planes into the same chunks as converting the volume whole.
#[test]
fn render_bricked_and_convert_read_a_raw_file_in_place() {
    let dir = TempDir::new("render-mapped");
    let cache = dir.path("cache");
    let nii = dir.path("lobster.nii");
    ok(&["convert", "--sample", s(&nii)]);
    let common = [
        "--mode",
        "composite",
        "--tf",
        "ct-bone",
        "--size",
        "96x80",
        "--quiet",
    ];
    let run = |args: &[&str]| {
        let out = VOXRAY
            .command(args)
            .env("VOXRAY_CACHE_DIR", &cache)
            .output()
            .unwrap();
        assert!(out.status.success(), "{args:?}: {}", text(&out.stderr));
    };
    let dense = dir.path("dense.png");
    let bricked = dir.path("bricked.png");
    run(&[&["render", s(&nii), "-o", s(&dense)][..], &common].concat());
    run(&[
        &[
            "render",
            s(&nii),
            "--bricked",
            "--level",
            "0",
            "--brick",
            "16",
            "-o",
            s(&bricked),
        ][..],
        &common,
    ]
    .concat());
    assert_eq!(
        std::fs::read(&dense).unwrap(),
        std::fs::read(&bricked).unwrap(),
        "bricked level 0 is the dense image"
    );
    let entries: Vec<_> = std::fs::read_dir(cache.join("pyramid"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(entries.len(), 1, "one pyramid entry: {entries:?}");
    let done = entries[0].join("done");
    let stamp = std::fs::metadata(&done).unwrap().modified().unwrap();
    // A coarser level, from the pyramid built on the first run, not built again.
    let coarse = dir.path("coarse.png");
    run(&[
        &[
            "render",
            s(&nii),
            "--bricked",
            "--level",
            "1",
            "-o",
            s(&coarse),
        ][..],
        &common,
    ]
    .concat());
    assert_eq!(
        std::fs::metadata(&done).unwrap().modified().unwrap(),
        stamp,
        "the pyramid is reused"
    );
    assert_ne!(
        std::fs::read(&coarse).unwrap(),
        std::fs::read(&dense).unwrap()
    );
    let zarr_level1 = dir.path("zarr1.png");
    let whole = dir.path("whole.ome.zarr");
    run(&["convert", s(&nii), s(&whole)]);
    run(&[
        &[
            "render",
            s(&whole),
            "--bricked",
            "--level",
            "1",
            "-o",
            s(&zarr_level1),
        ][..],
        &common,
    ]
    .concat());
    assert_eq!(
        std::fs::read(&coarse).unwrap(),
        std::fs::read(&zarr_level1).unwrap(),
        "level 1 of the pyramid and of the OME-Zarr"
    );
    // Streamed (the raw NIfTI) against read whole (a gzip NIfTI of the same voxels): the same chunks.
    let gz = dir.path("lobster.nii.gz");
    ok(&["convert", "--sample", s(&gz)]);
    let from_gz = dir.path("gz.ome.zarr");
    ok(&["convert", s(&gz), s(&from_gz)]);
    voxray_testkit::files::same_files(&whole, &from_gz)
        .unwrap_or_else(|e| panic!("streamed and whole conversions: {e}"));
    // A raw file cut short: an error naming it, nothing written.
    let short = dir.path("short.nii");
    let bytes = std::fs::read(&nii).unwrap();
    std::fs::write(&short, &bytes[..bytes.len() - 1000]).unwrap();
    fails(
        &["convert", s(&short), s(&dir.path("short.ome.zarr"))],
        &["short.nii"],
    );
    assert!(!dir.path("short.ome.zarr").exists());
    fails(
        &["render", s(&short), "--bricked", "-o", s(&bricked)],
        &["short.nii"],
    );
    // A cache folder that cannot be made (a file stands there): an error naming it, not a panic.
    let blocked = dir.path("not-a-folder");
    std::fs::write(&blocked, b"x").unwrap();
    let out = VOXRAY
        .command(&["render", s(&nii), "--bricked", "-o", s(&bricked)])
        .env("VOXRAY_CACHE_DIR", &blocked)
        .output()
        .unwrap();
    let err = text(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("not-a-folder")
            && err.contains("VOXRAY_CACHE_DIR")
            && !err.contains("panicked"),
        "{err}"
    );
}

/// `render --bricked` of an OME-Zarr folder (read a brick at a time) gives
/// the dense render's PNG at level 0, a coarser level with a smaller budget,
/// and clear errors for what cannot work.
#[test]
fn render_bricked_from_ome_zarr() {
    let dir = TempDir::new("render-bricked");
    let zarr = dir.path("lobster.ome.zarr");
    ok(&["convert", "--sample", s(&zarr)]);
    let common = [
        "--mode",
        "composite",
        "--tf",
        "ct-bone",
        "--size",
        "96x80",
        "--quiet",
    ];
    let dense = dir.path("dense.png");
    let bricked = dir.path("bricked.png");
    ok(&[
        &["render", s(&zarr), "--level", "0", "-o", s(&dense)][..],
        &common,
    ]
    .concat());
    ok(&[
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--level",
            "0",
            "--brick",
            "16",
            "-o",
            s(&bricked),
        ][..],
        &common,
    ]
    .concat());
    assert_eq!(
        std::fs::read(&dense).unwrap(),
        std::fs::read(&bricked).unwrap(),
        "bricked level 0 is the dense image"
    );
    // The level rule, and its report.
    let out = VOXRAY.run(&[
        "render",
        s(&zarr),
        "--bricked",
        "--size",
        "24x24",
        "-o",
        s(&bricked),
    ]);
    let err = text(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("voxray: level ") && !err.contains("voxray: level 0 "),
        "24 pixels take a coarse level: {err}"
    );
    fails(
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--level",
            "0",
            "--memory-budget",
            "64k",
            "-o",
            s(&bricked),
        ],
        &["--level 0", "memory budget"],
    );
    fails(
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--memory-budget",
            "lots",
            "-o",
            s(&bricked),
        ],
        &["--memory-budget lots"],
    );
    fails(
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--brick",
            "12",
            "-o",
            s(&bricked),
        ],
        &["brick size 12"],
    );
    fails(
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--level-quality",
            "0",
            "-o",
            s(&bricked),
        ],
        &["--level-quality 0"],
    );
    fails(
        &[
            "render",
            s(&zarr),
            "--memory-budget",
            "1G",
            "-o",
            s(&bricked),
        ],
        &["--memory-budget acts only with --bricked"],
    );
    // `voxray synth`: the benchmark field at N³, by extension; bad sizes and existing outputs refused.
    let ml = dir.path("ml.nrrd");
    ok(&["synth", "--size", "24", s(&ml)]);
    let info = json_of(ok(&["info", s(&ml), "--json"]).trim());
    assert_eq!(floats(&info["dims"]), vec![24.0, 24.0, 24.0]);
    fails(&["synth", "--size", "24", s(&ml)], &["exists already"]);
    fails(
        &["synth", "--size", "1", s(&dir.path("tiny.nrrd"))],
        &["2 to 2048"],
    );
    // The GPU's brick pool where there is an adapter, else the CPU.
    let auto = dir.path("auto.png");
    ok(&[
        &[
            "render",
            s(&zarr),
            "--bricked",
            "--backend",
            "auto",
            "-o",
            s(&auto),
        ][..],
        &common,
    ]
    .concat());
    assert_eq!(png_size(&auto), (96, 80));
}
