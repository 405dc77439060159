//! The viewer driven through egui_kittest, with its real wgpu rendering
//! (lavapipe in CI): menus, keys, sliders, the transfer-function editor, the
//! trackball, and snapshots of the main window.
//!
//! Needs a GPU adapter. Without one the tests print why and pass, unless
//! VOXRAY_REQUIRE_GPU=1 (set by .ci/run) makes that a failure.

use egui::{Event, Key, Modifiers, PointerButton, Pos2, Rect};
use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use std::sync::OnceLock;
use voxray_core::{Interpolation, Mode, RenderSettings, View};
use voxray_testkit::images::mean_abs_u8 as mean_difference;
use voxray_testkit::TempDir;
use voxray_viewer::{Options, RendererKind, ViewerApp, MODES};

fn gpu_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| voxray_testkit::skip::gpu(voxray_gpu::GpuContext::new).is_some())
}

const SIZE: [f32; 2] = [900.0, 600.0];

fn harness_with(options: Options) -> Option<Harness<'static, ViewerApp>> {
    if !gpu_available() {
        return None;
    }
    let mut h = Harness::builder()
        .with_size(SIZE)
        // 60 frames per second, as a person sees it (a fast release needs real speeds).
        .with_step_dt(1.0 / 60.0)
        .wgpu_setup(voxray_viewer::wgpu_setup())
        .build_eframe(move |cc| ViewerApp::new(cc, options));
    settle(&mut h);
    Some(h)
}

fn harness() -> Option<Harness<'static, ViewerApp>> {
    harness_with(Options {
        settings: RenderSettings {
            transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
            window: Some((40.0, 255.0)),
            ..Default::default()
        },
        view: View {
            azimuth: 30.0,
            elevation: 30.0,
            zoom: 1.3,
            ..View::default()
        },
        window_size: SIZE,
        ..Options::default()
    })
}

/// Steps the clock past the settling time so the full-quality frame is drawn.
fn settle(h: &mut Harness<'static, ViewerApp>) {
    h.run_steps(30);
}

fn view_rect(h: &Harness<'static, ViewerApp>) -> Rect {
    h.get_by_label("Volume view").rect()
}

/// The view's pixels as RGB bytes.
fn view_pixels(h: &mut Harness<'static, ViewerApp>) -> Vec<u8> {
    let rect = view_rect(h);
    let img = h.render().expect("the harness renders with wgpu");
    let ppp = img.width() as f32 / SIZE[0];
    let (x0, y0) = ((rect.left() * ppp) as u32, (rect.top() * ppp) as u32);
    let (x1, y1) = ((rect.right() * ppp) as u32, (rect.bottom() * ppp) as u32);
    let mut out = Vec::new();
    for y in y0..y1.min(img.height()) {
        for x in x0..x1.min(img.width()) {
            out.extend_from_slice(&img.get_pixel(x, y).0[..3]);
        }
    }
    out
}

fn click_menu(h: &mut Harness<'static, ViewerApp>, menu: &str, item: &str) {
    h.get_by_label(menu).click();
    h.run_steps(2);
    h.get_by_label(item).click();
    h.run_steps(2);
    settle(h);
}

fn pointer(h: &Harness<'static, ViewerApp>, pos: Pos2) {
    h.event(Event::PointerMoved(pos));
}

fn press(h: &Harness<'static, ViewerApp>, pos: Pos2, button: PointerButton, pressed: bool) {
    h.event(Event::PointerButton {
        pos,
        button,
        pressed,
        modifiers: Modifiers::default(),
    });
}

/// A drag from `a` to `b` in `steps` frames with `button`.
fn drag(
    h: &mut Harness<'static, ViewerApp>,
    a: Pos2,
    b: Pos2,
    button: PointerButton,
    steps: usize,
) {
    pointer(h, a);
    h.step();
    press(h, a, button, true);
    h.step();
    for i in 1..=steps {
        let p = a + (b - a) * (i as f32 / steps as f32);
        pointer(h, p);
        h.step();
    }
    press(h, b, button, false);
    h.step();
}

