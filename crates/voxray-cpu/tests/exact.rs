//! Scenes whose picture is known exactly, each at several step sizes.

use voxray_core::tf::{ColorPoint, OpacityPoint, TransferFunction};
use voxray_core::{
    synth, Camera, Image, Interpolation, Mode, Phong, Projection, RenderSettings, Vec3, View,
    Volume,
};
use voxray_cpu::render;
use voxray_testkit::images::{hits, hits_at_least};

mod common;

const STEPS: [f32; 7] = [0.1, 0.25, 0.5, 0.7, 1.0, 2.0, 5.0];

fn ortho(volume: &Volume, azimuth: f32, elevation: f32) -> Camera {
    let view = View {
        azimuth,
        elevation,
        projection: Projection::Orthographic,
        ..View::default()
    };
    Camera::orbit(volume.box_size(), &view, 1.0).unwrap()
}

/// How many pixels' rays meet the volume's box: in xray, mip and minip
/// exactly the pixels with alpha above 0.
fn rays_meeting_the_box(volume: &Volume, cam: &Camera, w: u32, h: u32) -> usize {
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let (o, d) = cam.ray(x, y, w, h);
            voxray_core::math::ray_box(o, d, Vec3::ZERO, volume.box_size()).is_some()
        })
        .count()
}

/// The hit pixels of an xray, mip or minip image: exactly the pixels whose
/// ray meets the box, and at least `at_least` of them.
fn box_hits(
    img: &Image,
    volume: &Volume,
    cam: &Camera,
    at_least: usize,
    what: &str,
) -> Vec<(u32, u32, [f32; 4])> {
    let h = hits_at_least(img, at_least, what);
    let expected = rays_meeting_the_box(volume, cam, img.width, img.height);
    assert_eq!(
        h.len(),
        expected,
        "{what}: hit pixels against rays meeting the box"
    );
    h
}

/// A transfer function of one colour and one opacity everywhere.
fn flat_tf(rgb: [f32; 3], alpha: f32) -> TransferFunction {
    TransferFunction {
        name: "flat".into(),
        colors: vec![ColorPoint { x: 0.0, rgb }, ColorPoint { x: 1.0, rgb }],
        opacity: vec![OpacityPoint::new(0.0, alpha), OpacityPoint::new(1.0, alpha)],
    }
}

#[test]
fn xray_of_a_constant_box_is_its_length() {
    // Box 10 × 20 × 30 (spacing 1), value 2: along z every ray crosses 30
    // voxel units, so the line integral is 60; along x it is 20.
    let v = synth::constant([11, 21, 31], [1.0; 3], 2.0).unwrap();
    for step in STEPS {
        for (az, integral) in [(0.0, 60.0), (90.0, 20.0)] {
            let s = RenderSettings {
                mode: Mode::Xray,
                step,
                window: Some((0.0, 100.0)),
                ..Default::default()
            };
            let cam = ortho(&v, az, 0.0);
            let img = render(&v, &s, &cam, 48, 48).unwrap().image;
            // The view is 37.4 units high (the bounding sphere's diameter):
            // the 10 × 20 face (az 0) covers about 12 × 25 pixels, the
            // 30 × 20 face (az 90) about 38 × 25.
            let at_least = if az == 0.0 { 280 } else { 900 };
            for (x, y, p) in box_hits(&img, &v, &cam, at_least, &format!("step {step} az {az}")) {
                assert!(
                    (p[0] - integral / 100.0).abs() < 2e-5,
                    "step {step} az {az} pixel {x},{y}: {}",
                    p[0] * 100.0
                );
            }
        }
    }
}

