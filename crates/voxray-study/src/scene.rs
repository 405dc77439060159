//! The benchmark scene of `shared/bench/peers/SCENE.md`, defined once: the
//! CLI's `voxray bench` and the web page's bench render it, and
//! `scripts/scenes/ml*.json` give VTK the same transfer functions (a test in
//! the CLI holds the files to these points).

use voxray_core::{Camera, Mode, Phong, RenderSettings, Result, TransferFunction, Vec3, Volume};

/// The scene's transfer function, in data units over 0..255; MIP's has the
/// opacity ramp 0 → 1.
pub fn transfer_function(mip: bool) -> TransferFunction {
    let colors = [
        (0.0, [0.5, 0.5, 0.5]),
        (128.0, [0.6, 0.6, 0.6]),
        (192.0, [0.2, 0.45, 1.0]),
        (255.0, [1.0, 0.45, 0.1]),
    ];
    let opacity: &[(f32, f32)] = if mip {
        &[(0.0, 0.0), (255.0, 1.0)]
    } else {
        &[(0.0, 0.0), (128.0, 0.0), (255.0, 0.1)]
    };
    TransferFunction::from_data_points("bench", (0.0, 255.0), &colors, opacity)
}

/// The scene's settings in `mode` (composite `shade`d or not): step 0.5,
/// window 0..255, its transfer function, its Phong terms, isovalue 128.
pub fn settings(mode: Mode, shade: bool) -> RenderSettings {
    RenderSettings {
        mode,
        step: 0.5,
        window: Some((0.0, 255.0)),
        transfer_function: Some(transfer_function(mode == Mode::Mip)),
        shade,
        phong: Phong {
            ambient: 0.2,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 20.0,
        },
        iso_value: Some(128.0),
        ..RenderSettings::default()
    }
}

/// The scene's first camera and its focal point: from centre + (1.6, 0.9,
/// 1.2)·n, view up +z, 30° perspective, moved along that line until the
/// bounding sphere fits an image of width / height `aspect` (VTK's
/// ResetCamera, the narrower angle when the image is taller than wide). Any
/// box: only the direction counts. Frames turn it about +z.
pub fn camera(volume: &Volume, aspect: f32) -> Result<(Camera, Vec3)> {
    let size = volume.box_size();
    let centre = size * 0.5;
    let dir = Vec3::new(1.6, 0.9, 1.2).normalize();
    let distance = Camera::fit_distance(size.length() * 0.5, 30.0, aspect);
    Ok((
        Camera::look_at(
            centre + dir * distance,
            centre,
            Vec3::new(0.0, 0.0, 1.0),
            30.0,
        )?,
        centre,
    ))
}
