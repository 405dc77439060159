//! The virtual trackball (arcball) and the camera it turns: the viewer's
//! and the Python widget's.
//!
//! A drag maps both pointer positions onto a unit sphere in front of the
//! view; the rotation is about the axis perpendicular to the two points, by
//! the angle between them. The camera turns the other way about the focal
//! point, so the volume seems to follow the pointer.

use crate::{Camera, Vec3, View};

/// A pointer position in the view mapped onto the trackball sphere, in
/// camera coordinates (x right, y up, z toward the viewer). `x`, `y` are in
/// pixels from the view's top-left corner.
pub fn sphere_point(x: f32, y: f32, width: f32, height: f32) -> Vec3 {
    let r = 0.5 * width.min(height).max(1.0);
    let px = (x - 0.5 * width) / r;
    let py = (0.5 * height - y) / r;
    let d2 = px * px + py * py;
    if d2 <= 1.0 {
        Vec3::new(px, py, (1.0 - d2).sqrt())
    } else {
        // Outside the sphere: the nearest point on its rim.
        let d = d2.sqrt();
        Vec3::new(px / d, py / d, 0.0)
    }
}

/// The rotation taking sphere point `a` to `b`: a unit axis in camera
/// coordinates and an angle in degrees (None when they coincide).
pub fn arc(a: Vec3, b: Vec3) -> Option<(Vec3, f32)> {
    let axis = a.cross(b);
    let len = axis.length();
    if len < 1e-7 {
        return None;
    }
    let angle = a.dot(b).clamp(-1.0, 1.0).acos().to_degrees();
    Some((axis * (1.0 / len), angle))
}

/// The camera the viewer looks through: an orbit camera set up from a
/// `View`, then turned, zoomed and panned by hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewCamera {
    /// At zoom 1, turned, not panned.
    pub base: Camera,
    /// The point the view turns about and pans with, in world units (at first the box centre).
    pub focal: Vec3,
    /// Magnification over `base` (1 fits the volume in the view).
    pub zoom: f32,
}

impl ViewCamera {
    /// The start view was checked by the caller (`View::validate`); one that
    /// does not validate falls back to the default view.
    pub fn new(box_size: Vec3, view: &View) -> Self {
        Self::oriented(box_size, None, view)
    }

    /// The start camera of `volume`, from the patient's side with `view.anatomical`.
    pub fn for_volume(volume: &crate::Volume, view: &View) -> Self {
        Self::oriented(volume.box_size(), volume.orientation.as_ref(), view)
    }

    fn oriented(
        box_size: Vec3,
        orientation: Option<&crate::volume::Orientation>,
        view: &View,
    ) -> Self {
        let base = Camera::oriented(box_size, orientation, &View { zoom: 1.0, ..*view }, 1.0)
            .or_else(|_| Camera::orbit(box_size, &View::default(), 1.0))
            .unwrap_or(Camera {
                eye: Vec3::new(0.0, 0.0, 10.0),
                forward: Vec3::new(0.0, 0.0, -1.0),
                right: Vec3::new(1.0, 0.0, 0.0),
                up: Vec3::new(0.0, 1.0, 0.0),
                projection: crate::Projection::Perspective,
                half_height: 0.27,
            });
        ViewCamera {
            base,
            focal: box_size * 0.5,
            zoom: view
                .zoom
                .clamp(crate::camera::MIN_ZOOM, crate::camera::MAX_ZOOM),
        }
    }

    /// The camera to render with.
    pub fn camera(&self, box_centre: Vec3) -> Camera {
        let shift = self.focal - box_centre;
        Camera {
            eye: self.base.eye + shift,
            half_height: self.base.half_height / self.zoom,
            ..self.base
        }
    }