#[test]
fn xray_of_a_clipped_constant_box_is_its_clipped_length() {
    // Box 10 × 20 × 30, value 2, seen along z: the plane x + z < 20 keeps
    // z < 20 − x of each ray, so its line integral is 2·clamp(20 − x, 0, 30);
    // the crop box x 2..8 (voxel indices, spacing 1) leaves only rays with
    // 2 ≤ x ≤ 8; a second plane z > 3 shortens them by 3 more.
    let v = synth::constant([11, 21, 31], [1.0; 3], 2.0).unwrap();
    let cam = ortho(&v, 0.0, 0.0);
    let (w, h) = (48, 48);
    for step in STEPS {
        let mut s = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 100.0)),
            clip_planes: vec![[1.0, 0.0, 1.0, 20.0]],
            ..Default::default()
        };
        let check = |s: &RenderSettings, expect: &dyn Fn(Vec3) -> Option<f32>, what: &str| {
            let img = render(&v, s, &cam, w, h).unwrap().image;
            let mut hit = 0;
            for y in 0..h {
                for x in 0..w {
                    let (o, _) = cam.ray(x, y, w, h);
                    let p = img.pixels[(y * w + x) as usize];
                    // Rays inside the box's footprint (not on its rim, where either answer is right).
                    let inside = o.x > 1e-3 && o.x < 10.0 - 1e-3 && o.y > 1e-3 && o.y < 20.0 - 1e-3;
                    match expect(o) {
                        Some(len) if inside => {
                            hit += 1;
                            assert!(
                                (p[0] - 2.0 * len / 100.0).abs() < 2e-5 && p[3] > 0.0,
                                "{what} step {step} pixel {x},{y} (x = {}): {} against {}",
                                o.x,
                                p[0] * 100.0,
                                2.0 * len
                            );
                        }
                        None if inside => assert_eq!(p[3], 0.0, "{what} step {step} pixel {x},{y}: not clipped away"),
                        _ => {}
                    }
                }
            }
            assert!(hit > 100, "{what}: {hit} pixels checked");
        };
        let plane = |o: Vec3| {
            let len = (20.0 - o.x).clamp(0.0, 30.0);
            (len > 1e-3).then_some(len)
        };
        check(&s, &plane, "plane");
        s.crop = Some([[2.0, 8.0], [0.0, 20.0], [0.0, 30.0]]);
        let cropped = |o: Vec3| if (2.0..=8.0).contains(&o.x) { plane(o) } else { None };
        check(&s, &cropped, "plane and crop");
        s.clip_planes.push([0.0, 0.0, -1.0, -3.0]);
        let two = |o: Vec3| cropped(o).map(|l| l - 3.0);
        check(&s, &two, "two planes and crop");
    }
}

#[test]
fn the_cap_lights_the_cut_face_with_its_normal() {
    // A constant box (value 1) seen straight on, cut by a plane tilted 40°
    // from the view and, on its own, by a crop face square to it. Iso at 0.5:
    // every ray starts inside, and without the cap finds no crossing (the
    // background); with it, a ray entering through the cut shows the iso
    // colour lit at the cut's angle, c·(ambient + diffuse·cos) + specular·cosⁿ,
    // and one entering through the volume's own face still shows nothing.
    // Shaded composite with an opaque transfer function shows its first
    // sample alone: the gradient vanishes (lit flat, c·(ambient + diffuse))
    // unless the cap lights it at the cut's angle.
    let v = synth::constant([21, 21, 21], [1.0; 3], 1.0).unwrap();
    let cam = ortho(&v, 0.0, 0.0);
    let (w, h) = (40, 40);
    let d = cam.forward;
    let centre = v.box_size() * 0.5;
    let phong = Phong { ambient: 0.2, diffuse: 0.6, specular: 0.3, shininess: 8.0 };
    let tilt = 40f32.to_radians();
    // n = −d turned by 40° about y: n·d = −cos 40°, so rays enter through it.
    let side = Vec3::new(0.0, 1.0, 0.0).cross(d).normalize();
    let n = (-d * tilt.cos() + side * tilt.sin()).normalize();
    let plane = [n.x, n.y, n.z, n.dot(centre)];
    let iso_color = [0.9, 0.6, 0.3];
    let lit = |c: [f32; 3], cos: f32| c.map(|c| (c * (phong.ambient + phong.diffuse * cos) + phong.specular * cos.powi(8)).clamp(0.0, 1.0));
    // The crop face the eye looks at, 6 voxels in from the volume's face.
    let axis = (0..3).max_by(|&a, &b| d.get(a).abs().total_cmp(&d.get(b).abs())).unwrap();
    let mut crop = [[0.0, 20.0]; 3];
    crop[axis] = if d.get(axis) < 0.0 { [0.0, 14.0] } else { [6.0, 20.0] };
    for (what, planes, crop, cos) in [
        ("plane", vec![plane], None, tilt.cos()),
        ("crop face", vec![], Some(crop), 1.0),
    ] {
        for step in [0.25, 0.5, 1.0, 2.0] {
            let iso = RenderSettings {
                mode: Mode::Iso,
                step,
                iso_value: Some(0.5),
                iso_color: Some(iso_color),
                phong,
                clip_planes: planes.clone(),
                crop,
                ..Default::default()
            };
            let composite = RenderSettings {
                mode: Mode::Composite,
                shade: true,
                window: Some((0.0, 2.0)),
                transfer_function: Some(flat_tf(iso_color, 1.0)),
                ..iso.clone()
            };
            // Where the gradient vanishes: fully lit, no highlight (`Phong::shade`).
            let flat = iso_color.map(|c| c * (phong.ambient + phong.diffuse));
            for (s, uncapped) in [(&iso, None), (&composite, Some(flat))] {
                let off = render(&v, s, &cam, w, h).unwrap().image;
                let on = render(&v, &RenderSettings { cap: true, ..s.clone() }, &cam, w, h).unwrap().image;
                let clip = s.resolve(&v).unwrap().clip;
                let mut capped = 0;
                for y in 0..h {
                    for x in 0..w {
                        let (o, dir) = cam.ray(x, y, w, h);
                        let (a, b) = (off.pixels[(y * w + x) as usize], on.pixels[(y * w + x) as usize]);
                        let Some((_, _, cut)) = clip.ray_cut(o, dir) else {
                            assert_eq!((a[3], b[3]), (0.0, 0.0), "{what} {:?}: a ray that misses drew", s.mode);
                            continue;
                        };
                        // The pixel's colour as 8 bits: both sides rounded alike.
                        let rgb = |p: [f32; 4]| [p[0], p[1], p[2]];
                        match (cut, uncapped) {
                            (Some(_), _) => {
                                capped += 1;
                                let want = lit(iso_color, cos);
                                for c in 0..3 {
                                    assert!((b[c] - want[c]).abs() < 1e-5, "{what} {:?} step {step} pixel {x},{y}: {:?} against {want:?}", s.mode, rgb(b));
                                }
                            }
                            (None, _) => assert_eq!(a, b, "{what} {:?}: the cap changed a ray that enters through the volume's face", s.mode),
                        }
                        match uncapped {
                            None => assert_eq!(a[3], 0.0, "{what} iso step {step} pixel {x},{y}: found a crossing in a constant box"),
                            Some(want) => {
                                for c in 0..3 {
                                    assert!((a[c] - want[c]).abs() < 1e-5, "{what} composite step {step} pixel {x},{y}: {:?} against {want:?}", rgb(a));
                                }
                            }
                        }
                    }
                }
                assert!(capped > 200, "{what} {:?}: {capped} rays entered through the cut", s.mode);
            }
        }
    }
}

