//! Several channels in one ray (`voxray_core::channels`): channels of
//! disjoint support give each one's own picture, depth order is kept, and a
//! label volume with one label shown draws that label's mask.

use std::sync::Arc;
use voxray_core::channels::{label_color, Channel, ChannelSettings, Channels, LabelVolume};
use voxray_core::tf::{ColorPoint, OpacityPoint, TransferFunction};
use voxray_core::{Camera, Image, Interpolation, Mode, Projection, RenderSettings, View, Volume, VoxelData};
use voxray_cpu::CpuRenderer;

const N: usize = 40;

/// A volume of N³ voxels whose value is `f(x, y, z)`.
fn field(name: &str, f: impl Fn(f32, f32, f32) -> f32) -> Volume {
    let mut data = Vec::with_capacity(N * N * N);
    for z in 0..N {
        for y in 0..N {
            for x in 0..N {
                data.push(f(x as f32, y as f32, z as f32));
            }
        }
    }
    Volume::new(name, [N; 3], [1.0; 3], VoxelData::F32(data.into())).unwrap()
}

/// A ball of value 100 at `c` with radius `r` (0 outside).
fn ball(name: &str, c: [f32; 3], r: f32) -> Volume {
    field(name, |x, y, z| {
        let d = ((x - c[0]).powi(2) + (y - c[1]).powi(2) + (z - c[2]).powi(2)).sqrt();
        if d < r { 100.0 } else { 0.0 }
    })
}

/// Colours from black (so that MIP's no-sample colour adds nothing) to `rgb`.
fn tf(rgb: [f32; 3], alpha: f32) -> TransferFunction {
    TransferFunction {
        name: "t".into(),
        colors: vec![ColorPoint { x: 0.0, rgb: [0.0; 3] }, ColorPoint { x: 1.0, rgb }],
        opacity: vec![OpacityPoint::new(0.0, alpha), OpacityPoint::new(1.0, alpha)],
    }
}

fn camera(v: &Volume) -> Camera {
    let view = View { azimuth: 0.0, elevation: 0.0, projection: Projection::Orthographic, ..View::default() };
    Camera::orbit(v.box_size(), &view, 1.0).unwrap()
}

fn mixed(a: &Volume, extra: Vec<Channel>) -> CpuRenderer<&Volume> {
    let mut r = CpuRenderer::new(a).unwrap();
    r.set_channels(Arc::new(Channels::new(a, extra).unwrap())).unwrap();
    r
}

fn render(r: &CpuRenderer<&Volume>, s: &RenderSettings, cam: &Camera) -> Image {
    r.render(s, cam, 48, 48).unwrap().image
}

fn assert_close(a: &Image, b: &Image, tol: f32, what: &str) {
    let worst = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..4).map(move |i| (p[i] - q[i]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst <= tol, "{what}: pixels differ by up to {worst}");
}

fn lit(img: &Image) -> usize {
    img.pixels.iter().filter(|p| p[3] > 0.01).count()
}

#[test]
fn channels_of_disjoint_support_give_each_ones_own_picture() {
    // Two balls side by side across the view: composite (shaded or not) and
    // MIP of both channels is each ball's own picture where it lies.
    let a = ball("a", [12.0, 20.0, 20.0], 7.0);
    let b = ball("b", [28.0, 20.0, 20.0], 7.0);
    let cam = camera(&a);
    let both = mixed(&a, vec![Channel::Intensity(b.clone())]);
    let (ta, tb) = (tf([1.0, 0.3, 0.1], 0.3), tf([0.1, 0.4, 1.0], 0.6));
    for (mode, shade) in [(Mode::Composite, false), (Mode::Composite, true), (Mode::Mip, false), (Mode::Minip, false)] {
        let base = RenderSettings {
            mode,
            shade,
            window: Some((50.0, 150.0)),
            early_termination: 1.0,
            ..Default::default()
        };
        let sa = RenderSettings { transfer_function: Some(ta.clone()), ..base.clone() };
        let sb = RenderSettings { transfer_function: Some(tb.clone()), ..base.clone() };
        let s = RenderSettings {
            channels: vec![ChannelSettings { transfer_function: Some(tb.clone()), window: Some((50.0, 150.0)), ..Default::default() }],
            ..sa.clone()
        };
        let img = render(&both, &s, &cam);
        let alone_a = render(&CpuRenderer::new(&a).unwrap(), &sa, &cam);
        let alone_b = render(&CpuRenderer::new(&b).unwrap(), &sb, &cam);
        assert!(lit(&alone_a) > 50 && lit(&alone_b) > 50, "{mode:?}: both balls show");
        // Each pixel is one ball's or neither's: the sum of the two pictures
        // (over a black background; MIP's no-sample colour is black).
        let mut sum = alone_a.clone();
        for (p, q) in sum.pixels.iter_mut().zip(&alone_b.pixels) {
            for i in 0..3 {
                p[i] = (p[i] + q[i]).min(1.0);
            }
            p[3] = p[3].max(q[3]);
        }
        assert_close(&img, &sum, 2e-5, &format!("{mode:?} shade {shade}"));
        // Hiding a channel leaves the other's picture.
        let hidden = RenderSettings {
            channels: vec![ChannelSettings { visible: false, ..s.channels[0].clone() }],
            ..s.clone()
        };
        assert_close(&render(&both, &hidden, &cam), &alone_a, 2e-5, &format!("{mode:?}: channel 1 hidden"));
    }
}

