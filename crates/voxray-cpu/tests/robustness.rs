//! Random settings, cameras, image sizes and small volumes thrown at the CPU
//! renderer (`voxray_testkit::robustness`: every field of `RenderSettings`
//! with NaN, ±∞, huge, tiny and negative values and reversed windows; orbit
//! views, `look_at` and camera structs with degenerate vectors; images of 0
//! to 100000 pixels a side; volumes of 2×2×2 to 9×7×5 voxels of each scalar
//! type with anisotropic spacing). Each call returns within 2 s with an image
//! of the asked size or an error, never a panic or a hang, and renders
//! exactly what `resolve_frame` accepts.
//!
//! `PROPTEST_CASES` sets the number of cases, `PROPTEST_RNG_SEED` the seed.

use std::time::Duration;
use voxray_testkit::robustness::{check, Options};

#[test]
fn random_settings_cameras_sizes_and_volumes_give_an_image_or_an_error() {
    check(
        "CPU",
        Options {
            // 0.3 ms a case on 2 cores (a third of them render): 5000 take
            // under 2 s.
            cases: 5000,
            limit: Duration::from_secs(2),
            budget: 4_000_000,
        },
        |volume, settings, camera, w, h| {
            voxray_cpu::render(volume, settings, camera, w, h).map(|r| r.image)
        },
        // Whatever resolve_frame accepts, the CPU renders.
        |_| false,
    );
}