#[test]
fn clipping_keeps_skipping_exact_and_cuts_every_mode() {
    // A sphere cut in half by x < c and cropped in z: skipping on or off gives
    // the same bytes in every mode, and nothing is drawn where everything is cut.
    let v = synth::sphere_distance([40, 40, 40], [1.0; 3], 15.0).unwrap();
    let size = v.box_size();
    let cam = Camera::orbit(size, &View { azimuth: 35.0, elevation: 20.0, ..View::default() }, 1.0).unwrap();
    for mode in Mode::ALL {
        for shade in [false, true] {
            if shade && mode != Mode::Composite {
                continue;
            }
            let base = RenderSettings {
                mode,
                shade,
                window: if mode == Mode::Xray { Some((-200.0, 200.0)) } else { None },
                iso_value: (mode == Mode::Iso).then_some(0.0),
                clip_planes: vec![[1.0, 0.0, 0.0, 0.5 * size.x]],
                crop: Some([[0.0, 39.0], [0.0, 39.0], [5.0, 30.0]]),
                ..Default::default()
            };
            let on = render(&v, &base, &cam, 64, 64).unwrap().image;
            let off = render(
                &v,
                &RenderSettings { empty_space_skipping: false, ..base.clone() },
                &cam,
                64,
                64,
            )
            .unwrap()
            .image;
            assert_eq!(on.to_rgba8(), off.to_rgba8(), "{mode:?} shade {shade}: skipping changed the clipped image");
            let whole = render(
                &v,
                &RenderSettings { clip_planes: Vec::new(), crop: None, ..base.clone() },
                &cam,
                64,
                64,
            )
            .unwrap()
            .image;
            assert_ne!(on.to_rgba8(), whole.to_rgba8(), "{mode:?}: clipping changed nothing");
            let gone = RenderSettings { clip_planes: vec![[1.0, 0.0, 0.0, -1.0]], ..base.clone() };
            let img = render(&v, &gone, &cam, 64, 64).unwrap().image;
            assert!(img.pixels.iter().all(|p| p[3] == 0.0), "{mode:?}: a plane cutting all away left pixels");
        }
    }
}

#[test]
fn xray_step_is_in_units_of_the_smallest_spacing() {
    // Spacing 1,1,3: the box is 30 long in z, i.e. 30 unit steps of 1.
    let v = synth::constant([11, 11, 11], [1.0, 1.0, 3.0], 2.0).unwrap();
    for step in [0.3, 1.0, 4.0] {
        let s = RenderSettings {
            mode: Mode::Xray,
            step,
            window: Some((0.0, 100.0)),
            ..Default::default()
        };
        let cam = ortho(&v, 0.0, 0.0);
        let img = render(&v, &s, &cam, 32, 32).unwrap().image;
        // The 10 × 10 face in a view 33.2 high: about 9.6 pixels a side.
        for (_, _, p) in box_hits(&img, &v, &cam, 64, &format!("step {step}")) {
            assert!((p[0] - 0.6).abs() < 2e-5, "step {step}: {}", p[0] * 100.0);
        }
    }
}