#[test]
fn channels_mix_per_sample_so_the_nearer_one_is_in_front() {
    // Two slabs one behind the other along the view: the mixed picture is
    // the nearer over the farther, C = Ca + Ta·Cb, T = Ta·Tb, whichever
    // channel is nearer; drawing one volume after the other would not know.
    let a = field("near", |_, _, z| if (8.0..16.0).contains(&z) { 100.0 } else { 0.0 });
    let b = field("far", |_, _, z| if (24.0..32.0).contains(&z) { 100.0 } else { 0.0 });
    let cam = camera(&a);
    let both = mixed(&a, vec![Channel::Intensity(b.clone())]);
    let (ta, tb) = (tf([1.0, 0.2, 0.1], 0.2), tf([0.1, 0.3, 1.0], 0.4));
    let base = RenderSettings { window: Some((50.0, 150.0)), early_termination: 1.0, ..Default::default() };
    let s = RenderSettings {
        transfer_function: Some(ta.clone()),
        channels: vec![ChannelSettings { transfer_function: Some(tb.clone()), window: Some((50.0, 150.0)), ..Default::default() }],
        ..base.clone()
    };
    let img = render(&both, &s, &cam);
    let ia = render(&CpuRenderer::new(&a).unwrap(), &RenderSettings { transfer_function: Some(ta), ..base.clone() }, &cam);
    let ib = render(&CpuRenderer::new(&b).unwrap(), &RenderSettings { transfer_function: Some(tb), ..base.clone() }, &cam);
    let (w, h) = (48, 48);
    let mut checked = 0;
    for i in 0..(w * h) as usize {
        let (p, qa, qb) = (img.pixels[i], ia.pixels[i], ib.pixels[i]);
        if qa[3] == 0.0 {
            continue;
        }
        checked += 1;
        // Which slab the eye meets first depends on the camera: take either order.
        let over = |f: [f32; 4], b: [f32; 4]| {
            let tf = 1.0 - f[3];
            [f[0] + tf * b[0], f[1] + tf * b[1], f[2] + tf * b[2], 1.0 - tf * (1.0 - b[3])]
        };
        let (ab, ba) = (over(qa, qb), over(qb, qa));
        let near = |x: [f32; 4]| (0..4).all(|c| (x[c] - p[c]).abs() < 2e-5);
        assert!(near(ab) || near(ba), "pixel {i}: {p:?} is neither {ab:?} nor {ba:?}");
        assert!((ab[0] - ba[0]).abs() > 0.05, "the order shows");
    }
    assert!(checked > 500, "{checked}");
}

