//! The camera. World coordinates are physical: the volume's box spans
//! [0, (dims − 1) × spacing]. The orbit camera circles the box centre:
//! azimuth 0, elevation 0 looks from +z toward −z with +y up (x right, y up,
//! the x–y plane as stored); azimuth turns about +y (90 looks from +x);
//! elevation tilts toward +y (90 looks down from +y).

use crate::error::{Error, Result};
use crate::math::Vec3;

/// How rays leave the camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    /// Rays from the eye through the image plane (things farther away look smaller).
    Perspective,
    /// Parallel rays along the view direction, one per pixel (no foreshortening).
    Orthographic,
}

/// Where the orbit camera stands, as the CLI's flags give it (serde: every
/// field optional, as in `RenderSettings`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct View {
    /// Degrees about the view up, turning the eye around the volume; 0 looks at the
    /// box from its +z side (from the side given by `anatomical` when set).
    pub azimuth: f32,
    /// Degrees toward the view up (90 looks straight down on the volume).
    pub elevation: f32,
    /// 1 fits the box's bounding sphere in the view; 2 shows it twice as large.
    pub zoom: f32,
    /// Perspective (the default) or orthographic.
    pub projection: Projection,
    /// Vertical field of view in degrees (perspective).
    pub fov: f32,
    /// Look from this side of the patient (`--view anterior`, ...): the
    /// azimuth and elevation then turn from there, in patient space.
    pub anatomical: Option<PatientView>,
}

/// The six standard views of a patient (3D Slicer's), in LPS space:
/// anterior looks from the front at the face, superior from above, and so on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatientView {
    /// From the front, at the face.
    Anterior,
    /// From behind.
    Posterior,
    /// From the patient's left.
    Left,
    /// From the patient's right.
    Right,
    /// From above the head.
    Superior,
    /// From below the feet.
    Inferior,
}

impl PatientView {
    /// All six views, anterior first.
    pub const ALL: [PatientView; 6] = [
        PatientView::Anterior,
        PatientView::Posterior,
        PatientView::Left,
        PatientView::Right,
        PatientView::Superior,
        PatientView::Inferior,
    ];
    /// The view's lower-case name, as `--view` and serde spell it (`anterior`, ...).
    pub fn name(self) -> &'static str {
        match self {
            PatientView::Anterior => "anterior",
            PatientView::Posterior => "posterior",
            PatientView::Left => "left",
            PatientView::Right => "right",
            PatientView::Superior => "superior",
            PatientView::Inferior => "inferior",
        }
    }
    /// The view named `s`, in any case; None for any other word.
    pub fn parse(s: &str) -> Option<PatientView> {
        PatientView::ALL
            .into_iter()
            .find(|v| v.name() == s.to_ascii_lowercase())
    }
    /// (direction from the centre to the eye, view up), in LPS. The heads-up
    /// views have superior up; superior and inferior have anterior up.
    pub fn eye_and_up(self) -> ([f64; 3], [f64; 3]) {
        const S: [f64; 3] = [0.0, 0.0, 1.0];
        const A: [f64; 3] = [0.0, -1.0, 0.0];
        match self {
            PatientView::Anterior => ([0.0, -1.0, 0.0], S),
            PatientView::Posterior => ([0.0, 1.0, 0.0], S),
            PatientView::Left => ([1.0, 0.0, 0.0], S),
            PatientView::Right => ([-1.0, 0.0, 0.0], S),
            PatientView::Superior => ([0.0, 0.0, 1.0], A),
            PatientView::Inferior => ([0.0, 0.0, -1.0], A),
        }
    }
}

impl View {
    /// Every value finite and in range; errors name the option.
    pub fn validate(&self) -> Result<()> {
        for (what, v) in [("azimuth", self.azimuth), ("elevation", self.elevation)] {
            if !(v.is_finite() && v.abs() <= 1e6) {
                return Err(Error::invalid(format!(
                    "{what} must be a number of degrees (at most ±1e6), got {v}"
                )));
            }
        }
        if !(self.zoom.is_finite() && (MIN_ZOOM..=MAX_ZOOM).contains(&self.zoom)) {
            return Err(Error::invalid(format!(
                "zoom must be a number from {MIN_ZOOM} to {MAX_ZOOM}, got {}",
                self.zoom
            )));
        }
        check_fov(self.fov)
    }
}

/// The zoom range: from a speck to a thousandth of the volume.
pub const MIN_ZOOM: f32 = 0.001;
/// The largest zoom (see `MIN_ZOOM`).
pub const MAX_ZOOM: f32 = 1000.0;

fn check_fov(fov: f32) -> Result<()> {
    if !(fov.is_finite() && (1.0..=179.0).contains(&fov)) {
        return Err(Error::invalid(format!(
            "field of view must be 1 to 179 degrees, got {fov}"
        )));
    }
    Ok(())
}