#[test]
fn xray_default_window_is_zero_to_the_image_maximum() {
    let v = synth::constant([11, 21, 31], [1.0; 3], 2.0).unwrap();
    let s = RenderSettings {
        mode: Mode::Xray,
        ..Default::default()
    };
    let cam = ortho(&v, 0.0, 0.0);
    let img = render(&v, &s, &cam, 32, 32).unwrap().image;
    let h = box_hits(&img, &v, &cam, 120, "xray, default window");
    assert!(h
        .iter()
        .all(|(_, _, p)| (p[0] - 1.0).abs() < 1e-6 && p[3] == 1.0));
}

/// Value x (the voxel's x index) everywhere, plus 50 on the plateau 10 ≤ z ≤ 20.
fn plateau() -> Volume {
    Volume::from_f32("plateau", [21, 9, 31], [1.0; 3], |i, _, k| {
        i as f32 + if (10..=20).contains(&k) { 50.0 } else { 0.0 }
    })
    .unwrap()
}

#[test]
fn mip_and_minip_of_a_known_field() {
    let v = plateau();
    let cam = ortho(&v, 0.0, 0.0);
    for step in [0.1, 0.5, 1.0, 2.0, 4.0] {
        for (mode, offset) in [(Mode::Mip, 50.0), (Mode::Minip, 0.0)] {
            let s = RenderSettings {
                mode,
                step,
                window: Some((0.0, 100.0)),
                // Every sample takes part (MinIP's default leaves out those
                // below the volume's threshold).
                clip_range: Some((-1e9, 1e9)),
                ..Default::default()
            };
            let img = render(&v, &s, &cam, 40, 40).unwrap().image;
            // The 20 × 8 face in a view 36.9 high: about 21.7 × 8.7 pixels.
            for (x, y, p) in box_hits(&img, &v, &cam, 130, &format!("{mode:?} step {step}")) {
                // The ray's x in index space is the expected base value.
                let (o, _) = cam.ray(x, y, 40, 40);
                let expected = (o.x + offset) / 100.0;
                assert!(
                    (p[0] - expected).abs() < 1e-4,
                    "{mode:?} step {step} at {x},{y}: {} vs {expected}",
                    p[0]
                );
            }
        }
    }
}

#[test]
fn clip_range_limits_the_samples_that_take_part() {
    let v = plateau();
    let cam = ortho(&v, 0.0, 0.0);
    // Without the plateau's values (above 30), no ray reaches x + 50.
    let s = RenderSettings {
        mode: Mode::Mip,
        step: 0.5,
        window: Some((0.0, 100.0)),
        clip_range: Some((0.0, 30.0)),
        ..Default::default()
    };
    let img = render(&v, &s, &cam, 40, 40).unwrap().image;
    for (x, y, p) in box_hits(&img, &v, &cam, 130, "mip clipped to 0..30") {
        let (o, _) = cam.ray(x, y, 40, 40);
        assert!(
            p[0] <= 0.3 + 1e-6 && p[0] >= o.x / 100.0 - 1e-4,
            "{x},{y}: {}",
            p[0]
        );
    }
    // MinIP clipped from below ignores the base ramp and finds the plateau.
    let s = RenderSettings {
        mode: Mode::Minip,
        clip_range: Some((50.0, 100.0)),
        ..s
    };
    let img = render(&v, &s, &cam, 40, 40).unwrap().image;
    for (x, y, p) in box_hits(&img, &v, &cam, 130, "minip clipped to 50..100") {
        let (o, _) = cam.ray(x, y, 40, 40);
        assert!(
            p[0] >= 0.5 - 1e-6 && p[0] <= (o.x + 50.0) / 100.0 + 1e-4,
            "{x},{y}: {}",
            p[0]
        );
    }
}

fn slab_settings(step: f32, correction: bool) -> RenderSettings {
    RenderSettings {
        mode: Mode::Composite,
        step,
        window: Some((0.0, 1.0)),
        transfer_function: Some(flat_tf([1.0, 1.0, 1.0], 0.1)),
        opacity_correction: correction,
        early_termination: 1.0,
        ..Default::default()
    }
}

/// Opacity of the centre pixel of a constant slab 30 voxels thick, seen along z.
fn slab_opacity(s: &RenderSettings) -> f32 {
    let v = synth::constant([11, 11, 31], [1.0; 3], 0.5).unwrap();
    render(&v, s, &ortho(&v, 0.0, 0.0), 16, 16)
        .unwrap()
        .image
        .get(8, 8)[3]
}

