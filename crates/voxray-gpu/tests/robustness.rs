//! Random settings, cameras, image sizes and small volumes thrown at the GPU
//! renderer, as `voxray-cpu/tests/robustness.rs` does at the CPU's
//! (`voxray_testkit::robustness`): each call returns within 5 s with an image
//! of the asked size or an error, never a panic or a hang, and renders
//! exactly what `resolve_frame` accepts, save for the device's own limits.
//!
//! Needs a GPU adapter (lavapipe in CI). Without one the test prints why and
//! passes, unless VOXRAY_REQUIRE_GPU=1 makes that a failure.
//! `PROPTEST_CASES` sets the number of cases, `PROPTEST_RNG_SEED` the seed.

use std::sync::OnceLock;
use std::time::Duration;
use voxray_core::{synth, Camera, Interpolation, Mode, RenderSettings, View, Volume, VoxelData};
use voxray_gpu::{GpuContext, GpuRenderer};
use voxray_testkit::robustness::{check, Options};

fn context() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| voxray_testkit::skip::gpu(GpuContext::new))
        .as_ref()
}

/// Builds each pipeline once (a first use compiles it, which on lavapipe
/// takes longer than a frame), so the time limit measures frames.
fn warm_up(ctx: &GpuContext) {
    // 8-bit volumes are R8Unorm textures, the others R32Float.
    let float = synth::constant([3, 3, 3], [1.0; 3], 1.0).unwrap();
    let bytes = Volume::new("u8", [3, 3, 3], [1.0; 3], VoxelData::U8(vec![7; 27].into())).unwrap();
    for v in [float, bytes] {
        warm_up_with(ctx, &v);
    }
}

fn warm_up_with(ctx: &GpuContext, v: &Volume) {
    let r = GpuRenderer::new(ctx, v).unwrap();
    let cam = Camera::orbit(v.box_size(), &View::default(), 1.0).unwrap();
    for mode in Mode::ALL {
        for interpolation in [Interpolation::Linear, Interpolation::Nearest, Interpolation::Cubic] {
            for shade in [false, true] {
                for preintegrated in [false, mode == Mode::Composite] {
                    let s = RenderSettings {
                        mode,
                        interpolation,
                        shade,
                        preintegrated,
                        ..Default::default()
                    };
                    r.render(&s, &cam, 4, 4).unwrap();
                }
            }
        }
    }
}

#[test]
fn random_settings_cameras_sizes_and_volumes_give_an_image_or_an_error() {
    let Some(ctx) = context() else { return };
    eprintln!("GPU adapter: {}", ctx.describe());
    warm_up(ctx);
    check(
        "GPU",
        Options {
            // Each case uploads its volume and reads a frame back: about 4 ms
            // on lavapipe with 2 idle cores (500 cases in 2 s), 20 times
            // that on cores other work keeps busy.
            cases: 500,
            // A frame takes milliseconds, the first MIP or MinIP frame of some
            // kinds 0.2 s (lavapipe compiles something then); 5 s leaves room
            // for cores that other work keeps busy, and is still no time
            // beside a hang.
            limit: Duration::from_secs(5),
            budget: 2_000_000,
        },
        move |volume, settings, camera, w, h| {
            GpuRenderer::new(ctx, volume)?.render(settings, camera, w, h)
        },
        // The device's limits (largest texture, buffer), which it names.
        |e| e.to_string().contains("this GPU"),
    );
}
