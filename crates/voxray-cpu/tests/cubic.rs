//! Tricubic B-spline sampling (`--interp cubic`) on scenes whose answer is
//! known: a lone voxel (the spline's weights), a constant box (its X-ray
//! length), a linear ramp (reproduced, with its gradient); and skipping,
//! which must reach two voxels for it.

use voxray_core::tf::{ColorPoint, OpacityPoint, TransferFunction};
use voxray_core::{synth, Camera, Interpolation, Mode, Projection, RenderSettings, Vec3, View, Volume};
use voxray_cpu::cubic::Cubic;
use voxray_cpu::render;
use voxray_cpu::sampler::{Grid, Sampler};

mod common;

fn camera(volume: &Volume, azimuth: f32, elevation: f32, projection: Projection) -> Camera {
    let view = View {
        azimuth,
        elevation,
        projection,
        ..View::default()
    };
    Camera::orbit(volume.box_size(), &view, 1.0).unwrap()
}

#[test]
fn a_lone_voxel_reads_the_spline_weights() {
    let n = 9;
    let mut data = vec![0u8; n * n * n];
    data[4 + n * (4 + n * 4)] = 216;
    let grid = Grid::<u8, true>::new(&data, [n; 3]).unwrap();
    let c = Cubic::new(grid, [n; 3]);
    // (2/3)³ at the centre, (1/6)(2/3)² one voxel along an axis, (1/6)³
    // one along each, nothing two away.
    let cases = [
        (Vec3::splat(4.0), 216.0 * 8.0 / 27.0),
        (Vec3::new(4.0, 5.0, 4.0), 216.0 * 4.0 / 54.0),
        (Vec3::new(3.0, 3.0, 3.0), 216.0 / 216.0),
        (Vec3::new(4.0, 4.0, 6.0), 0.0),
        // Halfway between two voxels: w1 = 23/48 along x.
        (Vec3::new(4.5, 4.0, 4.0), 216.0 * (23.0 / 48.0) * (4.0 / 9.0)),
    ];
    for (p, want) in cases {
        let got = c.sample(p);
        assert!((got - want).abs() < 1e-4, "{p:?}: {got} against {want}");
    }
    // Symmetric about the voxel: the gradient vanishes at its centre and
    // points towards it on either side.
    let inv = Vec3::splat(1.0);
    assert!(c.gradient(Vec3::splat(4.0), inv).length() < 1e-4);
    assert!(c.gradient(Vec3::new(4.6, 4.0, 4.0), inv).x < 0.0);
    assert!(c.gradient(Vec3::new(3.4, 4.0, 4.0), inv).x > 0.0);
}

#[test]
fn a_ramp_and_its_gradient_are_reproduced() {
    // v = 3x − 2y + 0.5z + 7 (f32 voxels): the spline reproduces linear
    // fields wherever its taps lie inside the grid (a voxel from the faces).
    let dims = [12, 10, 11];
    let v = Volume::from_f32("ramp", dims, [0.5, 1.0, 2.0], |i, j, k| {
        3.0 * i as f32 - 2.0 * j as f32 + 0.5 * k as f32 + 7.0
    })
    .unwrap();
    let data = match &v.data {
        voxray_core::VoxelData::F32(d) => d.to_vec(),
        _ => unreachable!("from_f32 stores f32"),
    };
    let c = Cubic::new(Grid::<f32, true>::new(&data, dims).unwrap(), dims);
    let inv = Vec3::new(2.0, 1.0, 0.5);
    for p in [
        Vec3::new(1.0, 1.0, 1.0),
        Vec3::new(4.3, 6.9, 2.2),
        Vec3::new(9.99, 7.5, 8.0),
        Vec3::new(5.5, 5.5, 5.5),
    ] {
        let want = 3.0 * p.x - 2.0 * p.y + 0.5 * p.z + 7.0;
        let got = c.sample(p);
        assert!((got - want).abs() < 1e-4, "{p:?}: {got} against {want}");
        let g = c.gradient(p, inv);
        // Data units per world unit: per voxel over the spacing.
        let want = Vec3::new(3.0 * 2.0, -2.0, 0.5 * 0.5);
        assert!((g - want).length() < 1e-4, "{p:?}: {g:?} against {want:?}");
    }
}

#[test]
fn a_constant_box_has_its_x_ray_length() {
    // Weights sum to one: the box reads its value everywhere, so the X-ray
    // through it is value × length, as with linear sampling.
    let v = synth::constant([9, 7, 21], [1.0, 1.0, 1.0], 2.0).unwrap();
    let cam = camera(&v, 0.0, 0.0, Projection::Orthographic);
    for step in [0.3, 0.5, 1.0, 1.7] {
        let s = RenderSettings {
            mode: Mode::Xray,
            interpolation: Interpolation::Cubic,
            step,
            window: Some((0.0, 100.0)),
            ..Default::default()
        };
        let img = render(&v, &s, &cam, 16, 16).unwrap().image;
        // The box is 20 voxels deep along z: 2 × 20 of a window of 100.
        let g = img.get(8, 8)[0];
        assert!((g - 0.4).abs() < 1e-5, "step {step}: {g}");
    }
}