#[test]
fn slab_opacity_does_not_depend_on_the_step_with_opacity_correction() {
    let expected = 1.0 - 0.9f32.powf(30.0);
    for step in [0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.3, 2.0] {
        let a = slab_opacity(&slab_settings(step, true));
        assert!(
            (a - expected).abs() < 0.01,
            "step {step}: {a} vs {expected}"
        );
        // The segment scheme makes it exact, not just close.
        assert!(
            (a - expected).abs() < 1e-4,
            "step {step}: {a} vs {expected}"
        );
    }
}

#[test]
fn slab_opacity_changes_with_the_step_without_correction() {
    let fine = slab_opacity(&slab_settings(0.1, false));
    let coarse = slab_opacity(&slab_settings(2.0, false));
    // 300 samples of 0.1 against 15.
    assert!((fine - (1.0 - 0.9f32.powi(300))).abs() < 1e-4);
    assert!((coarse - (1.0 - 0.9f32.powi(15))).abs() < 1e-4);
    assert!(fine - coarse > 0.1, "{fine} vs {coarse}");
}

#[test]
fn alpha_exponent_and_early_termination() {
    let mut s = slab_settings(0.5, true);
    s.alpha_exponent = 2.0;
    let a = slab_opacity(&s);
    assert!((a - (1.0 - 0.99f32.powf(30.0))).abs() < 1e-4, "{a}");
    let mut s = slab_settings(0.5, true);
    s.early_termination = 0.5;
    let a = slab_opacity(&s);
    let per_sample = 1.0 - 0.9f32.powf(0.5);
    assert!((0.5..0.5 + per_sample).contains(&a), "{a}");
}

#[test]
fn composite_colour_over_background() {
    // A slab of opacity A in colour c over background b shows A·c + (1 − A)·b.
    let v = synth::constant([11, 11, 31], [1.0; 3], 0.5).unwrap();
    let mut s = slab_settings(0.5, true);
    s.transfer_function = Some(flat_tf([1.0, 0.0, 0.0], 0.05));
    s.background = [0.0, 0.0, 1.0];
    let p = render(&v, &s, &ortho(&v, 0.0, 0.0), 16, 16)
        .unwrap()
        .image
        .get(8, 8);
    let a = 1.0 - 0.95f32.powf(30.0);
    assert!(
        (p[0] - a).abs() < 1e-4 && p[1].abs() < 1e-6 && (p[2] - (1.0 - a)).abs() < 1e-4,
        "{p:?}"
    );
}

#[test]
fn composite_window_makes_values_outside_it_transparent() {
    let mut s = slab_settings(0.5, true);
    assert!(
        slab_opacity(&s) > 0.9,
        "inside the window the slab is nearly opaque"
    );
    s.window = Some((0.6, 1.0));
    assert_eq!(slab_opacity(&s), 0.0);
}

fn iso_settings(step: f32) -> RenderSettings {
    RenderSettings {
        mode: Mode::Iso,
        step,
        iso_value: Some(0.0),
        iso_color: Some([1.0; 3]),
        phong: Phong {
            ambient: 0.0,
            diffuse: 1.0,
            specular: 0.0,
            shininess: 1.0,
        },
        ..Default::default()
    }
}

/// Checks an isosurface image of a sphere of `radius` about the box centre:
/// the silhouette, and Lambert shading |n·l| = √(1 − (d/r)²) under a headlight.
fn check_sphere(v: &Volume, cam: &Camera, size: u32, radius: f32, what: &str) {
    let s_centre = v.box_size() * 0.5;
    for step in [0.25, 0.5, 1.0, 2.0] {
        let img = render(v, &iso_settings(step), cam, size, size)
            .unwrap()
            .image;
        let mut inside = 0;
        for y in 0..size {
            for x in 0..size {
                let (o, d) = cam.ray(x, y, size, size);
                let to_c = s_centre - o;
                let dist = (to_c - d * to_c.dot(d)).length();
                let p = img.get(x, y);
                if dist < radius - 0.5 {
                    assert_eq!(
                        p[3], 1.0,
                        "{what} step {step}: ({x},{y}) at {dist} from the centre is on the sphere"
                    );
                    let lambert = (1.0 - (dist / radius).powi(2)).sqrt();
                    let tol = if dist < radius - 2.0 { 0.03 } else { 0.15 };
                    assert!(
                        (p[0] - lambert).abs() < tol,
                        "{what} step {step}: ({x},{y}) shade {} vs {lambert}",
                        p[0]
                    );
                    inside += 1;
                } else if dist > radius + 0.5 {
                    assert_eq!(
                        p[3], 0.0,
                        "{what} step {step}: ({x},{y}) at {dist} is off the sphere"
                    );
                }
            }
        }
        assert!(inside > 100);
    }
}

