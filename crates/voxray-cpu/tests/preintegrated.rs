//! Pre-integrated compositing (`--preintegrated`) on scenes whose answer is
//! known: a slab of constant opacity, and a thin spike of the transfer
//! function crossed by a linear ramp, which sampling alone misses at coarse
//! steps and pre-integration does not.

use voxray_core::math::table_lookup;
use voxray_core::tf::{ColorPoint, OpacityPoint, TransferFunction};
use voxray_core::{synth, Camera, Mode, Projection, RenderSettings, View, Volume};
use voxray_cpu::render;

mod common;

fn ortho(volume: &Volume) -> Camera {
    let view = View {
        projection: Projection::Orthographic,
        ..View::default()
    };
    Camera::orbit(volume.box_size(), &view, 1.0).unwrap()
}

/// Red, opaque only in a spike `width` wide (table units 0..1) around the
/// middle of the window, peaking at `peak`.
fn spike_tf(peak: f32, width: f32) -> TransferFunction {
    TransferFunction {
        name: "spike".into(),
        colors: vec![
            ColorPoint { x: 0.0, rgb: [1.0, 0.0, 0.0] },
            ColorPoint { x: 1.0, rgb: [1.0, 0.0, 0.0] },
        ],
        opacity: vec![
            OpacityPoint::new(0.0, 0.0),
            OpacityPoint::new(0.5 - width / 2.0, 0.0),
            OpacityPoint::new(0.5, peak),
            OpacityPoint::new(0.5 + width / 2.0, 0.0),
            OpacityPoint::new(1.0, 0.0),
        ],
    }
}

#[test]
fn a_slab_has_its_opacity_at_every_step() {
    // A constant slab 30 voxels thick, α 0.1 per voxel: 1 − 0.9^30 whatever
    // the step (every segment is of one value: the diagonal of the table).
    let v = synth::constant([11, 11, 31], [1.0; 3], 0.5).unwrap();
    let expected = 1.0 - 0.9f32.powf(30.0);
    for step in [0.1, 0.3, 0.5, 1.0, 1.3, 2.0, 5.0] {
        let s = RenderSettings {
            mode: Mode::Composite,
            step,
            window: Some((0.0, 1.0)),
            transfer_function: Some(TransferFunction {
                name: "flat".into(),
                colors: vec![ColorPoint { x: 0.0, rgb: [1.0; 3] }, ColorPoint { x: 1.0, rgb: [1.0; 3] }],
                opacity: vec![OpacityPoint::new(0.0, 0.1), OpacityPoint::new(1.0, 0.1)],
            }),
            early_termination: 1.0,
            preintegrated: true,
            ..Default::default()
        };
        let a = render(&v, &s, &ortho(&v), 16, 16).unwrap().image.get(8, 8)[3];
        assert!((a - expected).abs() < 1e-4, "step {step}: {a} vs {expected}");
    }
}

/// The opacity of a ray along a ramp whose table coordinate runs from 0 to
/// 255 over `length` voxels: 1 − exp(−∫ τ), τ = −ln(1 − α) per voxel, with
/// α the baked table's, integrated finely.
fn ramp_opacity(tf: &TransferFunction, length: f32) -> f32 {
    let table = tf.bake();
    let n = 255 * 1000;
    let dx = 255.0 / n as f32;
    let depth: f64 = (0..n)
        .map(|i| {
            let a = table_lookup(&table, (i as f32 + 0.5) * dx)[3];
            -(1.0 - a as f64).ln() * (dx * length / 255.0) as f64
        })
        .sum();
    1.0 - (-depth).exp() as f32
}

#[test]
fn a_thin_spike_crossed_by_a_ramp_shows_at_every_step() {
    // The value runs 0..100 along z (100 voxels); the spike is 0.8 data units
    // wide: a sample every 5 voxels (at 2.5, 7.5, ... 47.5, 52.5) misses it.
    let v = synth::ramp([41, 41, 101], 2, 1.0, 0.0).unwrap();
    let tf = spike_tf(0.3, 0.008);
    let expected = ramp_opacity(&tf, 100.0);
    assert!(expected > 0.05, "the spike has opacity: {expected}");
    let settings = |step: f32, preintegrated: bool| RenderSettings {
        mode: Mode::Composite,
        step,
        window: Some((0.0, 100.0)),
        transfer_function: Some(tf.clone()),
        early_termination: 1.0,
        preintegrated,
        ..Default::default()
    };
    let cam = ortho(&v);
    for step in [0.25, 0.5, 1.0, 2.0, 5.0] {
        let p = render(&v, &settings(step, true), &cam, 16, 16).unwrap().image.get(8, 8);
        assert!(
            (p[3] - expected).abs() < 0.04 * expected,
            "step {step}: {} vs {expected}",
            p[3]
        );
        assert!((p[0] - p[3]).abs() < 1e-5, "step {step}: red as opaque as it is: {p:?}");
        assert_eq!(p[1], 0.0);
    }
    // Sampling alone: close at a fine step, the spike missed at step 5.
    let fine = render(&v, &settings(0.05, false), &cam, 16, 16).unwrap().image.get(8, 8)[3];
    assert!((fine - expected).abs() < 0.04 * expected, "step 0.05: {fine} vs {expected}");
    let coarse = render(&v, &settings(5.0, false), &cam, 16, 16).unwrap().image.get(8, 8)[3];
    assert!(coarse < 0.1 * expected, "step 5 without pre-integration: {coarse}");
}