#[test]
fn volume_rendering_menu_switches_mode_and_pixels() {
    let Some(mut h) = harness() else { return };
    let mut last = view_pixels(&mut h);
    assert!(last.iter().any(|&v| v > 60), "the lobster is drawn");
    for (mode, label) in MODES {
        if mode == Mode::Composite {
            continue; // the start mode; visited last
        }
        click_menu(&mut h, "Volume rendering", label);
        assert_eq!(h.state().settings().mode, mode, "{label}");
        let now = view_pixels(&mut h);
        let d = mean_difference(&last, &now);
        assert!(d > 0.5, "{label}: the picture changed by only {d}");
        last = now;
    }
    click_menu(&mut h, "Volume rendering", "Compositing");
    assert_eq!(h.state().settings().mode, Mode::Composite);
}

#[test]
fn interpolation_and_renderer_menus() {
    let Some(mut h) = harness() else { return };
    let linear = view_pixels(&mut h);
    click_menu(&mut h, "Interpolation", "Nearest Neighbor");
    assert_eq!(h.state().settings().interpolation, Interpolation::Nearest);
    let nearest = view_pixels(&mut h);
    assert!(
        mean_difference(&linear, &nearest) > 0.05,
        "nearest looks different"
    );
    click_menu(&mut h, "Interpolation", "Cubic B-spline");
    assert_eq!(h.state().settings().interpolation, Interpolation::Cubic);
    assert_eq!(h.state().state_json()["interpolation"], serde_json::json!("cubic"));
    let cubic = view_pixels(&mut h);
    assert!(
        mean_difference(&linear, &cubic) > 0.05,
        "cubic looks different"
    );
    click_menu(&mut h, "Interpolation", "Linear");
    assert_eq!(h.state().settings().interpolation, Interpolation::Linear);
    let gpu = view_pixels(&mut h);
    assert_eq!(gpu, linear, "back to linear: the same picture");
    // The CPU renders in the background; the same picture when it is done.
    click_menu(&mut h, "Renderer", "CPU");
    assert_eq!(h.state().renderer(), RendererKind::Cpu);
    let frames = h.state().frames();
    for _ in 0..600 {
        h.step();
        if h.state().frames() > frames + 1 && !h.state().is_loading() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    settle(&mut h);
    for _ in 0..600 {
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let cpu = view_pixels(&mut h);
        if mean_difference(&cpu, &gpu) < 1.0 {
            break;
        }
    }
    let cpu = view_pixels(&mut h);
    let d = mean_difference(&cpu, &gpu);
    assert!(d < 1.0, "CPU and GPU frames differ by {d} on average");
}

#[test]
fn keys_switch_modes_and_reset_the_view() {
    let Some(mut h) = harness() else { return };
    let keys = [Key::Num0, Key::Num1, Key::Num2, Key::Num3, Key::Num4];
    for (i, k) in keys.iter().enumerate() {
        h.key_press(*k);
        h.run_steps(2);
        assert_eq!(h.state().settings().mode, MODES[i].0, "key {i}");
    }
    let start = h.state().camera();
    let r = view_rect(&h);
    drag(
        &mut h,
        r.center(),
        r.center() + egui::vec2(60.0, 0.0),
        PointerButton::Primary,
        6,
    );
    assert_ne!(h.state().camera(), start);
    h.key_press(Key::R);
    h.run_steps(2);
    assert_eq!(h.state().camera(), start, "R resets the view");
}

#[test]
fn sliders_change_the_settings() {
    let Some(mut h) = harness() else { return };
    let step = h.state().settings().step;
    h.get_by_role_and_label(egui::Role::Slider, "Ray step size")
        .set_value_accesskit(2.0);
    h.run_steps(2);
    let s = h.state().settings().step;
    assert!((s - 2.0).abs() < 1e-6 && s != step, "step {s}");
    let w0 = h.state().window();
    h.get_by_role_and_label(egui::Role::Slider, "Min")
        .set_value_accesskit(500.0);
    h.run_steps(2);
    let w1 = h.state().window();
    assert!(
        (w1.0 - 127.5).abs() < 1e-3,
        "Min 500 of 1000 over 0..255: {w1:?}"
    );
    h.get_by_role_and_label(egui::Role::Slider, "Max")
        .set_value_accesskit(800.0);
    h.run_steps(2);
    let w2 = h.state().window();
    assert!((w2.1 - 204.0).abs() < 1e-3 && w2 != w0, "{w2:?}");
    assert_eq!(h.state().settings().window, Some(w2));
}

#[test]
fn transfer_function_editor_adds_moves_and_deletes_points() {
    let Some(mut h) = harness() else { return };
    h.get_by_label("Transfer function…").click();
    h.run_steps(3);
    let curve = h.get_by_label("Opacity curve").rect();
    let n0 = h.state().transfer_function().opacity.len();
    // Click an empty spot: a new point there.
    let spot = curve.left_top() + egui::vec2(curve.width() * 0.9, curve.height() * 0.8);
    pointer(&h, spot);
    h.step();
    press(&h, spot, PointerButton::Primary, true);
    h.step();
    press(&h, spot, PointerButton::Primary, false);
    h.run_steps(2);
    let tf = h.state().transfer_function().clone();
    assert_eq!(tf.opacity.len(), n0 + 1, "a click adds a point");
    let added = tf
        .opacity
        .iter()
        .position(|p| (p.x - 0.9).abs() < 0.01)
        .expect("the new point at x = 0.9");
    assert!(
        (tf.opacity[added].alpha - 0.2).abs() < 0.02,
        "{:?}",
        tf.opacity[added]
    );
    // Drag it up.
    let up = spot - egui::vec2(0.0, curve.height() * 0.5);
    drag(&mut h, spot, up, PointerButton::Primary, 5);
    h.run_steps(2);
    let tf = h.state().transfer_function().clone();
    let moved = tf
        .opacity
        .iter()
        .find(|p| (p.x - 0.9).abs() < 0.01)
        .expect("still at 0.9");
    assert!(
        (moved.alpha - 0.7).abs() < 0.03,
        "dragged to 0.7: {moved:?}"
    );
    assert_eq!(tf.opacity.len(), n0 + 1);
    // Right-click deletes it.
    pointer(&h, up);
    h.step();
    press(&h, up, PointerButton::Secondary, true);
    h.step();
    press(&h, up, PointerButton::Secondary, false);
    h.run_steps(2);
    let tf = h.state().transfer_function().clone();
    assert_eq!(tf.opacity.len(), n0, "right-click deletes");
    assert!(tf.opacity.iter().all(|p| (p.x - 0.9).abs() > 0.01));
    // A click on the colour bar adds a colour point.
    let bar = h.get_by_label("Colour bar").rect();
    let c0 = h.state().transfer_function().colors.len();
    let at = bar.left_center() + egui::vec2(bar.width() * 0.95, 0.0);
    pointer(&h, at);
    h.step();
    press(&h, at, PointerButton::Primary, true);
    h.step();
    press(&h, at, PointerButton::Primary, false);
    h.run_steps(2);
    assert_eq!(h.state().transfer_function().colors.len(), c0 + 1);
    // The edits reach the renderer's settings.
    assert_eq!(
        h.state().settings().transfer_function.as_ref(),
        Some(h.state().transfer_function())
    );
}

#[test]
fn trackball_rotates_zooms_and_spins() {
    let Some(mut h) = harness() else { return };
    let r = view_rect(&h);
    let c0 = h.state().camera();
    // A slow drag: the view turns, and stops with the pointer.
    pointer(&h, r.center());
    h.step();
    press(&h, r.center(), PointerButton::Primary, true);
    h.step();
    for i in 1..=10 {
        pointer(&h, r.center() + egui::vec2(8.0 * i as f32, 0.0));
        h.step();
    }
    // Hold still before releasing: no spin.
    h.run_steps(12);
    press(
        &h,
        r.center() + egui::vec2(80.0, 0.0),
        PointerButton::Primary,
        false,
    );
    h.run_steps(3);
    let c1 = h.state().camera();
    assert_ne!(c1.forward, c0.forward, "a drag turns the camera");
    assert!(!h.state().spinning(), "a still release does not spin");
    // Dragging right turns the volume about the vertical axis: the eye moves left.
    assert!(c1.eye.sub_dot(c0.eye, c0.right) < 0.0);
    // Right drag up zooms in.
    let hh = h.state().camera().half_height;
    drag(
        &mut h,
        r.center(),
        r.center() - egui::vec2(0.0, 60.0),
        PointerButton::Secondary,
        6,
    );
    assert!(
        h.state().camera().half_height < hh,
        "right drag up zooms in"
    );
    // A fast release spins on.
    drag(
        &mut h,
        r.center(),
        r.center() + egui::vec2(150.0, 0.0),
        PointerButton::Primary,
        3,
    );
    assert!(h.state().spinning(), "a fast release spins");
    let a = h.state().camera();
    h.run_steps(5);
    assert_ne!(h.state().camera(), a, "the spin goes on by itself");
    // Space stops it; a click too.
    h.key_press(Key::Space);
    h.run_steps(2);
    assert!(!h.state().spinning());
    h.key_press(Key::Space);
    h.run_steps(2);
    assert!(h.state().spinning());
    let p = r.center();
    pointer(&h, p);
    press(&h, p, PointerButton::Primary, true);
    h.step();
    press(&h, p, PointerButton::Primary, false);
    h.run_steps(2);
    assert!(!h.state().spinning(), "a click stops the spin");
}

/// (a − b) · axis, for the direction tests.
trait SubDot {
    fn sub_dot(self, b: voxray_core::Vec3, axis: voxray_core::Vec3) -> f32;
}
impl SubDot for voxray_core::Vec3 {
    fn sub_dot(self, b: voxray_core::Vec3, axis: voxray_core::Vec3) -> f32 {
        (self - b).dot(axis)
    }
}

#[test]
fn a_file_that_cannot_be_read_shows_its_error_and_keeps_the_volume() {
    let Some(mut h) = harness() else { return };
    let dir = TempDir::new("viewer-broken");
    let bad = dir.write(
        "broken.nrrd",
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 1000 1000 1000\nencoding: raw\n\n1234",
    );
    let ctx = h.ctx.clone();
    h.state_mut().open(&bad, &ctx);
    for _ in 0..200 {
        h.step();
        if !h.state().is_loading() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let err = h.state().error().expect("an error is shown").to_string();
    assert!(err.contains("broken.nrrd"), "{err}");
    assert_eq!(h.state().volume().name, "lobster");
    h.run_steps(2);
    h.get_by_label_contains("broken.nrrd");
}

#[test]
fn main_window_snapshots() {
    let Some(mut h) = harness() else { return };
    let options = SnapshotOptions::new().threshold(2.0).max_failed_pixels(400);
    // The frame time changes from run to run.
    let timing = h.get_by_label_contains("ms per frame").rect();
    h.mask(timing);
    h.snapshot_options("main_window_composite", &options);
    h.get_by_label("Transfer function…").click();
    h.run_steps(3);
    h.key_press(Key::Num4);
    settle(&mut h);
    let timing = h.get_by_label_contains("ms per frame").rect();
    h.mask(timing);
    h.snapshot_options("main_window_iso_with_editor", &options);
}

#[test]
fn middle_drag_and_shift_drag_pan_and_the_wheel_zooms() {
    let Some(mut h) = harness() else { return };
    let r = view_rect(&h);
    let c0 = h.state().camera();
    drag(
        &mut h,
        r.center(),
        r.center() + egui::vec2(50.0, 0.0),
        PointerButton::Middle,
        5,
    );
    let c1 = h.state().camera();
    assert_eq!(c1.forward, c0.forward, "panning does not turn");
    assert!(
        c1.eye.sub_dot(c0.eye, c0.right) < -1.0,
        "dragging right moves the eye left"
    );
    // Shift + left drag pans too.
    h.event(Event::ModifiersChanged(Modifiers::SHIFT));
    drag(
        &mut h,
        r.center(),
        r.center() + egui::vec2(0.0, 40.0),
        PointerButton::Primary,
        5,
    );
    h.event(Event::ModifiersChanged(Modifiers::default()));
    h.step();
    let c2 = h.state().camera();
    assert_eq!(c2.forward, c1.forward, "shift-drag pans, it does not turn");
    assert!(
        c2.eye.sub_dot(c1.eye, c1.up) > 1.0,
        "dragging down moves the eye up"
    );
    // The wheel zooms.
    let hh = c2.half_height;
    pointer(&h, r.center());
    h.step();
    h.event(Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(0.0, 120.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: Modifiers::default(),
    });
    h.run_steps(20);
    assert!(h.state().camera().half_height < hh, "the wheel zooms in");
}

#[test]
fn an_opened_file_replaces_the_volume_and_resets_the_sliders() {
    let Some(mut h) = harness() else { return };
    let dir = TempDir::new("viewer-open");
    let path = dir.path("sphere.nrrd");
    let v = voxray_core::synth::sphere_distance([40, 30, 20], [1.0, 1.0, 2.0], 12.0).unwrap();
    voxray_core::formats::nrrd::write(&path, &v, true).unwrap();
    let before = view_pixels(&mut h);
    let ctx = h.ctx.clone();
    h.state_mut().open(&path, &ctx);
    for _ in 0..500 {
        h.step();
        if !h.state().is_loading() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert_eq!(h.state().volume().dims, [40, 30, 20]);
    // The sliders start over on the new volume's range.
    let (lo, hi) = (v.value_range().0 as f32, v.value_range().1 as f32);
    click_menu(&mut h, "Volume rendering", "MIP");
    assert_eq!(h.state().window(), (lo, hi));
    assert_eq!(
        h.state().renderer(),
        RendererKind::Gpu,
        "uploaded to the GPU"
    );
    let after = view_pixels(&mut h);
    assert!(
        mean_difference(&before, &after) > 1.0,
        "the new volume is drawn"
    );
}

/// A bricked view (`voxray view --bricked`): the first full-quality frames
/// come while bricks are still pending (drawn from a coarser level, never a
/// hole), the status line says how many, and the view converges to level
/// 0's picture, the dense view's within the texture unit's rounding.
#[test]
fn a_bricked_view_refines_to_the_dense_picture() {
    let volume = std::sync::Arc::new(voxray_core::synth::marschner_lobb(64).unwrap());
    let settings = RenderSettings {
        transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
        window: Some((40.0, 255.0)),
        ..Default::default()
    };
    let bricked = Options {
        source: voxray_viewer::Source::Bricked(voxray_viewer::Bricked {
            source: std::sync::Arc::new(voxray_core::bricks::VolumeSource::new(volume.clone(), 8)),
            edge: 8,
            budget: 1 << 30,
            choice: voxray_core::bricks::LevelChoice::Fixed(0),
        }),
        settings: settings.clone(),
        window_size: SIZE,
        ..Options::default()
    };
    if !gpu_available() {
        return;
    }
    let mut h = Harness::builder()
        .with_size(SIZE)
        .with_step_dt(1.0 / 60.0)
        // One frame at the start, so that the refinement is seen from its first.
        .with_max_steps(1)
        .wgpu_setup(voxray_viewer::wgpu_setup())
        .build_eframe(move |cc| ViewerApp::new(cc, bricked));
    // Frame by frame from the start: bricks pending, then none.
    let (mut saw_pending, mut said_pending) = (false, false);
    for _ in 0..120 {
        h.step();
        let (levels, pending) = h.state().bricks().expect("a bricked view");
        assert_eq!(levels, vec![0]);
        if pending > 0 {
            saw_pending = true;
            // The status line says how many (as of the frame it painted).
            said_pending |= h.query_by_label_contains("bricks pending").is_some();
        } else if saw_pending && !h.state().state_json()["moving"].as_bool().unwrap() {
            break;
        }
    }
    assert!(saw_pending, "no frame had bricks pending");
    assert!(
        said_pending,
        "the status line never said bricks were pending"
    );
    settle(&mut h);
    assert_eq!(
        h.state().bricks().unwrap().1,
        0,
        "the view did not converge"
    );
    assert!(h.query_by_label_contains("64×64×64 · bricked").is_some());
    let camera = h.state().camera();
    let got = view_pixels(&mut h);
    // The same volume dense, at the same camera.
    let Some(mut d) = harness_with(Options {
        source: voxray_viewer::Source::Volume((*volume).clone()),
        settings,
        window_size: SIZE,
        ..Options::default()
    }) else {
        return;
    };
    settle(&mut d);
    assert_eq!(d.state().camera(), camera);
    let want = view_pixels(&mut d);
    let diff = mean_difference(&got, &want);
    assert!(
        diff < 0.5,
        "the converged bricked view differs from the dense one by {diff}"
    );
    // A turn uploads nothing more (every brick of level 0 is up).
    let c = view_rect(&h).center();
    drag(
        &mut h,
        c,
        c + egui::vec2(60.0, 10.0),
        PointerButton::Primary,
        4,
    );
    settle(&mut h);
    assert_eq!(h.state().bricks().unwrap().1, 0);
    assert_ne!(h.state().camera(), camera);
}

fn handle_at(h: &Harness<'static, ViewerApp>, name: &str) -> Pos2 {
    let handles = h.state().cut_handles();
    handles
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no handle {name} in {handles:?}"))
        .1
}

#[test]
fn clip_plane_and_crop_box_cut_the_view_and_their_handles_drag() {
    let Some(mut h) = harness() else { return };
    let whole = view_pixels(&mut h);
    assert!(h.state().cut_handles().is_empty(), "no handles while nothing is cut");
    h.get_by_label("Clip plane").click();
    h.run_steps(2);
    settle(&mut h);
    let s = h.state().settings();
    assert_eq!(s.clip_planes.len(), 1, "the plane reaches the settings");
    let cut = view_pixels(&mut h);
    let d = mean_difference(&whole, &cut);
    assert!(d > 0.5, "the plane halves the lobster: the picture changed by {d}");
    // The plane's handle drags it along its normal; the view does not turn.
    let cam = h.state().camera();
    let plane = handle_at(&h, "clip plane");
    let d0 = h.state().settings().clip_planes[0][3];
    drag(&mut h, plane, plane + egui::vec2(40.0, 0.0), PointerButton::Primary, 6);
    settle(&mut h);
    let d1 = h.state().settings().clip_planes[0][3];
    assert!((d1 - d0).abs() > 1.0, "the plane moved: {d0} → {d1}");
    assert_eq!(h.state().camera(), cam, "a handle drag leaves the view");
    let moved = view_pixels(&mut h);
    assert!(mean_difference(&cut, &moved) > 0.1, "the cut moved on screen");
    // The knob turns its normal.
    let n0 = h.state().model().cut().normal;
    let knob = handle_at(&h, "clip plane normal");
    drag(&mut h, knob, knob + egui::vec2(0.0, 80.0), PointerButton::Primary, 8);
    settle(&mut h);
    let n1 = h.state().model().cut().normal;
    assert!(n0.dot(n1) < 0.99 && (n1.length() - 1.0).abs() < 1e-4, "{n0:?} → {n1:?}");
    // The crop box: a face handle dragged toward the other side crops it.
    h.get_by_label("Clip plane").click();
    h.run_steps(2);
    h.get_by_label("Crop box").click();
    h.run_steps(2);
    settle(&mut h);
    let full = h.state().settings().crop.expect("the crop box reaches the settings");
    assert!(h.state().settings().clip_planes.is_empty());
    let (hi, lo) = (handle_at(&h, "crop x max"), handle_at(&h, "crop x min"));
    let before = view_pixels(&mut h);
    drag(&mut h, hi, hi + (lo - hi) * 0.4, PointerButton::Primary, 8);
    settle(&mut h);
    let cropped = h.state().settings().crop.unwrap();
    assert!(
        cropped[0][1] < full[0][1] - 10.0 && cropped[0][0] == full[0][0],
        "x max moved in: {:?} → {:?}",
        full[0],
        cropped[0]
    );
    assert_eq!(h.state().camera(), cam);
    let after = view_pixels(&mut h);
    assert!(mean_difference(&before, &after) > 0.3, "the crop shows");
}

#[test]
fn cap_checkbox_shows_with_a_cut_and_lights_it() {
    // Iso: the plane cuts the lobster through its shell; capped, the rays
    // that enter the shell through the plane stop at the cut face.
    let Some(mut h) = harness_with(Options {
        settings: RenderSettings { mode: Mode::Iso, ..Default::default() },
        view: View { azimuth: 60.0, elevation: 20.0, ..View::default() },
        window_size: SIZE,
        ..Options::default()
    }) else {
        return;
    };
    assert!(h.query_by_label("Cap the cut").is_none(), "no cap without a cut");
    h.get_by_label("Clip plane").click();
    h.run_steps(2);
    settle(&mut h);
    let open = view_pixels(&mut h);
    h.get_by_label("Cap the cut").click();
    h.run_steps(2);
    settle(&mut h);
    assert!(h.state().settings().cap, "the checkbox reaches the settings");
    assert_eq!(h.state().state_json()["cap"], serde_json::json!(true));
    let capped = view_pixels(&mut h);
    let d = mean_difference(&open, &capped);
    assert!(d > 0.02, "the cap changed the picture by {d}");
    h.get_by_label("Cap the cut").click();
    h.run_steps(2);
    settle(&mut h);
    assert!(mean_difference(&open, &view_pixels(&mut h)) < 0.05, "off again: the open cut");
}

#[test]
fn channels_panel_shows_and_hides_a_label_volume_label_by_label() {
    // The lobster with a label volume of its value bands: the Channels panel
    // lists each label; hiding one, then the whole channel, reaches the
    // settings and the picture.
    use voxray_core::channels::{Channel, Channels, LabelVolume};
    let lobster = voxray_core::sample::lobster();
    let voxray_core::VoxelData::U8(d) = &lobster.data else { panic!("the lobster is 8-bit") };
    let bands: Vec<f32> = d.iter().map(|&x| if x > 150 { 9.0 } else if x > 60 { 4.0 } else { 0.0 }).collect();
    let seg = voxray_core::Volume::new("bands", lobster.dims, lobster.spacing, voxray_core::VoxelData::F32(bands.into())).unwrap();
    let channels = Channels::new(&lobster, vec![Channel::Labels(LabelVolume::from_volume(&seg).unwrap())]).unwrap();
    let Some(mut h) = harness_with(Options {
        source: voxray_viewer::Source::Volume(lobster.clone()),
        channels: Some(std::sync::Arc::new(channels)),
        settings: RenderSettings {
            transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
            window: Some((40.0, 255.0)),
            ..Default::default()
        },
        view: View { azimuth: 30.0, elevation: 30.0, zoom: 1.3, ..View::default() },
        window_size: SIZE,
        ..Options::default()
    }) else {
        return;
    };
    assert_eq!(h.state().settings().channels.len(), 1, "one channel beyond the lobster");
    let all = view_pixels(&mut h);
    h.get_by_label("Label 4").click();
    h.run_steps(2);
    settle(&mut h);
    assert_eq!(h.state().settings().channels[0].hidden_labels, vec![4], "the checkbox hides label 4");
    let one = view_pixels(&mut h);
    let d = mean_difference(&all, &one);
    assert!(d > 0.3, "hiding label 4 changed the picture by {d}");
    h.get_by_label("bands").click();
    h.run_steps(2);
    settle(&mut h);
    assert!(!h.state().settings().channels[0].visible, "the channel's checkbox hides it");
    let none = view_pixels(&mut h);
    assert!(mean_difference(&one, &none) > 0.1, "hiding the label volume changed the picture");
    // Shown again, every mode draws: the labels mix in composite, the first
    // channel shows alone elsewhere (no error).
    h.get_by_label("bands").click();
    h.run_steps(2);
    for (mode, label) in MODES {
        click_menu(&mut h, "Volume rendering", label);
        settle(&mut h);
        assert_eq!(h.state().settings().mode, mode);
        assert!(h.state().error().is_none(), "{label}: {:?}", h.state().error());
        assert!(view_pixels(&mut h).iter().any(|&v| v > 40), "{label}: drawn");
    }
}

#[test]
fn file_menu_exports_a_turntable_with_progress() {
    let Some(mut h) = harness() else { return };
    let dir = TempDir::new("viewer-turntable");
    let out = dir.path("spin.gif");
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Export turntable…").click();
    h.run_steps(3);
    // The chooser's name field: replace the suggested name with a path in the test's folder.
    let field = h.get_by_role(egui::Role::TextInput);
    field.focus();
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::A);
    h.get_by_role(egui::Role::TextInput).type_text(out.to_str().unwrap());
    h.run_steps(2);
    h.get_by_label("Save").click();
    h.run_steps(2);
    let mut saw_progress = false;
    for _ in 0..2000 {
        h.step();
        match h.state().turntable_progress() {
            Some((done, total)) => {
                assert_eq!(total, 72);
                saw_progress |= done > 0 && done < total;
            }
            None => break,
        }
    }
    assert!(h.state().turntable_progress().is_none(), "the export finished");
    assert!(saw_progress, "the status line had a progress to show");
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&out).expect("the GIF was written"))
        .unwrap();
    let mut frames = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert_eq!(frames, 72);
}