#[test]
fn isosurface_of_a_sphere_has_the_right_silhouette_and_shading() {
    let v = synth::sphere_distance([41, 41, 41], [1.0; 3], 15.0).unwrap();
    check_sphere(&v, &ortho(&v, 0.0, 0.0), 64, 15.0, "ortho");
    check_sphere(&v, &ortho(&v, 35.0, 20.0), 64, 15.0, "ortho oblique");
    let persp = Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 20.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    check_sphere(&v, &persp, 64, 15.0, "perspective");
}

#[test]
fn anisotropic_sphere_renders_round() {
    // 41 × 41 × 15 voxels of spacing 1, 1, 3: a box 40 × 40 × 42 holding a round sphere.
    let v = synth::sphere_distance([41, 41, 15], [1.0, 1.0, 3.0], 15.0).unwrap();
    for az in [0.0, 90.0] {
        check_sphere(&v, &ortho(&v, az, 0.0), 64, 15.0, "anisotropic");
        let img = render(&v, &iso_settings(0.5), &ortho(&v, az, 0.0), 64, 64)
            .unwrap()
            .image;
        // A disc of radius 15 in a view 70.4 high: about 580 pixels.
        let h = hits_at_least(&img, 500, &format!("anisotropic az {az}"));
        let xs: Vec<u32> = h.iter().map(|p| p.0).collect();
        let ys: Vec<u32> = h.iter().map(|p| p.1).collect();
        let width = xs.iter().max().unwrap() - xs.iter().min().unwrap();
        let height = ys.iter().max().unwrap() - ys.iter().min().unwrap();
        assert!(
            width.abs_diff(height) <= 1,
            "az {az}: {width} wide, {height} high"
        );
    }
}

#[test]
fn nearest_and_linear_differ_as_they_should() {
    // Two voxels along x: 0 and 1. Linear sampling gives a ramp across the
    // image; nearest gives two flat halves.
    let v = Volume::from_f32("tiny", [2, 2, 2], [1.0; 3], |i, _, _| i as f32).unwrap();
    let cam = ortho(&v, 0.0, 0.0);
    for step in [0.3, 1.0, 2.5] {
        let row = |interp| {
            let s = RenderSettings {
                mode: Mode::Mip,
                interpolation: interp,
                step,
                window: Some((0.0, 1.0)),
                ..Default::default()
            };
            let img = render(&v, &s, &cam, 64, 64).unwrap().image;
            hits(&img)
                .filter(|p| p.1 == 32)
                .map(|(x, y, p)| (cam.ray(x, y, 64, 64).0.x, p[0]))
                .collect::<Vec<_>>()
        };
        let linear = row(Interpolation::Linear);
        let nearest = row(Interpolation::Nearest);
        // The box is 1 × 1 in a view 1.73 high: 37 pixels of the row.
        assert!(linear.len() > 30, "{} linear hits", linear.len());
        assert_eq!(nearest.len(), linear.len(), "nearest hits");
        for &(x, v) in &linear {
            assert!((v - x).abs() < 1e-5, "linear at {x}: {v}");
        }
        for &(x, v) in &nearest {
            assert_eq!(v, if x >= 0.5 { 1.0 } else { 0.0 }, "nearest at {x}");
        }
        let distinct = |r: &[(f32, f32)]| {
            let mut v: Vec<u32> = r.iter().map(|p| p.1.to_bits()).collect();
            v.sort();
            v.dedup();
            v.len()
        };
        assert_eq!(distinct(&nearest), 2);
        assert!(distinct(&linear) > 20);
    }
}

#[test]
fn rays_that_miss_show_the_background() {
    let v = synth::constant([5, 5, 5], [1.0; 3], 1.0).unwrap();
    let view = View {
        zoom: 0.25,
        ..View::default()
    };
    let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
    for mode in Mode::ALL {
        let s = RenderSettings {
            mode,
            background: [0.2, 0.3, 0.4],
            ..Default::default()
        };
        let img = render(&v, &s, &cam, 32, 32).unwrap().image;
        assert_eq!(img.get(0, 0), [0.2, 0.3, 0.4, 0.0], "{mode:?}");
        // ... and rays that meet it do not (a constant has no isosurface).
        if mode != Mode::Iso {
            assert!(img.get(16, 16)[3] > 0.0, "{mode:?}: the box is hit");
        }
    }
}

#[test]
fn settings_errors_are_reported_not_panicked() {
    let v = synth::constant([5, 5, 5], [1.0; 3], 1.0).unwrap();
    let cam = ortho(&v, 0.0, 0.0);
    for s in [
        RenderSettings {
            step: 0.0,
            ..Default::default()
        },
        RenderSettings {
            step: f32::NAN,
            ..Default::default()
        },
        RenderSettings {
            window: Some((2.0, 1.0)),
            ..Default::default()
        },
        RenderSettings {
            alpha_exponent: 0.0,
            ..Default::default()
        },
        RenderSettings {
            early_termination: 0.0,
            ..Default::default()
        },
    ] {
        assert!(render(&v, &s, &cam, 8, 8).is_err(), "{s:?}");
    }
    let flat = synth::constant([5, 5, 1], [1.0; 3], 1.0).unwrap();
    let e = render(&flat, &RenderSettings::default(), &cam, 8, 8)
        .err()
        .unwrap();
    assert!(e.to_string().contains("at least 2"), "{e}");
    assert!(render(&v, &RenderSettings::default(), &cam, 0, 8).is_err());
}

