//! Sort-last frames (`voxray_cpu::part`): a volume cut into parts at
//! borders that are multiples of 8 voxels, each part rendered alone from
//! its voxels and apron, the partials merged by a tree in visibility order
//! and finished, against the single render of the whole: within 1/255 per
//! channel in every mode with early termination off (most frames are the
//! same bytes), within the early-termination remainder with it on.

use std::ops::Range;
use voxray_core::tf::{preset, ColorPoint, OpacityPoint, TransferFunction};
use voxray_core::{
    synth, Camera, Image, Interpolation, Mode, Projection, RenderSettings, View, Volume,
    VolumeFacts,
};
use voxray_cpu::part::{apron, low_side_first, render_part, Part, Partial};
use voxray_cpu::render;

/// The chunk borders of an axis of `n` voxels cut every `every` voxels.
fn borders(n: usize, every: usize) -> Vec<usize> {
    let mut b: Vec<usize> = (0..n).step_by(every).collect();
    b.push(n);
    b
}

/// The frame of `whole` made from its parts (chunks of `every` voxels per
/// axis), merged by a k-d tree over the chunk grid.
fn sort_last(
    whole: &Volume,
    every: [usize; 3],
    s: &RenderSettings,
    cam: &Camera,
    w: u32,
    h: u32,
) -> Image {
    let facts = VolumeFacts::of(whole);
    let b: [Vec<usize>; 3] = std::array::from_fn(|a| borders(whole.dims[a], every[a]));
    let margin = apron(s);
    let partial = |c: [usize; 3]| -> Partial {
        let cells: [Range<usize>; 3] = std::array::from_fn(|a| b[a][c[a]]..b[a][c[a] + 1]);
        let (v, origin) = Part::cut(whole, &cells, margin).unwrap();
        let part = Part {
            volume: &v,
            origin,
            cells,
        };
        render_part(&part, &facts, s, cam, w, h).unwrap()
    };
    // Chunk index ranges per axis; split the longest at its middle.
    fn tree(
        r: [Range<usize>; 3],
        b: &[Vec<usize>; 3],
        spacing: [f64; 3],
        cam: &Camera,
        leaf: &dyn Fn([usize; 3]) -> Partial,
    ) -> Partial {
        let a = (0..3).max_by_key(|&a| r[a].len()).unwrap();
        if r[a].len() == 1 {
            return leaf([r[0].start, r[1].start, r[2].start]);
        }
        let mid = r[a].start + r[a].len() / 2;
        let (mut lo, mut hi) = (r.clone(), r.clone());
        lo[a] = r[a].start..mid;
        hi[a] = mid..r[a].end;
        let (lo, hi) = (tree(lo, b, spacing, cam, leaf), tree(hi, b, spacing, cam, leaf));
        if low_side_first(cam, spacing, a, b[a][mid]) {
            Partial::merge(&lo, &hi).unwrap()
        } else {
            Partial::merge(&hi, &lo).unwrap()
        }
    }
    let all = std::array::from_fn(|a| 0..b[a].len() - 1);
    let merged = tree(all, &b, whole.spacing, cam, &partial);
    merged.finish(&s.resolve(whole).unwrap()).unwrap()
}

fn camera(v: &Volume, azimuth: f32, elevation: f32, projection: Projection) -> Camera {
    let view = View {
        azimuth,
        elevation,
        projection,
        ..View::default()
    };
    Camera::orbit(v.box_size(), &view, 1.25).unwrap()
}

/// Largest difference of any channel, and how many pixels the frame hits.
fn compare(a: &Image, b: &Image) -> (f32, usize) {
    let mut worst = 0.0f32;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..4 {
            worst = worst.max((p[c] - q[c]).abs());
        }
    }
    (worst, a.pixels.iter().filter(|p| p[3] > 0.0).count())
}

fn views(v: &Volume) -> Vec<(String, Camera)> {
    let mut out = Vec::new();
    // Around the volume and over it, so each axis is crossed both ways.
    for (az, el) in [(0.0, 0.0), (180.0, 0.0), (90.0, 20.0), (-90.0, -20.0), (35.0, 60.0), (215.0, -55.0)] {
        out.push((format!("perspective {az},{el}"), camera(v, az, el, Projection::Perspective)));
    }
    out.push(("orthographic 30,20".into(), camera(v, 30.0, 20.0, Projection::Orthographic)));
    out.push(("orthographic 200,-30".into(), camera(v, 200.0, -30.0, Projection::Orthographic)));
    out
}

fn settings(mode: Mode) -> RenderSettings {
    RenderSettings {
        mode,
        step: 0.7,
        early_termination: 1.0,
        transfer_function: Some(preset("viridis").unwrap()),
        ..RenderSettings::default()
    }
}

/// Every case of `cases` on `v` cut by `every`, from every view: within
/// `bound` per channel; returns the worst difference seen.
fn check(v: &Volume, every: [usize; 3], cases: &[(&str, RenderSettings)], bound: f32) -> f32 {
    let mut worst_all = 0.0f32;
    for (what, s) in cases {
        for (view, cam) in views(v) {
            let single = render(v, s, &cam, 72, 58).unwrap().image;
            let parts = sort_last(v, every, s, &cam, 72, 58);
            let (worst, hit) = compare(&single, &parts);
            assert!(hit > 100, "{what}, {view}: only {hit} pixels hit");
            assert!(
                worst <= bound,
                "{what}, {view}: a channel differs by {worst} (bound {bound})"
            );
            worst_all = worst_all.max(worst);
        }
    }
    worst_all
}