#[test]
fn without_opacity_correction_a_segment_is_one_unit() {
    // The table's α per sample, as sampling alone takes it: a constant slab
    // of 30 voxels at step 2 has 15 samples of α 0.1.
    let v = synth::constant([11, 11, 31], [1.0; 3], 0.5).unwrap();
    let s = RenderSettings {
        mode: Mode::Composite,
        step: 2.0,
        window: Some((0.0, 1.0)),
        transfer_function: Some(TransferFunction {
            name: "flat".into(),
            colors: vec![ColorPoint { x: 0.0, rgb: [1.0; 3] }, ColorPoint { x: 1.0, rgb: [1.0; 3] }],
            opacity: vec![OpacityPoint::new(0.0, 0.1), OpacityPoint::new(1.0, 0.1)],
        }),
        opacity_correction: false,
        early_termination: 1.0,
        preintegrated: true,
        ..Default::default()
    };
    let a = render(&v, &s, &ortho(&v), 16, 16).unwrap().image.get(8, 8)[3];
    let plain = render(&v, &RenderSettings { preintegrated: false, ..s.clone() }, &ortho(&v), 16, 16)
        .unwrap()
        .image
        .get(8, 8)[3];
    assert!((a - (1.0 - 0.9f32.powi(15))).abs() < 1e-4, "{a}");
    assert!((a - plain).abs() < 1e-5, "{a} vs {plain}");
}

#[test]
fn skipping_leaves_pre_integrated_images_unchanged() {
    // Thin features of the table are what pre-integration is for, and what a
    // skip past a block could lose: a narrow band of the sphere's distance
    // field, and the lobster's default table.
    let lobster = voxray_core::sample::lobster();
    let sphere = synth::sphere_distance([30, 30, 30], [1.0, 1.0, 1.5], 10.0).unwrap();
    let ml = synth::marschner_lobb(40).unwrap();
    let cases: [(&Volume, (f32, f32), Option<TransferFunction>); 3] = [
        (&lobster, (40.0, 255.0), None),
        (&sphere, (-15.0, 15.0), Some(spike_tf(0.8, 0.02))),
        (&ml, (0.0, 255.0), Some(spike_tf(0.9, 0.01))),
    ];
    for (v, window, tf) in &cases {
        for (az, el) in [(0.0, 0.0), (30.0, 20.0), (135.0, -50.0)] {
            let cam = Camera::orbit(
                v.box_size(),
                &View {
                    azimuth: az,
                    elevation: el,
                    ..View::default()
                },
                1.0,
            )
            .unwrap();
            for shade in [false, true] {
                for step in [0.7, 3.0, 12.0] {
                    let s = RenderSettings {
                        mode: Mode::Composite,
                        window: Some(*window),
                        transfer_function: tf.clone(),
                        shade,
                        step,
                        preintegrated: true,
                        ..Default::default()
                    };
                    let what = format!("{} az {az} shade {shade} step {step}", v.name);
                    common::skipping_is_exact(v, &s, &cam, 40, 50, &what);
                }
            }
        }
    }
}

#[test]
fn pre_integration_changes_only_composite() {
    let v = voxray_core::sample::lobster();
    let cam = ortho(&v);
    for mode in [Mode::Xray, Mode::Mip, Mode::Minip, Mode::Iso] {
        let s = RenderSettings::new(mode);
        let a = render(&v, &s, &cam, 24, 24).unwrap().image;
        let b = render(&v, &RenderSettings { preintegrated: true, ..s }, &cam, 24, 24)
            .unwrap()
            .image;
        assert_eq!(a, b, "{mode:?}");
    }
    let s = RenderSettings { step: 2.0, ..RenderSettings::new(Mode::Composite) };
    let a = render(&v, &s, &cam, 24, 24).unwrap().image;
    let b = render(&v, &RenderSettings { preintegrated: true, ..s }, &cam, 24, 24)
        .unwrap()
        .image;
    assert_ne!(a, b, "composite at step 2");
}
