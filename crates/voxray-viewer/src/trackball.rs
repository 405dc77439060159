//! The virtual trackball (arcball) and the camera it turns: core's
//! (`voxray_core::trackball`, shared with the Python widget), and the spin a
//! fast release leaves.

pub use voxray_core::trackball::{arc, sphere_point, ViewCamera};
use voxray_core::Vec3;

/// A spin left by a fast release: the volume keeps turning about `axis`
/// (world) at `speed` degrees per second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spin {
    /// The world axis the volume turns about, a unit vector.
    pub axis: Vec3,
    /// Degrees per second.
    pub speed: f32,
}

/// Below this release speed (degrees per second) a drag just stops.
pub const SPIN_THRESHOLD: f32 = 30.0;
