//! A MIP ray skips the blocks whose values all show as the bottom of the
//! window (a transfer function black up to some value, or grey below the
//! window): the picture is the same bytes as without skipping, and far fewer
//! samples are taken where most of the volume is dark.

use voxray_core::{Camera, Mode, RenderSettings, TransferFunction, View, Volume};
use voxray_cpu::CpuRenderer;

fn camera(v: &Volume) -> Camera {
    Camera::for_volume(
        v,
        &View {
            azimuth: 35.0,
            elevation: 25.0,
            ..View::default()
        },
        1.0,
    )
    .unwrap()
}

fn tf(dark_until: f32) -> TransferFunction {
    TransferFunction::from_data_points(
        "dark-then-ramp",
        (0.0, 255.0),
        &[
            (0.0, [0.0, 0.0, 0.0]),
            (dark_until, [0.0, 0.0, 0.0]),
            (255.0, [1.0, 0.8, 0.6]),
        ],
        &[(0.0, 1.0), (255.0, 1.0)],
    )
}

#[test]
fn blocks_that_show_as_the_bottom_of_the_window_are_skipped_exactly() {
    let v = voxray_core::synth::marschner_lobb(40).unwrap();
    let r = CpuRenderer::new(&v).unwrap();
    let cam = camera(&v);
    let render = |s: &RenderSettings| r.render(s, &cam, 48, 48).unwrap();
    let bits = |p: &[[f32; 4]]| {
        p.iter()
            .flat_map(|c| c.map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    let mut taken = Vec::new();
    for (what, s) in [
        (
            "a transfer function black up to 200",
            RenderSettings {
                transfer_function: Some(tf(200.0)),
                window: Some((0.0, 255.0)),
                ..RenderSettings::new(Mode::Mip)
            },
        ),
        (
            "grey under a window from 190",
            RenderSettings {
                window: Some((190.0, 255.0)),
                ..RenderSettings::new(Mode::Mip)
            },
        ),
        (
            "black up to 200 with a clip range",
            RenderSettings {
                transfer_function: Some(tf(200.0)),
                window: Some((0.0, 255.0)),
                clip_range: Some((10.0, 230.0)),
                ..RenderSettings::new(Mode::Mip)
            },
        ),
        (
            "no dark stretch (the colour starts at once)",
            RenderSettings {
                transfer_function: Some(tf(0.0)),
                window: Some((0.0, 255.0)),
                ..RenderSettings::new(Mode::Mip)
            },
        ),
    ] {
        let skipped = render(&s);
        let full = render(&RenderSettings {
            empty_space_skipping: false,
            ..s.clone()
        });
        assert!(
            bits(&skipped.image.pixels) == bits(&full.image.pixels),
            "{what}: skipping changed the picture"
        );
        assert!(
            skipped.image.pixels.iter().any(|p| p[0] > 0.1),
            "{what}: a black picture"
        );
        taken.push((what, skipped.stats.evaluated));
    }
    // Dark stretches let most samples go; without one the rule takes none away.
    let plain = taken[3].1;
    eprintln!("samples taken: {taken:?}");
    for &(what, n) in &taken[..2] {
        assert!(
            n * 4 < plain * 3,
            "{what}: {n} samples taken, against {plain} with no dark stretch"
        );
    }
    let (what, n) = taken[2];
    assert!(
        n < plain,
        "{what}: {n} samples taken, against {plain} with no dark stretch"
    );
}
