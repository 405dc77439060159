//! The study end to end on a small volume with detail (Marschner–Lobb),
//! quick grid: metrics, series, report and files; and the gallery presets.

use voxray_core::{Interpolation, RenderSettings, View};
use voxray_study::{gallery, metrics, report, Backend, Config, Sweep};
use voxray_testkit::TempDir;

/// The GPU context where there is one (required when VOXRAY_REQUIRE_GPU=1);
/// without one, the CPU series only.
fn gpu() -> Option<std::sync::Arc<voxray_gpu::GpuContext>> {
    voxray_testkit::skip::gpu(voxray_gpu::GpuContext::new).map(std::sync::Arc::new)
}

fn quick_config() -> Config {
    let base = RenderSettings {
        window: Some((0.0, 255.0)),
        ..RenderSettings::default()
    };
    let view = View {
        azimuth: 30.0,
        elevation: 20.0,
        ..View::default()
    };
    let mut c = Config::quick(base, view, 48);
    c.frames = 1;
    c
}

#[test]
fn quick_study_on_a_small_volume() {
    let volume = std::sync::Arc::new(voxray_core::synth::marschner_lobb(40).unwrap());
    let dir = TempDir::new("study-quick");
    let out = dir.root();
    let config = quick_config();
    let ctx = gpu();
    let study = voxray_study::run(&volume, &config, ctx.as_ref(), out, &|_, _, _| {}).unwrap();
    let narrative = report::write(&study, out, None).unwrap();

    // The reference against itself: PSNR +∞ (capped in files), SSIM 1.
    let (w, h, r) = voxray_core::image::read_png_rgb8(out.join(&study.reference.image)).unwrap();
    assert_eq!((w, h), (48, 48));
    assert_eq!(metrics::psnr(&r, &r), f64::INFINITY);
    assert_eq!(metrics::capped(metrics::psnr(&r, &r)), metrics::PSNR_CAP_DB);
    assert!((metrics::ssim(&r, &r, w, h) - 1.0).abs() < 1e-12);

    // Every SSIM in [−1, 1]; every PSNR finite and positive here.
    for m in &study.measurements {
        assert!((-1.0..=1.0).contains(&m.ssim), "{}: SSIM {}", m.id, m.ssim);
        assert!(m.psnr_db > 0.0, "{}: PSNR {}", m.id, m.psnr_db);
        assert!(m.median_ms > 0.0 && m.samples_per_frame > 0, "{}", m.id);
    }

    // PSNR falls as the step grows (CPU, linear, corrected).
    let cpu_linear = study
        .series
        .iter()
        .find(|s| s.name == "CPU linear" && s.sweep == Sweep::Step)
        .expect("a CPU linear step series");
    let psnr: Vec<f64> = cpu_linear
        .members
        .iter()
        .map(|&i| study.measurements[i].psnr_db)
        .collect();
    let steps: Vec<f32> = cpu_linear
        .members
        .iter()
        .map(|&i| study.measurements[i].setting.step)
        .collect();
    assert_eq!(steps, config.steps);
    for p in psnr.windows(2) {
        assert!(p[1] < p[0], "PSNR must fall as the step grows: {psnr:?}");
    }

    // Sizes: a quarter, a half and native; the enlarged ones compared with native too.
    let sizes = study
        .series
        .iter()
        .find(|s| s.sweep == Sweep::Size)
        .unwrap();
    let edges: Vec<u32> = sizes
        .members
        .iter()
        .map(|&i| study.measurements[i].setting.size)
        .collect();
    assert_eq!(edges, vec![12, 24, 48]);
    for &i in &sizes.members[..2] {
        assert!(study.measurements[i].psnr_vs_native_db.is_some());
    }
    // Uncorrected opacity at a step below 1 is too opaque, above 1 too transparent.
    let unc = |step: f32| {
        study
            .measurements
            .iter()
            .find(|m| !m.setting.opacity_correction && m.setting.step == step)
            .unwrap()
    };
    assert!(unc(0.25).alpha_bias > 0.0, "{}", unc(0.25).alpha_bias);
    assert!(unc(5.0).alpha_bias < 0.0, "{}", unc(5.0).alpha_bias);
    assert_eq!(
        study.gpu.is_some(),
        study
            .measurements
            .iter()
            .any(|m| m.setting.backend == Backend::Gpu)
    );

    // The report names every setting, and every file it points to exists.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for m in &study.measurements {
        assert!(
            html.contains(&report::esc(&m.label)),
            "report lacks {}",
            m.label
        );
        for f in [
            &m.files.image,
            &m.files.compared,
            &m.files.diff,
            &m.files.detail,
            &m.files.detail_diff,
        ] {
            assert!(out.join(f).is_file(), "missing {f}");
            assert!(html.contains(f.as_str()), "report does not show {f}");
        }
    }
    for name in [
        "time-vs-step.svg",
        "psnr-vs-step.svg",
        "ssim-vs-step.svg",
        "error-vs-time.svg",
    ] {
        let svg = std::fs::read_to_string(out.join("plots").join(name)).unwrap();
        assert!(svg.starts_with("<svg") && html.contains(name), "{name}");
    }
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "the report loads nothing from the network"
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + study.measurements.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(
        json["measurements"].as_array().unwrap().len(),
        study.measurements.len()
    );
    assert!(!narrative.is_empty());
    assert!(
        narrative.iter().any(|p| p.contains("knee")),
        "{narrative:?}"
    );

    // Same inputs, same image bytes.
    let again_dir = TempDir::new("study-quick-again");
    let again = again_dir.root();
    let study2 = voxray_study::run(&volume, &config, ctx.as_ref(), again, &|_, _, _| {}).unwrap();
    for (a, b) in study.measurements.iter().zip(&study2.measurements) {
        assert_eq!(a.id, b.id);
        let x = std::fs::read(out.join(&a.files.diff)).unwrap();
        let y = std::fs::read(again.join(&b.files.diff)).unwrap();
        assert!(x == y, "{} differs between runs", a.id);
    }
}