#[test]
fn every_mode_matches_the_single_render() {
    let v = voxray_core::sample::lobster();
    let iso = RenderSettings {
        iso_value: Some(60.0),
        ..settings(Mode::Iso)
    };
    let cases = [
        ("xray", settings(Mode::Xray)),
        ("mip", settings(Mode::Mip)),
        ("minip", RenderSettings { clip_range: Some((30.0, 255.0)), ..settings(Mode::Minip) }),
        ("composite", settings(Mode::Composite)),
        ("shaded composite", RenderSettings { shade: true, ..settings(Mode::Composite) }),
        ("iso", iso.clone()),
        ("nearest iso", RenderSettings { interpolation: Interpolation::Nearest, ..iso.clone() }),
        ("jittered composite", RenderSettings { jitter: Some(7), ..settings(Mode::Composite) }),
    ];
    // Uneven chunks (not a divisor of the dims, one 8 voxels thin).
    let worst = check(&v, [40, 24, 8], &cases, 1.0 / 255.0);
    eprintln!("worst channel difference, every mode: {worst:e}");
}

#[test]
fn pre_integrated_cubic_and_clipped_frames_match_the_single_render() {
    let v = voxray_core::sample::lobster();
    let clip = RenderSettings {
        clip_planes: vec![[1.0, 0.3, 0.0, 210.0]],
        crop: Some([[40.0, 262.0], [30.0, 300.0], [2.0, 50.0]]),
        ..settings(Mode::Composite)
    };
    let cases = [
        ("pre-integrated shaded", RenderSettings { preintegrated: true, shade: true, ..settings(Mode::Composite) }),
        ("cubic", RenderSettings { interpolation: Interpolation::Cubic, ..settings(Mode::Composite) }),
        ("cubic iso", RenderSettings { interpolation: Interpolation::Cubic, iso_value: Some(60.0), ..settings(Mode::Iso) }),
        ("clipped", clip.clone()),
        ("capped iso", RenderSettings { mode: Mode::Iso, cap: true, iso_value: Some(60.0), ..clip.clone() }),
        ("capped shaded", RenderSettings { shade: true, cap: true, ..clip.clone() }),
        ("coarse steps", RenderSettings { step: 3.5, shade: true, ..settings(Mode::Composite) }),
        ("coarse iso", RenderSettings { step: 3.5, iso_value: Some(60.0), ..settings(Mode::Iso) }),
    ];
    let worst = check(&v, [32, 40, 16], &cases, 1.0 / 255.0);
    eprintln!("worst channel difference, options: {worst:e}");
}

#[test]
fn anisotropic_float_volumes_match_too() {
    // A sphere's distance field (f32) on an anisotropic grid.
    let v = synth::sphere_distance([45, 38, 29], [1.0, 1.3, 2.1], 14.0).unwrap();
    let cases = [
        ("mip", settings(Mode::Mip)),
        ("composite shaded", RenderSettings { shade: true, window: Some((-20.0, 20.0)), ..settings(Mode::Composite) }),
        ("iso", RenderSettings { iso_value: Some(0.0), ..settings(Mode::Iso) }),
        ("xray", settings(Mode::Xray)),
    ];
    check(&v, [16, 24, 8], &cases, 1.0 / 255.0);
}

#[test]
fn early_termination_stays_within_its_remainder() {
    let v = voxray_core::sample::lobster();
    let s = RenderSettings {
        early_termination: 0.99,
        ..settings(Mode::Composite)
    };
    let opaque = RenderSettings {
        transfer_function: Some(TransferFunction {
            name: "opaque".into(),
            colors: vec![
                ColorPoint { x: 0.0, rgb: [1.0, 0.8, 0.6] },
                ColorPoint { x: 1.0, rgb: [1.0, 1.0, 1.0] },
            ],
            opacity: vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(0.2, 0.9), OpacityPoint::new(1.0, 1.0)],
        }),
        ..s.clone()
    };
    // A part stops where its own opacity passes the limit, so it may add at
    // most the remainder (1 − 0.99) of the colour the single render leaves out.
    let worst = check(&v, [24, 32, 8], &[("composite", s), ("opaque", opaque)], 0.01 + 1e-4);
    assert!(0.01 + 1e-4 < 3.0 / 255.0);
    eprintln!("worst channel difference with early termination 0.99: {worst:e}");
}

#[test]
fn a_part_without_its_apron_is_refused_by_name() {
    let v = voxray_core::sample::lobster();
    let s = settings(Mode::Composite);
    let cam = camera(&v, 0.0, 0.0, Projection::Perspective);
    let facts = VolumeFacts::of(&v);
    let cells = [8..40, 0..v.dims[1], 0..v.dims[2]];
    let (part, origin) = Part::cut(&v, &cells, 1).unwrap();
    let e = render_part(&Part { volume: &part, origin, cells: cells.clone() }, &facts, &s, &cam, 32, 32)
        .err()
        .expect("a thin apron is refused");
    assert!(e.to_string().contains("apron"), "{e}");
    let odd = [8..41, 0..v.dims[1], 0..v.dims[2]];
    let (part, origin) = Part::cut(&v, &odd, apron(&s)).unwrap();
    let e = render_part(&Part { volume: &part, origin, cells: odd }, &facts, &s, &cam, 32, 32)
        .err()
        .expect("a border off the blocks is refused");
    assert!(e.to_string().contains("multiples of 8"), "{e}");
    // Partials of different frames do not merge.
    let a = Partial::empty(Mode::Mip, 4, 4);
    let b = Partial::empty(Mode::Mip, 4, 5);
    assert!(Partial::merge(&a, &b).is_err());
}