#[test]
fn orbit_camera_shows_x_right_and_y_up() {
    // A bright voxel column at high x, low y must appear at the right, bottom.
    let v = Volume::from_f32("corner", [9, 9, 9], [1.0; 3], |i, j, _| {
        if i >= 6 && j <= 2 {
            1.0
        } else {
            0.0
        }
    })
    .unwrap();
    let s = RenderSettings {
        mode: Mode::Mip,
        window: Some((0.0, 1.0)),
        ..Default::default()
    };
    let img = render(&v, &s, &ortho(&v, 0.0, 0.0), 32, 32).unwrap().image;
    let bright: Vec<(u32, u32)> = hits(&img)
        .filter(|p| p.2[0] > 0.5)
        .map(|p| (p.0, p.1))
        .collect();
    assert!(!bright.is_empty());
    assert!(bright.iter().all(|&(x, y)| x > 16 && y > 16), "{bright:?}");
}

#[test]
fn same_image_whatever_the_thread_count_and_with_the_same_seed() {
    let v = voxray_core::sample::lobster();
    let cam = Camera::orbit(
        v.box_size(),
        &View {
            azimuth: 30.0,
            elevation: 20.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap();
    let s = RenderSettings {
        window: Some((40.0, 255.0)),
        jitter: Some(7),
        shade: true,
        ..Default::default()
    };
    let at = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render(&v, &s, &cam, 96, 96).unwrap().image)
    };
    let one = at(1);
    // The lobster's shell and claws cover 771 of the 9216 pixels.
    hits_at_least(&one, 700, "the lobster");
    assert_eq!(one, at(3));
    assert_eq!(one, at(2));
    let other = render(
        &v,
        &RenderSettings {
            jitter: Some(8),
            ..s.clone()
        },
        &cam,
        96,
        96,
    )
    .unwrap()
    .image;
    assert_ne!(one, other, "another seed gives another jitter");
    let plain = render(
        &v,
        &RenderSettings {
            jitter: None,
            ..s.clone()
        },
        &cam,
        96,
        96,
    )
    .unwrap()
    .image;
    let mean: f32 = one
        .pixels
        .iter()
        .zip(&plain.pixels)
        .map(|(a, b)| (a[0] - b[0]).abs())
        .sum::<f32>()
        / one.pixels.len() as f32;
    assert!(
        mean > 0.0 && mean < 0.02,
        "jitter moves samples within a step: mean diff {mean}"
    );
}

#[test]
fn empty_space_skipping_does_not_change_the_image() {
    let lobster = voxray_core::sample::lobster();
    let ml = synth::marschner_lobb(48).unwrap();
    let sphere = synth::sphere_distance([30, 30, 30], [1.0, 1.0, 1.5], 10.0).unwrap();
    for (v, window, iso) in [
        (&lobster, (40.0, 255.0), 60.0),
        (&ml, (128.0, 255.0), 128.0),
        (&sphere, (0.0, 15.0), 2.0),
    ] {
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
            for mode in Mode::ALL {
                for interpolation in [Interpolation::Linear, Interpolation::Nearest] {
                    let s = RenderSettings {
                        mode,
                        interpolation,
                        window: Some(window),
                        iso_value: Some(iso),
                        clip_range: if mode == Mode::Mip {
                            Some((0.0, window.1 * 0.8))
                        } else {
                            None
                        },
                        step: 0.7,
                        ..Default::default()
                    };
                    let what = format!("{} {mode:?} {interpolation:?} az {az}", v.name);
                    common::skipping_is_exact(v, &s, &cam, 48, 100, &what);
                }
            }
        }
    }
}