#[test]
fn the_grid_holds_each_setting_once() {
    let c = Config::full(RenderSettings::default(), View::default(), 100);
    let (settings, series) = c.grid(true);
    let ids: std::collections::BTreeSet<String> = settings.iter().map(|s| s.id()).collect();
    assert_eq!(ids.len(), settings.len());
    // Steps 0.1..5 for CPU and GPU, linear, nearest and cubic;
    // pre-integrated; uncorrected; 4 sizes each.
    assert_eq!(c.steps, vec![0.1, 0.25, 0.5, 1.0, 2.0, 5.0]);
    assert_eq!(series.len(), 6 + 1 + 1 + 2);
    assert_eq!(series[2].name, "CPU cubic");
    assert!(series[2].members.iter().all(|&i| settings[i].interpolation == Interpolation::Cubic));
    assert_eq!(series[6].name, "CPU linear pre-integrated");
    let pre: Vec<(f32, bool)> = series[6]
        .members
        .iter()
        .map(|&i| (settings[i].step, settings[i].preintegrated))
        .collect();
    assert_eq!(pre, c.steps.iter().map(|&s| (s, true)).collect::<Vec<_>>());
    assert!(settings.iter().filter(|s| s.preintegrated).count() == c.steps.len());
    // Pre-integrated as the base: the comparison series samples instead.
    let pre_base = Config::full(
        RenderSettings {
            preintegrated: true,
            ..RenderSettings::default()
        },
        View::default(),
        100,
    );
    let (ps, pseries) = pre_base.grid(false);
    assert_eq!(pseries[3].name, "CPU linear sampled");
    assert!(pseries[0].members.iter().all(|&i| ps[i].preintegrated));
    assert!(pseries[3].members.iter().all(|&i| !ps[i].preintegrated));
    let sizes: Vec<u32> = series[8]
        .members
        .iter()
        .map(|&i| settings[i].size)
        .collect();
    assert_eq!(sizes, vec![25, 50, 100, 200]);
    assert_eq!(c.grid(false).1.len(), 3 + 1 + 1 + 1);
}

#[test]
fn bad_settings_are_refused() {
    let mut c = quick_config();
    c.steps = vec![0.5, 0.0];
    assert!(c.validate().is_err());
    let mut c = quick_config();
    c.detail = Some(voxray_study::Rect {
        x: 40,
        y: 40,
        w: 20,
        h: 20,
    });
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("does not fit"), "{e}");
}