fn finite(v: Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

impl Default for View {
    fn default() -> Self {
        View {
            azimuth: 0.0,
            elevation: 0.0,
            zoom: 1.0,
            projection: Projection::Perspective,
            fov: 30.0,
            anatomical: None,
        }
    }
}

/// A camera: an eye, an orthonormal basis and the image-plane scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Where the rays start (perspective) or the centre of the image plane
    /// (orthographic), in the box frame's physical units.
    pub eye: Vec3,
    /// The view direction, a unit vector.
    pub forward: Vec3,
    /// The image's right, a unit vector perpendicular to `forward` and `up`.
    pub right: Vec3,
    /// The image's up, a unit vector.
    pub up: Vec3,
    /// Whether rays fan out from `eye` or run parallel to `forward`.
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

    /// The orbit camera for `volume` (its box, and with `view.anatomical` its
    /// place in patient space) in an image of width / height `aspect`.
    pub fn for_volume(volume: &crate::Volume, view: &View, aspect: f32) -> Result<Camera> {
        Camera::oriented(volume.box_size(), volume.orientation.as_ref(), view, aspect)
    }

    /// The orbit camera for a box of `size` placed in patient space by
    /// `orientation` (the box axes as LPS when None). Without
    /// `view.anatomical`, the orientation plays no part (`orbit`). With it,
    /// the camera looks from that side of the patient, turned by azimuth
    /// (about the view up) and elevation (toward it) in patient space, and
    /// the image's right is the patient-space right of the view: a volume
    /// stored with a flipped axis is drawn as the patient is, not mirrored.
    pub fn oriented(
        size: Vec3,
        orientation: Option<&crate::volume::Orientation>,
        view: &View,
        aspect: f32,
    ) -> Result<Camera> {
        let Some(side) = view.anatomical else {
            return Camera::orbit(size, view, aspect);
        };
        view.validate()?;
        // The box-frame camera of the plain view fixes distance, scale and projection.
        let plain = Camera::orbit(
            size,
            &View {
                azimuth: 0.0,
                elevation: 0.0,
                anatomical: None,
                ..*view
            },
            aspect,
        )?;
        let (back, up) = side.eye_and_up();
        let back = Vec3::new(back[0] as f32, back[1] as f32, back[2] as f32);
        let up0 = Vec3::new(up[0] as f32, up[1] as f32, up[2] as f32);
        // Turn in patient space: azimuth about the view up, then elevation toward it.
        let right0 = (-back).cross(up0);
        let (az, el) = (view.azimuth.to_radians(), view.elevation.to_radians());
        let back = back * az.cos() + right0 * az.sin();
        let right = (-back).cross(up0).normalize();
        let back_e = back * el.cos() + up0 * el.sin();
        let up = up0 * el.cos() - back * el.sin();
        // Patient (LPS) directions into the box frame: the transpose of the
        // direction cosines (whose rows are the box axes in LPS).
        let d = orientation.map(|o| o.directions).unwrap_or([
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ]);
        let to_box = |v: Vec3| {
            let dot =
                |a: [f64; 3]| (a[0] * v.x as f64 + a[1] * v.y as f64 + a[2] * v.z as f64) as f32;
            Vec3::new(dot(d[0]), dot(d[1]), dot(d[2])).normalize()
        };
        let forward = to_box(-back_e);
        let up = to_box(up);
        // Not forward × up in the box frame: with a flipped axis that would mirror the image.
        let right = to_box(right);
        let centre = size * 0.5;
        let distance = (plain.eye - centre).length();
        let camera = Camera {
            eye: centre - forward * distance,
            forward,
            right,
            up,
            ..plain
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The orbit camera for a box of physical `size` (from the origin) seen
    /// in an image of width / height `aspect` (`view.anatomical` plays no part).
    pub fn orbit(size: Vec3, view: &View, aspect: f32) -> Result<Camera> {
        view.validate()?;
        if !(finite(size) && size.min_elem() >= 0.0 && size.max_elem() < 1e15) {
            return Err(Error::invalid(format!(
                "the box size must be finite and not negative, got {size:?}"
            )));
        }
        if !(aspect.is_finite() && aspect > 0.0) {
            return Err(Error::invalid(format!(
                "the image's aspect ratio must be positive, got {aspect}"
            )));
        }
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
        let camera = Camera {
            eye: centre + back * distance,
            forward,
            right,
            up,
            projection: view.projection,
            half_height,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// A perspective camera at `eye` looking at `focal` with `view_up` (as VTK sets one).
    /// Errors when a value is not finite, the eye is at the focal point or
    /// the view up is parallel to the view direction.
    pub fn look_at(eye: Vec3, focal: Vec3, view_up: Vec3, fov: f32) -> Result<Camera> {
        check_fov(fov)?;
        if !(finite(eye) && finite(focal) && finite(view_up)) {
            return Err(Error::invalid(format!(
                "camera eye, focal point and view up must be finite, got {eye:?}, {focal:?}, {view_up:?}"
            )));
        }
        let forward = (focal - eye).normalize();
        let right = forward.cross(view_up).normalize();
        let up = right.cross(forward);
        let camera = Camera {
            eye,
            forward,
            right,
            up,
            projection: Projection::Perspective,
            half_height: (fov.to_radians() * 0.5).tan(),
        };
        camera.validate().map_err(|_| {
            Error::invalid(format!(
                "cannot look from {eye:?} at {focal:?} with view up {view_up:?}: the eye is at the focal point or the view up is along the view"
            ))
        })?;
        Ok(camera)
    }

    /// What the renderers rely on: finite values, an orthonormal basis (to
    /// 1e-3) and a positive image-plane scale. A camera built field by field
    /// is checked here before any ray is cast.
    pub fn validate(&self) -> Result<()> {
        let ok = finite(self.eye)
            && self.eye.max_elem().abs().max(self.eye.min_elem().abs()) < 1e15
            && [self.forward, self.right, self.up]
                .iter()
                .all(|v| finite(*v) && (v.length() - 1.0).abs() < 1e-3)
            && self.forward.dot(self.right).abs() < 1e-3
            && self.forward.dot(self.up).abs() < 1e-3
            && self.right.dot(self.up).abs() < 1e-3
            && self.half_height.is_finite()
            && self.half_height > 0.0
            && self.half_height < 1e15;
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(format!(
                "the camera is not usable (values must be finite, the view directions orthonormal, the view height positive): {self:?}"
            )))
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
        self.ray_at(x as f32 + 0.5, y as f32 + 0.5, width as f32, height as f32)
    }

    /// The ray through the point (`px`, `py`) of a `width`×`height` image
    /// (pixels from the top left, fractions allowed: `ray`'s pixel centres
    /// are (x + 0.5, y + 0.5), with the same operations, so the same bits).
    #[inline]
    pub fn ray_at(&self, px: f32, py: f32, width: f32, height: f32) -> (Vec3, Vec3) {
        let aspect = width / height;
        let u = (px / width * 2.0 - 1.0) * aspect * self.half_height;
        let v = (1.0 - py / height * 2.0) * self.half_height;
        match self.projection {
            Projection::Perspective => (
                self.eye,
                (self.forward + self.right * u + self.up * v).normalize(),
            ),
            Projection::Orthographic => (self.eye + self.right * u + self.up * v, self.forward),
        }
    }

    /// Where the world point `p` lands in a `width`×`height` image, in
    /// pixels from the top left (the inverse of `ray`: pixel (x, y)'s centre
    /// is (x + 0.5, y + 0.5); any unit, points too); None behind a perspective eye. What the
    /// viewer draws its clipping handles with.
    pub fn project(&self, p: Vec3, width: f32, height: f32) -> Option<(f32, f32)> {
        let aspect = width / height;
        let q = p - self.eye;
        let (mut u, mut v) = (q.dot(self.right), q.dot(self.up));
        if self.projection == Projection::Perspective {
            let depth = q.dot(self.forward);
            if depth <= 1e-6 {
                return None;
            }
            u /= depth;
            v /= depth;
        }
        let x = (u / (aspect * self.half_height) + 1.0) * 0.5 * width;
        let y = (1.0 - v / self.half_height) * 0.5 * height;
        Some((x, y))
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
                n += crate::math::RaySegments::new(t0, t1, dt, 0.5, u32::MAX).count as u64;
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
    fn project_undoes_ray() {
        let size = Vec3::new(10.0, 20.0, 30.0);
        for projection in [Projection::Perspective, Projection::Orthographic] {
            let view = View { azimuth: 30.0, elevation: 20.0, projection, ..View::default() };
            let cam = Camera::orbit(size, &view, 1.5).unwrap();
            for (x, y) in [(0, 0), (17, 40), (89, 59)] {
                let (o, d) = cam.ray(x, y, 90, 60);
                let (px, py) = cam.project(o + d * 25.0, 90.0, 60.0).unwrap();
                assert!((px - (x as f32 + 0.5)).abs() < 1e-3 && (py - (y as f32 + 0.5)).abs() < 1e-3, "{projection:?} {x},{y}: {px},{py}");
            }
            if projection == Projection::Perspective {
                assert!(cam.project(cam.eye - cam.forward, 90.0, 60.0).is_none());
            }
        }
    }

    #[test]
    fn orbit_conventions() {
        let size = Vec3::new(10.0, 10.0, 10.0);
        let c = Camera::orbit(size, &View::default(), 1.0).unwrap();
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
        )
        .unwrap();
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
        )
        .unwrap();
        assert!(
            close(c.forward, Vec3::new(0.0, -1.0, 0.0)),
            "elevation 90 looks down from +y"
        );
        assert!(close(c.up, Vec3::new(0.0, 0.0, -1.0)));
    }

    #[test]
    fn zoom_one_fits_the_bounding_sphere() {
        let size = Vec3::new(8.0, 6.0, 0.0);
        let c = Camera::orbit(size, &View::default(), 1.0).unwrap();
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
        )
        .unwrap();
        let (o0, d0) = c.ray(0, 0, 2, 2);
        let (o1, _) = c.ray(1, 1, 2, 2);
        assert!(close(d0, Vec3::new(0.0, 0.0, -1.0)));
        assert!(
            o0.x < o1.x && o0.y > o1.y,
            "row 0 at the top, x to the right"
        );
    }
}