#[test]
fn mip_and_minip_walk_from_the_end_that_holds_the_extremum() {
    // Values grow with y, the orbit's up axis: a ray from above or below
    // meets the largest values at one end. Starting there, the blocks after
    // the first are skipped, whichever way the ray points; the same image.
    let v = synth::ramp([40, 64, 40], 1, 4.0, 0.0).unwrap();
    for (az, el) in [(0.0, 89.0), (0.0, -89.0), (30.0, 45.0)] {
        let cam = ortho(&v, az, el);
        for mode in [Mode::Mip, Mode::Minip] {
            let s = RenderSettings {
                mode,
                step: 0.5,
                ..Default::default()
            };
            let on = render(&v, &s, &cam, 32, 32).unwrap();
            let off = render(
                &v,
                &RenderSettings {
                    empty_space_skipping: false,
                    ..s.clone()
                },
                &cam,
                32,
                32,
            )
            .unwrap();
            // From the poles the 39 × 39 face, in a view 83.7 high: about 15 × 15 pixels.
            box_hits(&off.image, &v, &cam, 200, &format!("{mode:?} el {el}"));
            assert_eq!(on.image, off.image, "{mode:?} el {el}");
            assert!(
                on.stats.evaluated * 3 < off.stats.evaluated,
                "{mode:?} el {el}: {} of {} samples taken",
                on.stats.evaluated,
                off.stats.evaluated
            );
        }
    }
}

/// The composite walk by block radii (`RayContext::march_radius`) passes
/// over transparent samples only: with skipping, the bytes of the walk
/// without, on volumes whose sparse windows give radii from 1 up, from views
/// along the axes (rays parallel to block faces, steps landing on faces) and
/// oblique ones, perspective and orthographic, shaded and pre-integrated, at
/// steps below and past a block's edge, trilinear and nearest.
#[test]
fn composite_skipping_by_block_radius_gives_the_bytes_of_no_skipping() {
    let volumes = [
        voxray_core::sample::lobster(),
        synth::marschner_lobb(40).unwrap(),
        synth::block_cubes([97, 81, 73], [1.0, 1.0, 1.25], 16).unwrap(),
        // Sparse: transparent radii of 3 and more, where the walk jumps.
        synth::block_cubes([161, 153, 145], [1.0, 1.0, 1.0], 256).unwrap(),
        synth::sphere_distance([80, 72, 64], [1.0, 1.0, 1.25], 26.0).unwrap(),
    ];
    let tf = TransferFunction::resolve("viridis").unwrap();
    // The widest transparent radius met: the walk jumps from 3 (`JUMP_RADIUS`).
    let mut widest = 0;
    for v in &volumes {
        let (lo, hi) = (v.value_range().0 as f32, v.value_range().1 as f32);
        let window = (lo + 0.6 * (hi - lo), hi);
        // The radii this window gives: some transparent, some opaque, wider than one block.
        let blocks = voxray_core::blocks::Blocks::new(v).unwrap();
        let mask = blocks.transparent_mask(&tf.bake(), window);
        let radii = voxray_core::blocks::verdict_radii(blocks.count, &mask, voxray_core::blocks::RADIUS_CAP);
        let wide = |verdict: bool| mask.iter().zip(&radii).any(|(&t, &r)| t == verdict && r > 1);
        widest = mask.iter().zip(&radii).filter(|(&t, _)| t).fold(widest, |w, (_, &r)| w.max(r));
        // (The Marschner–Lobb field's ripples leave narrow stretches only.)
        assert!(
            v.name.starts_with("marschner") || (wide(true) && wide(false)),
            "{}: the scene should have wide transparent and opaque stretches",
            v.name
        );
        for (az, el, projection, step) in [
            (0.0, 0.0, Projection::Orthographic, 0.5),
            (90.0, 0.0, Projection::Perspective, 1.0),
            (0.0, 90.0, Projection::Orthographic, 2.0),
            (33.0, 21.0, Projection::Perspective, 0.37),
            (-128.0, -47.0, Projection::Orthographic, 11.0),
            // Travelling + along each axis, so that the boxes' upper faces bind.
            (180.0, 0.0, Projection::Orthographic, 0.5),
            (-90.0, 0.0, Projection::Perspective, 1.0),
            (0.0, -90.0, Projection::Orthographic, 2.0),
            (147.0, -21.0, Projection::Perspective, 0.37),
        ] {
            let view = View {
                azimuth: az,
                elevation: el,
                projection,
                ..View::default()
            };
            let cam = Camera::orbit(v.box_size(), &view, 1.0).unwrap();
            for (shade, preintegrated, interpolation) in [
                (false, false, Interpolation::Linear),
                (true, false, Interpolation::Linear),
                (false, true, Interpolation::Linear),
                (false, false, Interpolation::Nearest),
            ] {
                let s = RenderSettings {
                    mode: Mode::Composite,
                    window: Some(window),
                    transfer_function: Some(tf.clone()),
                    shade,
                    preintegrated,
                    interpolation,
                    step,
                    ..Default::default()
                };
                let what = format!(
                    "{} az {az} el {el} {projection:?} step {step} shade {shade} preint {preintegrated} {interpolation:?}",
                    v.name
                );
                common::skipping_is_exact(v, &s, &cam, 56, 5, &what);
            }
        }
    }
    assert!(widest >= 3, "no transparent radius of 3 or more: the jumps went untested");
}
