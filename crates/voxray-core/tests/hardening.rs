//! Bad values and bad files reach the one place that checks them and come
//! back as errors that name the option (or the file) and the value: never a
//! panic, a hang, or an allocation the input did not justify.

use std::time::{Duration, Instant};
use voxray_core::blocks::Blocks;
use voxray_core::formats;
use voxray_core::math::RaySegments;
use voxray_core::settings::{check_image_size, MAX_SAMPLES_PER_RAY};
use voxray_core::{Camera, Mode, Phong, RenderSettings, Vec3, View, Volume, VoxelData};

/// A fresh folder for the test (removed when dropped).
fn dir(test: &str) -> voxray_testkit::TempDir {
    voxray_testkit::TempDir::new(test)
}

fn small() -> Volume {
    voxray_core::synth::ramp([4, 3, 5], 0, 1.0, 0.0).unwrap()
}

fn err_of<T: std::fmt::Debug>(r: voxray_core::Result<T>) -> String {
    r.expect_err("must be an error").to_string()
}

#[test]
fn volumes_that_renderers_cannot_take_are_refused() {
    let e = err_of(Volume::new(
        "v",
        [0, 2, 2],
        [1.0; 3],
        VoxelData::U8(vec![].into()),
    ));
    assert!(e.contains("x axis") && e.contains("0×2×2"), "{e}");
    let e = err_of(Volume::new(
        "v",
        [2, 2, 2],
        [1.0; 3],
        VoxelData::U8(vec![0; 7].into()),
    ));
    assert!(e.contains("need 8 values, got 7"), "{e}");
    let e = err_of(Volume::new(
        "v",
        [usize::MAX, usize::MAX, 2],
        [1.0; 3],
        VoxelData::U8(vec![].into()),
    ));
    assert!(e.contains("must hold 1 to"), "{e}");
    for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        let e = err_of(Volume::new(
            "v",
            [2, 2, 2],
            [1.0, bad, 1.0],
            VoxelData::U8(vec![0; 8].into()),
        ));
        assert!(e.contains("spacing along y"), "{e}");
    }
    assert!(voxray_core::synth::marschner_lobb(0).is_err());
    assert!(voxray_core::synth::marschner_lobb(1).is_err());
    // Fields are public: a volume mangled after construction is refused by
    // the renderers' shared checks instead of underflowing the block grid.
    let mut v = small();
    v.dims = [0, 3, 5];
    assert!(err_of(Blocks::new(&v)).contains("at least 2"));
    let mut v = small();
    v.dims = [4, 3, 6];
    assert!(err_of(Blocks::new(&v)).contains("the data holds 60 values"));
    let mut v = small();
    v.spacing[2] = f64::NAN;
    assert!(err_of(Blocks::new(&v)).contains("spacing along z"));
}

