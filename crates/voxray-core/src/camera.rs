//! The camera. World coordinates are physical: the volume's box spans
//! [0, (dims − 1) × spacing]. The orbit camera circles the box centre:
//! azimuth 0, elevation 0 looks from +z toward −z with +y up (x right, y up,
//! the x–y plane as stored); azimuth turns about +y (90 looks from +x);
//! elevation tilts toward +y (90 looks down from +y).

use crate::math::Vec3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Projection {
    Perspective,
    Orthographic,
}

/// Where the orbit camera stands, as the CLI's flags give it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub azimuth: f32,
    pub elevation: f32,
    /// 1 fits the box's bounding sphere in the view; 2 shows it twice as large.
    pub zoom: f32,
    pub projection: Projection,
    /// Vertical field of view in degrees (perspective).
    pub fov: f32,
}

impl Default for View {
    fn default() -> Self {
        View {
            azimuth: 0.0,
            elevation: 0.0,
            zoom: 1.0,
            projection: Projection::Perspective,
            fov: 30.0,
        }
    }
}

/// A camera: an eye, an orthonormal basis and the image-plane scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub projection: Projection,
    /// Perspective: tan of half the vertical view angle. Orthographic: half
    /// the height of the view in world units.
    pub half_height: f32,
}

impl Camera {
    /// Distance at which a sphere of `radius` just fits a perspective view of
    /// vertical angle `fov` degrees at this aspect (VTK's ResetCamera rule,
    /// using the narrower of the two angles).
    pub fn fit_distance(radius: f32, fov: f32, aspect: f32) -> f32 {
        let tan_v = (fov.to_radians() * 0.5).tan();
        let half = (tan_v * aspect.min(1.0)).atan();
        radius / half.sin()
    }

    /// The orbit camera for a box of physical `size` (from the origin).
    pub fn orbit(size: Vec3, view: &View, aspect: f32) -> Camera {
        let (az, el) = (view.azimuth.to_radians(), view.elevation.to_radians());
        let centre = size * 0.5;
        let radius = (size.length() * 0.5).max(1e-6);
        let back = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        // d(back)/d(elevation): always perpendicular to the view, never degenerate.
        let up = Vec3::new(-el.sin() * az.sin(), el.cos(), -el.sin() * az.cos());
        let zoom = view.zoom.max(1e-6);
        let distance = Self::fit_distance(radius, view.fov, aspect);
        let forward = -back;
        let right = forward.cross(up).normalize();
        let half_height = match view.projection {
            Projection::Perspective => (view.fov.to_radians() * 0.5).tan() / zoom,
            Projection::Orthographic => radius / zoom / aspect.min(1.0),
        };
        Camera {
            eye: centre + back * distance,
            forward,
            right,
            up,
            projection: view.projection,
            half_height,
        }
    }

    /// A perspective camera at `eye` looking at `focal` with `view_up` (as VTK sets one).
    pub fn look_at(eye: Vec3, focal: Vec3, view_up: Vec3, fov: f32) -> Camera {
        let forward = (focal - eye).normalize();
        let right = forward.cross(view_up).normalize();
        let up = right.cross(forward);
        Camera {
            eye,
            forward,
            right,
            up,
            projection: Projection::Perspective,
            half_height: (fov.to_radians() * 0.5).tan(),
        }
    }

    /// Turns the camera about the axis `axis` through `focal` by `degrees`
    /// (VTK's Azimuth when the axis is the view up).
    pub fn rotate_about(&self, focal: Vec3, axis: Vec3, degrees: f32) -> Camera {
        let k = axis.normalize();
        let (s, c) = degrees.to_radians().sin_cos();
        let rot = |v: Vec3| v * c + k.cross(v) * s + k * (k.dot(v) * (1.0 - c));
        Camera {
            eye: focal + rot(self.eye - focal),
            forward: rot(self.forward),
            right: rot(self.right),
            up: rot(self.up),
            ..*self
        }
    }

    /// The ray through the centre of pixel (x, y) of a `width`×`height` image,
    /// row 0 at the top: (origin, unit direction).
    #[inline]
    pub fn ray(&self, x: u32, y: u32, width: u32, height: u32) -> (Vec3, Vec3) {
        let aspect = width as f32 / height as f32;
        let u = ((x as f32 + 0.5) / width as f32 * 2.0 - 1.0) * aspect * self.half_height;
        let v = (1.0 - (y as f32 + 0.5) / height as f32 * 2.0) * self.half_height;
        match self.projection {
            Projection::Perspective => (
                self.eye,
                (self.forward + self.right * u + self.up * v).normalize(),
            ),
            Projection::Orthographic => (self.eye + self.right * u + self.up * v, self.forward),
        }
    }
}

/// How many samples the rays of a `width`×`height` image span through a box
/// of `size` at world step `dt` (what a renderer that skips nothing takes):
/// the figure behind samples per second, the same for every backend.
pub fn count_samples(camera: &Camera, size: Vec3, dt: f32, width: u32, height: u32) -> u64 {
    let mut n = 0u64;
    for y in 0..height {
        for x in 0..width {
            let (o, d) = camera.ray(x, y, width, height);
            if let Some((t0, t1)) = crate::math::ray_box(o, d, Vec3::ZERO, size) {
                n += crate::math::RaySegments::new(t0, t1, dt, 0.5).count as u64;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-5
    }

    #[test]
    fn orbit_conventions() {
        let size = Vec3::new(10.0, 10.0, 10.0);
        let c = Camera::orbit(size, &View::default(), 1.0);
        assert!(close(c.forward, Vec3::new(0.0, 0.0, -1.0)));
        assert!(close(c.up, Vec3::new(0.0, 1.0, 0.0)));
        assert!(close(c.right, Vec3::new(1.0, 0.0, 0.0)));
        assert!(c.eye.z > 10.0);
        let c = Camera::orbit(
            size,
            &View {
                azimuth: 90.0,
                ..View::default()
            },
            1.0,
        );
        assert!(
            close(c.forward, Vec3::new(-1.0, 0.0, 0.0)),
            "azimuth 90 looks from +x"
        );
        let c = Camera::orbit(
            size,
            &View {
                elevation: 90.0,
                ..View::default()
            },
            1.0,
        );
        assert!(
            close(c.forward, Vec3::new(0.0, -1.0, 0.0)),
            "elevation 90 looks down from +y"
        );
        assert!(close(c.up, Vec3::new(0.0, 0.0, -1.0)));
    }

    #[test]
    fn zoom_one_fits_the_bounding_sphere() {
        let size = Vec3::new(8.0, 6.0, 0.0);
        let c = Camera::orbit(size, &View::default(), 1.0);
        // The top edge ray of the image is tangent to the sphere of radius 5.
        let (o, d) = c.ray(0, 0, 1, 100_000);
        let centre = size * 0.5;
        let to_c = centre - o;
        let dist = (to_c - d * to_c.dot(d)).length();
        assert!((dist - 5.0).abs() < 1e-2, "{dist}");
    }

    #[test]
    fn rays_cover_the_view() {
        let c = Camera::orbit(
            Vec3::splat(2.0),
            &View {
                projection: Projection::Orthographic,
                ..View::default()
            },
            1.0,
        );
        let (o0, d0) = c.ray(0, 0, 2, 2);
        let (o1, _) = c.ray(1, 1, 2, 2);
        assert!(close(d0, Vec3::new(0.0, 0.0, -1.0)));
        assert!(
            o0.x < o1.x && o0.y > o1.y,
            "row 0 at the top, x to the right"
        );
    }
}