    /// Camera-space axis to world space.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.base.right * v.x + self.base.up * v.y - self.base.forward * v.z
    }

    /// Turns the volume by `degrees` about the world axis `axis` through the
    /// focal point (the camera turns the opposite way).
    pub fn turn(&mut self, box_centre: Vec3, axis: Vec3, degrees: f32) {
        // Turning the eye about the focal point equals turning the base
        // camera about the box centre and keeping the pan offset as it is.
        self.base = self.base.rotate_about(box_centre, axis, -degrees);
    }

    /// A drag of the pointer from (x0, y0) to (x1, y1), in pixels from the
    /// top-left corner of a `width`×`height` view, turns the volume as the
    /// viewer's does: both points onto the trackball sphere, the arc between
    /// them (in world axes) returned when there is one.
    pub fn drag(
        &mut self,
        box_centre: Vec3,
        from: (f32, f32),
        to: (f32, f32),
        width: f32,
        height: f32,
    ) -> Option<(Vec3, f32)> {
        let a = sphere_point(from.0, from.1, width, height);
        let b = sphere_point(to.0, to.1, width, height);
        let (axis, degrees) = arc(a, b)?;
        let world = self.to_world(axis);
        self.turn(box_centre, world, degrees);
        Some((world, degrees))
    }

    /// Moves the focal point by a drag of (dx, dy) pixels in a view `height` pixels high.
    pub fn pan(&mut self, box_centre: Vec3, dx: f32, dy: f32, height: f32) {
        // World units per pixel at the focal plane.
        let cam = self.camera(box_centre);
        let per_pixel = match cam.projection {
            crate::Projection::Perspective => {
                2.0 * cam.half_height * (self.focal - cam.eye).length() / height.max(1.0)
            }
            crate::Projection::Orthographic => 2.0 * cam.half_height / height.max(1.0),
        };
        self.focal =
            self.focal - self.base.right * (dx * per_pixel) + self.base.up * (dy * per_pixel);
    }

    /// Zooms by `factor` (above 1 is closer), keeping the zoom within 0.05 to 50.
    pub fn zoom_by(&mut self, factor: f32) {
        self.zoom = (self.zoom * factor).clamp(0.05, 50.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_maps_to_the_front_and_the_rim_to_z_zero() {
        let p = sphere_point(50.0, 50.0, 100.0, 100.0);
        assert!((p.z - 1.0).abs() < 1e-6);
        let q = sphere_point(100.0, 50.0, 100.0, 100.0);
        assert!((q.x - 1.0).abs() < 1e-6 && q.z.abs() < 1e-6);
        let far = sphere_point(1000.0, 50.0, 100.0, 100.0);
        assert!((far.length() - 1.0).abs() < 1e-6 && far.z == 0.0);
    }

    #[test]
    fn a_horizontal_drag_turns_about_the_vertical_axis() {
        let a = sphere_point(50.0, 50.0, 100.0, 100.0);
        let b = sphere_point(60.0, 50.0, 100.0, 100.0);
        let (axis, angle) = arc(a, b).unwrap();
        assert!((axis.y - 1.0).abs() < 1e-5, "{axis:?}");
        let expected = (0.2f32).asin().to_degrees();
        assert!((angle - expected).abs() < 1e-3, "{angle}");
        assert!(arc(a, a).is_none());
    }

    #[test]
    fn turning_keeps_the_focal_distance_and_a_full_turn_returns() {
        let size = Vec3::new(10.0, 20.0, 30.0);
        let mut vc = ViewCamera::new(size, &View::default());
        let c0 = vc.camera(size * 0.5);
        vc.turn(size * 0.5, Vec3::new(0.0, 1.0, 0.0), 90.0);
        let c1 = vc.camera(size * 0.5);
        assert!(((c1.eye - size * 0.5).length() - (c0.eye - size * 0.5).length()).abs() < 1e-3);
        // The volume turned +90° about y, so the camera moved −90°: it looks from −x.
        assert!((c1.forward.x - 1.0).abs() < 1e-5, "{:?}", c1.forward);
        for _ in 0..3 {
            vc.turn(size * 0.5, Vec3::new(0.0, 1.0, 0.0), 90.0);
        }
        let c4 = vc.camera(size * 0.5);
        assert!((c4.eye - c0.eye).length() < 1e-3);
    }

    #[test]
    fn zoom_narrows_the_view_and_pan_moves_the_focal_point() {
        let size = Vec3::splat(10.0);
        let mut vc = ViewCamera::new(size, &View::default());
        let h0 = vc.camera(size * 0.5).half_height;
        vc.zoom_by(2.0);
        assert!((vc.camera(size * 0.5).half_height - h0 / 2.0).abs() < 1e-6);
        vc.pan(size * 0.5, 10.0, 0.0, 100.0);
        assert!(
            vc.focal.x < 5.0,
            "dragging right moves the focal point left: {:?}",
            vc.focal
        );
    }
}