#[test]
fn a_label_volume_with_one_label_shown_draws_its_mask() {
    // Three labels in three boxes; 7 alone shown, over an intensity channel
    // that draws nothing, equals rendering the mask of 7 with the nearest
    // voxel through a table of label 7's colour and opacity.
    let label = |x: f32, y: f32, z: f32| {
        if x < 14.0 && y > 10.0 && z > 10.0 {
            3.0
        } else if (16.0..26.0).contains(&x) && y < 30.0 {
            7.0
        } else if x > 28.0 {
            1009.0
        } else {
            0.0
        }
    };
    let seg = field("seg", label);
    let labels = LabelVolume::from_volume(&seg).unwrap();
    assert_eq!(labels.labels, vec![3, 7, 1009]);
    let ct = field("ct", |x, y, z| x + y + z);
    let both = mixed(&ct, vec![Channel::Labels(labels)]);
    let cam = Camera::orbit(ct.box_size(), &View { azimuth: 35.0, elevation: 25.0, ..View::default() }, 1.0).unwrap();
    let color = label_color(7);
    for step in [0.5, 1.0, 2.0] {
        for skip in [true, false] {
            let s = RenderSettings {
                step,
                transfer_function: Some(tf([1.0; 3], 0.0)),
                empty_space_skipping: skip,
                channels: vec![ChannelSettings { hidden_labels: vec![3, 1009], label_opacity: 0.4, ..Default::default() }],
                ..Default::default()
            };
            let img = render(&both, &s, &cam);
            let mask = field("mask", |x, y, z| (label(x, y, z) == 7.0) as u8 as f32);
            let mask_tf = TransferFunction {
                name: "mask".into(),
                colors: vec![ColorPoint { x: 0.0, rgb: color }, ColorPoint { x: 1.0, rgb: color }],
                opacity: vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(1.0, 0.4)],
            };
            let m = RenderSettings {
                step,
                interpolation: Interpolation::Nearest,
                window: Some((0.0, 1.0)),
                transfer_function: Some(mask_tf),
                empty_space_skipping: skip,
                ..Default::default()
            };
            let want = render(&CpuRenderer::new(&mask).unwrap(), &m, &cam);
            assert!(lit(&want) > 200, "the mask shows");
            assert_close(&img, &want, 2e-5, &format!("step {step} skip {skip}"));
        }
    }
    // Blocks of hidden labels and of none are skipped: far fewer samples taken.
    let s = RenderSettings {
        transfer_function: Some(tf([1.0; 3], 0.0)),
        channels: vec![ChannelSettings { hidden_labels: vec![3, 1009], ..Default::default() }],
        ..Default::default()
    };
    let taken = |skip: bool| {
        both.render(&RenderSettings { empty_space_skipping: skip, ..s.clone() }, &cam, 48, 48).unwrap().stats.evaluated
    };
    let (with, without) = (taken(true), taken(false));
    assert!(with * 2 < without, "skipping took {with} samples of {without}");
    // Every label shown draws more.
    let all = RenderSettings { transfer_function: Some(tf([1.0; 3], 0.0)), ..Default::default() };
    let one = RenderSettings { channels: vec![ChannelSettings { hidden_labels: vec![3, 1009], ..Default::default() }], ..all.clone() };
    assert!(lit(&render(&both, &all, &cam)) > lit(&render(&both, &one, &cam)));
}

#[test]
fn skipping_keeps_the_mixed_bytes_and_what_cannot_mix_is_refused() {
    let a = ball("a", [14.0, 20.0, 20.0], 9.0);
    let b = ball("b", [24.0, 18.0, 22.0], 9.0);
    let both = mixed(&a, vec![Channel::Intensity(b)]);
    let cam = Camera::orbit(a.box_size(), &View { azimuth: 40.0, elevation: 30.0, ..View::default() }, 1.0).unwrap();
    for shade in [false, true] {
        let s = RenderSettings { shade, window: Some((50.0, 150.0)), ..Default::default() };
        let on = render(&both, &s, &cam);
        let off = render(&both, &RenderSettings { empty_space_skipping: false, ..s.clone() }, &cam);
        assert_eq!(on.to_rgba8(), off.to_rgba8(), "shade {shade}: skipping changed the mixed picture");
        assert!(lit(&on) > 100, "{}", lit(&on));
    }
    for (s, words) in [
        (RenderSettings { mode: Mode::Iso, ..Default::default() }, &["--mode iso"][..]),
        (RenderSettings { mode: Mode::Xray, ..Default::default() }, &["--mode xray"]),
        (RenderSettings { preintegrated: true, ..Default::default() }, &["--preintegrated"]),
        (RenderSettings { interpolation: Interpolation::Cubic, ..Default::default() }, &["cubic"]),
        (RenderSettings { channels: vec![Default::default(); 2], ..Default::default() }, &["2 channels", "holds 1"]),
    ] {
        let e = both.render(&s, &cam, 8, 8).err().expect("refused").to_string();
        assert!(words.iter().all(|w| e.contains(w)), "{e}");
    }
    // A renderer of one volume refuses settings for more.
    let one = CpuRenderer::new(&a).unwrap();
    let e = one.render(&RenderSettings { channels: vec![Default::default()], ..Default::default() }, &cam, 8, 8).err().unwrap();
    assert!(e.to_string().contains("one volume"), "{e}");
}