#[test]
fn every_setting_is_checked_and_named() {
    let v = small();
    let ok = RenderSettings::default();
    assert!(ok.resolve(&v).is_ok());
    let cases: Vec<(RenderSettings, &str)> = vec![
        (
            RenderSettings {
                step: f32::NAN,
                ..ok.clone()
            },
            "step size",
        ),
        (
            RenderSettings {
                step: 1e-30,
                ..ok.clone()
            },
            "step size",
        ),
        (
            RenderSettings {
                step: 0.0,
                ..ok.clone()
            },
            "step size",
        ),
        (
            RenderSettings {
                step: -1.0,
                ..ok.clone()
            },
            "step size",
        ),
        (
            RenderSettings {
                step: f32::INFINITY,
                ..ok.clone()
            },
            "step size",
        ),
        (
            RenderSettings {
                window: Some((f32::NAN, 1.0)),
                ..ok.clone()
            },
            "window",
        ),
        (
            RenderSettings {
                window: Some((2.0, 1.0)),
                ..ok.clone()
            },
            "window",
        ),
        (
            RenderSettings {
                clip_range: Some((0.0, f32::INFINITY)),
                ..ok.clone()
            },
            "clip range",
        ),
        (
            RenderSettings {
                alpha_exponent: f32::NAN,
                ..ok.clone()
            },
            "alpha exponent",
        ),
        (
            RenderSettings {
                alpha_exponent: 0.0,
                ..ok.clone()
            },
            "alpha exponent",
        ),
        (
            RenderSettings {
                early_termination: f32::NAN,
                ..ok.clone()
            },
            "early termination",
        ),
        (
            RenderSettings {
                early_termination: 0.0,
                ..ok.clone()
            },
            "early termination",
        ),
        (
            RenderSettings {
                mode: Mode::Iso,
                iso_value: Some(f32::NAN),
                ..ok.clone()
            },
            "isovalue",
        ),
        (
            RenderSettings {
                iso_value: Some(f32::INFINITY),
                ..ok.clone()
            },
            "isovalue",
        ),
        (
            RenderSettings {
                iso_color: Some([0.5, f32::NAN, 0.5]),
                ..ok.clone()
            },
            "iso colour",
        ),
        (
            RenderSettings {
                background: [2.0, 0.0, 0.0],
                ..ok.clone()
            },
            "background",
        ),
        (
            RenderSettings {
                phong: Phong {
                    ambient: f32::NAN,
                    ..Phong::default()
                },
                ..ok.clone()
            },
            "ambient",
        ),
        (
            RenderSettings {
                phong: Phong {
                    diffuse: -1.0,
                    ..Phong::default()
                },
                ..ok.clone()
            },
            "diffuse",
        ),
        (
            RenderSettings {
                phong: Phong {
                    specular: f32::INFINITY,
                    ..Phong::default()
                },
                ..ok.clone()
            },
            "specular",
        ),
        (
            RenderSettings {
                phong: Phong {
                    shininess: 1e9,
                    ..Phong::default()
                },
                ..ok.clone()
            },
            "shininess",
        ),
        (
            RenderSettings {
                clip_planes: vec![[0.0, 0.0, 1.0, 1.0]; 7],
                ..ok.clone()
            },
            "clip planes: at most 6",
        ),
        (
            RenderSettings {
                clip_planes: vec![[0.0, 0.0, 0.0, 1.0]],
                ..ok.clone()
            },
            "clip plane 0,0,0,1: needs a normal that is not zero",
        ),
        (
            RenderSettings {
                clip_planes: vec![[0.0, f32::NAN, 1.0, 1.0]],
                ..ok.clone()
            },
            "clip plane 0,NaN,1,1: needs finite numbers",
        ),
        (
            RenderSettings {
                crop: Some([[0.0, 2.0], [1.0, 1.0], [0.0, 3.0]]),
                ..ok.clone()
            },
            "crop: the y range",
        ),
        (
            RenderSettings {
                crop: Some([[-1.0, 2.0], [0.0, 1.0], [0.0, 3.0]]),
                ..ok.clone()
            },
            "crop: the x range",
        ),
        (
            // The volume is 4 × 3 × 5: z reaches voxel 4 at most.
            RenderSettings {
                crop: Some([[0.0, 2.0], [0.0, 1.0], [0.0, 4.5]]),
                ..ok.clone()
            },
            "crop: the z range 0:4.5 reaches past",
        ),
    ];
    for (s, needle) in cases {
        let e = err_of(s.resolve(&v));
        assert!(e.contains(needle), "expected an error naming {needle}: {e}");
    }
    // A transfer function holding NaN (from a JSON file, say) is refused.
    let mut tf = voxray_core::tf::preset("grey").unwrap();
    tf.opacity[0].alpha = f32::NAN;
    let e = err_of(
        RenderSettings {
            transfer_function: Some(tf),
            ..ok.clone()
        }
        .resolve(&v),
    );
    assert!(e.contains("transfer function"), "{e}");
    // A step so small for the box that a ray would take more than the cap.
    let long = voxray_core::synth::constant([2, 2, 2], [1e6, 1.0, 1.0], 1.0).unwrap();
    let e = err_of(
        RenderSettings {
            step: 0.01,
            ..ok.clone()
        }
        .resolve(&long),
    );
    assert!(
        e.contains("too small") && e.contains(&MAX_SAMPLES_PER_RAY.to_string()),
        "{e}"
    );
}

#[test]
fn cameras_and_image_sizes_are_checked() {
    let size = Vec3::new(10.0, 8.0, 6.0);
    for (view, needle) in [
        (
            View {
                azimuth: f32::NAN,
                ..View::default()
            },
            "azimuth",
        ),
        (
            View {
                elevation: f32::NEG_INFINITY,
                ..View::default()
            },
            "elevation",
        ),
        (
            View {
                zoom: 0.0,
                ..View::default()
            },
            "zoom",
        ),
        (
            View {
                zoom: f32::NAN,
                ..View::default()
            },
            "zoom",
        ),
        (
            View {
                fov: 180.0,
                ..View::default()
            },
            "field of view",
        ),
        (
            View {
                fov: f32::NAN,
                ..View::default()
            },
            "field of view",
        ),
    ] {
        let e = err_of(Camera::orbit(size, &view, 1.0));
        assert!(e.contains(needle), "{needle}: {e}");
    }
    assert!(Camera::orbit(size, &View::default(), f32::NAN).is_err());
    assert!(Camera::orbit(Vec3::new(f32::NAN, 1.0, 1.0), &View::default(), 1.0).is_err());
    let eye = Vec3::new(0.0, 0.0, 10.0);
    assert!(
        Camera::look_at(eye, eye, Vec3::new(0.0, 1.0, 0.0), 30.0).is_err(),
        "eye at the focal point"
    );
    assert!(
        Camera::look_at(eye, Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), 30.0).is_err(),
        "view up along the view"
    );
    assert!(Camera::look_at(
        Vec3::new(f32::NAN, 0.0, 0.0),
        Vec3::ZERO,
        Vec3::new(0.0, 1.0, 0.0),
        30.0
    )
    .is_err());
    // A camera built field by field is checked by the renderers' shared check.
    let good = Camera::orbit(size, &View::default(), 1.0).unwrap();
    assert!(good.validate().is_ok());
    for bad in [
        Camera {
            eye: Vec3::new(f32::NAN, 0.0, 0.0),
            ..good
        },
        Camera {
            forward: Vec3::new(0.0, 0.0, 0.0),
            ..good
        },
        Camera {
            up: good.forward,
            ..good
        },
        Camera {
            half_height: 0.0,
            ..good
        },
        Camera {
            half_height: f32::INFINITY,
            ..good
        },
        Camera {
            eye: Vec3::new(1e30, 0.0, 0.0),
            ..good
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
        assert!(RenderSettings::default()
            .resolve_frame(&small(), &bad, 8, 8)
            .is_err());
    }
    for (w, h) in [(0, 1), (1, 0), (16385, 4), (4, 100_000)] {
        let e = err_of(check_image_size(w, h));
        assert!(e.contains("image size"), "{e}");
        assert!(RenderSettings::default()
            .resolve_frame(&small(), &good, w, h)
            .is_err());
    }
    assert!(check_image_size(16384, 1).is_ok());
}