#[test]
fn hovering_picks_the_surface_and_a_click_pins_a_marker() {
    let Some(mut h) = harness() else { return };
    h.key_press(Key::Num4);
    h.run_steps(2);
    settle(&mut h);
    let r = view_rect(&h);
    // Over the background nothing is picked.
    pointer(&h, r.left_top() + egui::vec2(4.0, 4.0));
    h.run_steps(2);
    assert!(h.state().hover_pick().is_none());
    let mut at = None;
    'scan: for fy in [0.5, 0.45, 0.55, 0.4, 0.6] {
        for fx in [0.5, 0.45, 0.55, 0.4, 0.6] {
            let p = r.left_top() + egui::vec2(r.width() * fx, r.height() * fy);
            pointer(&h, p);
            h.run_steps(2);
            if h.state().hover_pick().is_some() {
                at = Some(p);
                break 'scan;
            }
        }
    }
    let at = at.expect("the pointer over the lobster picks something");
    let pick = *h.state().hover_pick().unwrap();
    let iso = h.state().settings().iso_value.unwrap();
    assert!((pick.value - iso).abs() < 1.0, "the surface lies at the isovalue {iso}: {pick:?}");
    let dims = h.state().volume().dims;
    assert!((0..3).all(|a| pick.voxel[a] < dims[a]), "{pick:?}");
    let shown = &h.state().state_json()["pick"];
    assert_eq!(shown["voxel"][0].as_u64(), Some(pick.voxel[0] as u64), "{shown}");
    // A click (no drag) pins a marker there; the view does not turn.
    let cam = h.state().camera();
    press(&h, at, PointerButton::Primary, true);
    h.step();
    press(&h, at, PointerButton::Primary, false);
    h.run_steps(2);
    assert_eq!(h.state().markers().len(), 1);
    assert!((h.state().markers()[0].position - pick.position).length() < 1e-3);
    assert_eq!(h.state().camera(), cam);
    h.get_by_label("Clear markers").click();
    h.run_steps(2);
    assert!(h.state().markers().is_empty());
}