fn band_tf() -> TransferFunction {
    TransferFunction {
        name: "band".into(),
        colors: vec![
            ColorPoint { x: 0.0, rgb: [1.0, 0.6, 0.2] },
            ColorPoint { x: 1.0, rgb: [0.3, 0.7, 1.0] },
        ],
        opacity: vec![
            OpacityPoint::new(0.0, 0.0),
            OpacityPoint::new(0.3, 0.0),
            OpacityPoint::new(0.5, 0.6),
            OpacityPoint::new(0.7, 0.0),
            OpacityPoint::new(1.0, 0.0),
        ],
    }
}

#[test]
fn skipping_leaves_cubic_images_unchanged() {
    // The spline reads two voxels from a sample: skipping by the blocks'
    // one-voxel ranges would lose what lies just past a block, so it uses
    // the dilated blocks. Every mode, on data with sharp empty borders.
    let lobster = voxray_core::sample::lobster();
    let sphere = synth::sphere_distance([30, 30, 30], [1.0, 1.0, 1.5], 10.0).unwrap();
    let ml = synth::marschner_lobb(40).unwrap();
    let cases: [(&Volume, (f32, f32)); 3] = [(&lobster, (40.0, 255.0)), (&sphere, (-2.0, 12.0)), (&ml, (0.0, 255.0))];
    for (v, window) in &cases {
        for (az, el) in [(0.0, 0.0), (30.0, 20.0), (135.0, -50.0)] {
            let cam = camera(v, az, el, Projection::Perspective);
            for (mode, shade) in [
                (Mode::Composite, false),
                (Mode::Composite, true),
                (Mode::Mip, false),
                (Mode::Minip, false),
                (Mode::Iso, false),
                (Mode::Xray, false),
            ] {
                let s = RenderSettings {
                    mode,
                    interpolation: Interpolation::Cubic,
                    window: Some(*window),
                    transfer_function: (mode == Mode::Composite).then(band_tf),
                    iso_value: Some(window.0 + 0.25 * (window.1 - window.0)),
                    clip_range: (mode == Mode::Minip).then_some((window.0 + 1.0, window.1)),
                    shade,
                    step: 0.7,
                    ..Default::default()
                };
                let what = format!("{} az {az} {mode:?} shade {shade}", v.name);
                common::skipping_is_exact(v, &s, &cam, 40, 50, &what);
            }
        }
    }
}

#[test]
fn cubic_is_smooth_where_linear_creases() {
    // An iso-surface of the Marschner–Lobb field: cubic differs from linear
    // (the filter is in effect) but stays close (it is the same surface,
    // smoothed), and is deterministic.
    let v = synth::marschner_lobb(41).unwrap();
    let cam = camera(&v, 30.0, 25.0, Projection::Perspective);
    let s = RenderSettings {
        mode: Mode::Iso,
        iso_value: Some(127.5),
        ..Default::default()
    };
    let lin = render(&v, &s, &cam, 48, 48).unwrap().image;
    let cub_s = RenderSettings { interpolation: Interpolation::Cubic, ..s };
    let cub = render(&v, &cub_s, &cam, 48, 48).unwrap().image;
    assert_ne!(lin, cub);
    let again = render(&v, &cub_s, &cam, 48, 48).unwrap().image;
    assert_eq!(cub, again);
    let hits_lin = voxray_testkit::images::hits(&lin).count();
    let hits_cub = voxray_testkit::images::hits(&cub).count();
    assert!(
        (hits_lin as f64 - hits_cub as f64).abs() < 0.1 * hits_lin as f64,
        "{hits_lin} against {hits_cub} pixels"
    );
}

#[test]
fn dilated_blocks_take_their_neighbours_ranges() {
    // One bright voxel in the middle of block (2, 2, 2) of a 41³ volume.
    let n = 41;
    let v = Volume::from_f32("dot", [n; 3], [1.0; 3], |i, j, k| {
        if (i, j, k) == (20, 20, 20) {
            200.0
        } else {
            0.0
        }
    })
    .unwrap();
    let plain = voxray_cpu::blocks::Blocks::new(&v).unwrap();
    let wide = plain.dilated();
    assert_eq!(plain.count, [5, 5, 5]);
    let at = |b: [usize; 3]| b[0] + 5 * (b[1] + 5 * b[2]);
    for bz in 0..5 {
        for by in 0..5 {
            for bx in 0..5 {
                let i = at([bx, by, bz]);
                let centre = [bx, by, bz] == [2, 2, 2];
                let near = [bx, by, bz].iter().all(|&c| (1..=3).contains(&c));
                assert_eq!(plain.max[i] >= 200.0, centre, "plain {bx},{by},{bz}");
                assert_eq!(wide.max[i] >= 200.0, near, "dilated {bx},{by},{bz}");
                assert_eq!(wide.zero[i], !near, "dilated zero {bx},{by},{bz}");
                // Widened for the spline's rounding, never narrowed.
                assert!(wide.min[i] < plain.min[i] && wide.max[i] > plain.max[i]);
            }
        }
    }
}