/// An endless or NaN ray (a degenerate camera) is cut to the cap, so no
/// walk over its samples can run for ever.
#[test]
fn a_ray_never_has_more_samples_than_the_cap() {
    for (t0, t1, dt) in [
        (0.0, f32::INFINITY, 0.5),
        (0.0, f32::NAN, 0.5),
        (f32::NAN, 1.0, 0.5),
        (0.0, 1e30, 1e-30),
        (0.0, 1.0, 0.0),
    ] {
        let s = RaySegments::new(t0, t1, dt, 0.5, 1000);
        assert!((1..=1000).contains(&s.count), "{t0} {t1} {dt}: {}", s.count);
    }
    let r = RenderSettings::default().resolve(&small()).unwrap();
    let diag = small().box_size().length();
    assert_eq!(r.max_samples, (diag / 0.5).ceil() as u32 + 2);
}

fn nrrd_header(fields: &str) -> String {
    format!("NRRD0004\n{fields}\n")
}

#[test]
fn an_axis_longer_than_the_samplers_handle_is_refused() {
    // 8388611×2×2 bytes: small enough to write, too long an axis to sample.
    let d = dir("long-axis");
    let p = d.path("long.nrrd");
    let mut bytes =
        nrrd_header("type: uint8\ndimension: 3\nsizes: 8388611 2 2\nencoding: raw\n").into_bytes();
    bytes.resize(bytes.len() + 8388611 * 4, 7);
    std::fs::write(&p, bytes).unwrap();
    let e = err_of(formats::load(&p));
    assert!(
        e.contains("long.nrrd") && e.contains("longer than voxray handles"),
        "{e}"
    );
}

#[test]
fn detached_data_files_are_checked_before_they_are_read() {
    let d = dir("detached");
    // Missing: the error names the header the user gave and the data file.
    let p = d.path("missing.nhdr");
    std::fs::write(
        &p,
        nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: gone.raw"),
    )
    .unwrap();
    let e = err_of(formats::load(&p));
    assert!(
        e.contains("missing.nhdr") && e.contains("gone.raw") && e.contains("no such file"),
        "{e}"
    );
    // A device, a folder: refused without reading.
    for (name, target) in [("dev.nhdr", "/dev/zero"), ("dir.nhdr", "/tmp")] {
        let p = d.path(name);
        std::fs::write(
            &p,
            nrrd_header(&format!(
                "type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: {target}"
            )),
        )
        .unwrap();
        let t = Instant::now();
        let e = err_of(formats::load(&p));
        assert!(e.contains(name) && e.contains(target), "{e}");
        assert!(t.elapsed() < Duration::from_secs(1));
    }
    // A data file of 16 GiB (sparse: no disk used) for 8 voxels: its size is
    // checked first, so nothing near its length is read or allocated.
    let big = d.path("big.raw");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(16 << 30)
        .unwrap();
    for (name, enc) in [("big-raw.nhdr", "raw"), ("big-gz.nhdr", "gzip")] {
        let p = d.path(name);
        std::fs::write(
            &p,
            nrrd_header(&format!(
                "type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: {enc}\ndata file: big.raw"
            )),
        )
        .unwrap();
        let t = Instant::now();
        let e = err_of(formats::load(&p));
        assert!(e.contains("big.raw"), "{e}");
        assert!(
            t.elapsed() < Duration::from_secs(1),
            "{name} took {:?}",
            t.elapsed()
        );
    }
    let _ = std::fs::remove_file(&big);
}

#[test]
fn an_attached_header_is_read_without_the_whole_file() {
    // A 16 GiB sparse file whose header declares 8 voxels: too long, found
    // from the length alone.
    let d = dir("attached");
    let p = d.path("huge.nrrd");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&p).unwrap();
        f.write_all(
            nrrd_header("type: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n").as_bytes(),
        )
        .unwrap();
        f.set_len(16 << 30).unwrap();
    }
    let t = Instant::now();
    let e = err_of(formats::load(&p));
    assert!(
        e.contains("huge.nrrd") && e.contains("does not match the sizes"),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(1));
    let _ = std::fs::remove_file(&p);
}