#[test]
fn pre_integration_checkbox_reaches_the_settings_and_the_picture() {
    // At step 3 the ct-bone table's thin edge shows as rings without it.
    let Some(mut h) = harness_with(Options {
        settings: RenderSettings {
            transfer_function: Some(voxray_core::TransferFunction::resolve("ct-bone").unwrap()),
            window: Some((40.0, 255.0)),
            step: 3.0,
            ..Default::default()
        },
        view: View { azimuth: 30.0, elevation: 30.0, zoom: 1.3, ..View::default() },
        window_size: SIZE,
        ..Options::default()
    }) else {
        return;
    };
    assert!(!h.state().settings().preintegrated);
    let sampled = view_pixels(&mut h);
    h.get_by_label("Pre-integrated").click();
    h.run_steps(2);
    settle(&mut h);
    assert!(h.state().settings().preintegrated, "the checkbox reaches the settings");
    assert_eq!(h.state().state_json()["preintegrated"], serde_json::json!(true));
    let pre = view_pixels(&mut h);
    let d = mean_difference(&sampled, &pre);
    assert!(d > 0.2, "pre-integration changed the picture by {d}");
    h.get_by_label("Pre-integrated").click();
    h.run_steps(2);
    settle(&mut h);
    assert!(mean_difference(&sampled, &view_pixels(&mut h)) < 0.05, "off again: the sampled picture");
}
