//! What the CPU's test files share.

use voxray_core::{Camera, RenderSettings, Volume};
use voxray_cpu::render;
use voxray_testkit::images::hits_at_least;

/// Renders `s` with empty-space skipping on and off: the same bytes, no
/// more samples evaluated with it, and at least `at_least` pixels of the
/// `size`² image hit (so the check has something to see).
pub fn skipping_is_exact(
    v: &Volume,
    s: &RenderSettings,
    cam: &Camera,
    size: u32,
    at_least: usize,
    what: &str,
) {
    let on = render(v, s, cam, size, size).unwrap();
    let off = render(
        v,
        &RenderSettings {
            empty_space_skipping: false,
            ..s.clone()
        },
        cam,
        size,
        size,
    )
    .unwrap();
    hits_at_least(&off.image, at_least, what);
    assert_eq!(on.image, off.image, "{what}");
    assert!(on.stats.evaluated <= off.stats.evaluated, "{what}");
}