#[test]
fn stored_presets_parse_and_cover_the_five() {
    let p = gallery::presets();
    for name in ["lobster", "bonsai", "foot", "engine", "headsq"] {
        let v = p
            .iter()
            .find(|v| v.volume == name)
            .unwrap_or_else(|| panic!("no preset for {name}"));
        assert!(!v.renders.is_empty());
    }
    // The render settings' own schema, with its messages: an unknown mode, a
    // value out of range (named with the preset), the old flat fields.
    let bad = r#"{"volumes": [{"volume": "x", "title": "x", "renders": [{"label": "a", "settings": {"mode": "nope"}}]}]}"#;
    let e = gallery::parse_presets(bad).unwrap_err();
    assert!(e.contains("unknown variant `nope`"), "{e}");
    let bad = r#"{"volumes": [{"volume": "x", "title": "x", "renders": [{"label": "a", "settings": {"step": -1}}]}]}"#;
    let e = gallery::parse_presets(bad).unwrap_err();
    assert!(e.contains("x/a") && e.contains("step size"), "{e}");
    let bad = r#"{"volumes": [{"volume": "x", "title": "x", "renders": [{"label": "a", "mode": "mip"}]}]}"#;
    let e = gallery::parse_presets(bad).unwrap_err();
    assert!(e.contains("unknown field `mode`"), "{e}");
}

#[test]
fn gallery_renders_the_sample_and_the_shared_volumes() {
    let dir = TempDir::new("study-gallery");
    let out = dir.root();
    let presets = gallery::presets();
    let lobster = voxray_core::sample::lobster();
    let mut shots = gallery::render_volume(&lobster, "--sample", &presets, out, 32).unwrap();
    // A volume without a preset gets automatic renders.
    let ml = voxray_core::synth::marschner_lobb(24).unwrap();
    shots.extend(gallery::render_volume(&ml, "ml.nrrd", &presets, out, 32).unwrap());
    assert!(shots.iter().any(|s| !s.preset));
    for name in ["bonsai", "foot", "engine", "headsq"] {
        let Some(path) = voxray_testkit::skip::shared_volume(name) else {
            break;
        };
        let v = voxray_core::formats::load(&path).unwrap();
        shots.extend(
            gallery::render_volume(&v, &format!("{name}.nrrd"), &presets, out, 32).unwrap(),
        );
    }
    let html = gallery::sheet(&shots, &Default::default());
    for s in &shots {
        assert!(out.join(&s.file).is_file(), "{}", s.file);
        assert!(html.contains(&s.file));
        if let Some(t) = &s.tf_file {
            // The exported transfer function reads back.
            voxray_core::TransferFunction::load_paraview(out.join(t), None).unwrap();
        }
    }
}

#[test]
fn a_finer_volume_can_stand_for_the_field() {
    // The same distance field on the same box, twice as finely sampled: the
    // reference comes from it, and the studied linear images score better
    // against it than against themselves would allow (finite PSNR at the
    // reference's own step); a volume on another box is refused by name.
    use voxray_core::synth::sphere_distance;
    let coarse = std::sync::Arc::new(sphere_distance([17; 3], [1.0; 3], 6.0).unwrap());
    let fine = std::sync::Arc::new(sphere_distance([33; 3], [0.5; 3], 6.0).unwrap());
    let mut config = Config::quick(
        RenderSettings {
            mode: voxray_core::Mode::Iso,
            iso_value: Some(0.0),
            ..RenderSettings::default()
        },
        View::default(),
        32,
    );
    config.frames = 1;
    config.gpu = false;
    config.steps = vec![0.5, 2.0];
    config.size_factors = vec![1.0];
    config.reference_volume = Some(fine.clone());
    let dir = TempDir::new("study-reference");
    let study = voxray_study::run(&coarse, &config, None, dir.root(), &|_, _, _| {}).unwrap();
    assert_eq!(study.reference.volume, Some(("sphere".to_string(), [33; 3])));
    let narrative = report::write(&study, dir.root(), None).unwrap();
    assert!(narrative.iter().any(|s| s.contains("rendered from sphere (33×33×33)")), "{narrative:?}");
    for m in &study.measurements {
        assert!(m.psnr_db.is_finite() && m.psnr_db > 10.0, "{}: {}", m.id, m.psnr_db);
    }

    config.reference_volume = Some(std::sync::Arc::new(sphere_distance([33; 3], [1.0; 3], 6.0).unwrap()));
    let e = voxray_study::run(&coarse, &config, None, dir.root(), &|_, _, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("reference volume sphere") && e.contains("same box"), "{e}");
}
