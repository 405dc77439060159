//! Scenes whose answer is known exactly, shared by the renderers' tests.

use voxray_core::tf::{ColorPoint, OpacityPoint};
use voxray_core::{Camera, Projection, TransferFunction, Vec3, Volume, VoxelData};

/// White at every value with opacity `alpha`: a constant volume's
/// composite opacity is then 1 − (1 − α)^length.
pub fn flat_tf(alpha: f32) -> TransferFunction {
    TransferFunction {
        name: "flat".into(),
        colors: vec![
            ColorPoint {
                x: 0.0,
                rgb: [1.0; 3],
            },
            ColorPoint {
                x: 1.0,
                rgb: [1.0; 3],
            },
        ],
        opacity: vec![OpacityPoint::new(0.0, alpha), OpacityPoint::new(1.0, alpha)],
    }
}

/// An 8-bit volume of `value` everywhere, spacing 1.
pub fn constant(name: &str, dims: [usize; 3], value: u8) -> Volume {
    let n = dims[0] * dims[1] * dims[2];
    Volume::new(name, dims, [1.0; 3], VoxelData::U8(vec![value; n].into()))
        .expect("a valid constant volume")
}

/// A perspective camera on the z axis of `volume`'s box, `distance` in
/// front of it, looking down +z (30° vertical view).
pub fn axis_camera(volume: &Volume, distance: f32) -> Camera {
    let b = volume.box_size();
    Camera {
        eye: Vec3::new(b.x * 0.5, b.y * 0.5, -distance),
        forward: Vec3::new(0.0, 0.0, 1.0),
        right: Vec3::new(1.0, 0.0, 0.0),
        up: Vec3::new(0.0, -1.0, 0.0),
        projection: Projection::Perspective,
        half_height: (15.0f32).to_radians().tan(),
    }
}
