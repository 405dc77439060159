//! `voxray.Camera` (a camera to render through, `render(camera=...)`) and
//! `voxray.Arcball` (the viewer's trackball, which the widget turns).

use pyo3::prelude::*;
use pyo3::types::PyDict;
use voxray::trackball::ViewCamera;
use voxray::{Camera, Projection, Vec3};

use crate::errors::OrPy;
use crate::volume::PyVolume;

fn vec3(v: [f64; 3]) -> Vec3 {
    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

fn tuple(v: Vec3) -> (f32, f32, f32) {
    (v.x, v.y, v.z)
}

/// A camera in the volume's box frame (voxel (i, j, k) at (i·sx, j·sy, k·sz)):
/// an eye, an orthonormal basis (forward, right, up) and the image plane's
/// half height (perspective: tan of half the vertical view angle;
/// orthographic: half the view's height in world units).
#[pyclass(name = "Camera", module = "voxray", frozen)]
pub struct PyCamera {
    pub inner: Camera,
}

#[pymethods]
impl PyCamera {
    /// Camera(eye, forward, right, up, half_height, projection="perspective"),
    /// checked as core checks every camera (finite, orthonormal, a positive
    /// view height).
    #[new]
    #[pyo3(signature = (eye, forward, right, up, half_height, projection="perspective"))]
    fn new(
        eye: [f64; 3],
        forward: [f64; 3],
        right: [f64; 3],
        up: [f64; 3],
        half_height: f32,
        projection: &str,
    ) -> PyResult<Self> {
        let c = Camera {
            eye: vec3(eye),
            forward: vec3(forward),
            right: vec3(right),
            up: vec3(up),
            projection: voxray::options::parse_projection(projection).or_py()?,
            half_height,
        };
        c.validate().or_py()?;
        Ok(PyCamera { inner: c })
    }

    /// The orbit camera `render` uses for these view options (azimuth,
    /// elevation, zoom, projection, fov, view) of `volume` at `size`.
    #[staticmethod]
    #[pyo3(signature = (volume, **view))]
    fn orbit(
        py: Python<'_>,
        volume: PyRef<'_, PyVolume>,
        view: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let d = view.cloned().unwrap_or_else(|| PyDict::new(py));
        let allowed = |k: &str| {
            matches!(
                k,
                "azimuth" | "elevation" | "zoom" | "projection" | "fov" | "view" | "size"
            )
        };
        let p = crate::options::parse(py, &d, voxray::Backend::Cpu, &allowed, "Camera.orbit")?;
        let v = p.options.view();
        v.validate().or_py()?;
        let (w, h) = p.options.size;
        let c = Camera::for_volume(&volume.inner, &v, w as f32 / h as f32).or_py()?;
        Ok(PyCamera { inner: c })
    }

    /// A perspective camera at `eye` looking at `focal` with `up` (as VTK sets one).
    #[staticmethod]
    #[pyo3(signature = (eye, focal, up=[0.0, 1.0, 0.0], fov=30.0))]
    fn look_at(eye: [f64; 3], focal: [f64; 3], up: [f64; 3], fov: f32) -> PyResult<Self> {
        Ok(PyCamera {
            inner: Camera::look_at(vec3(eye), vec3(focal), vec3(up), fov).or_py()?,
        })
    }

    /// The same camera turned by `degrees` about `axis` through `focal`.
    fn rotated(&self, focal: [f64; 3], axis: [f64; 3], degrees: f32) -> PyResult<Self> {
        let c = self.inner.rotate_about(vec3(focal), vec3(axis), degrees);
        c.validate().or_py()?;
        Ok(PyCamera { inner: c })
    }

    #[getter]
    fn eye(&self) -> (f32, f32, f32) {
        tuple(self.inner.eye)
    }
    #[getter]
    fn forward(&self) -> (f32, f32, f32) {
        tuple(self.inner.forward)
    }
    #[getter]
    fn right(&self) -> (f32, f32, f32) {
        tuple(self.inner.right)
    }
    #[getter]
    fn up(&self) -> (f32, f32, f32) {
        tuple(self.inner.up)
    }
    #[getter]
    fn half_height(&self) -> f32 {
        self.inner.half_height
    }
    #[getter]
    fn projection(&self) -> &'static str {
        match self.inner.projection {
            Projection::Perspective => "perspective",
            Projection::Orthographic => "ortho",
        }
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "<voxray.Camera {} eye=({:.3}, {:.3}, {:.3}) forward=({:.3}, {:.3}, {:.3}) up=({:.3}, {:.3}, {:.3})>",
            self.projection(),
            c.eye.x, c.eye.y, c.eye.z,
            c.forward.x, c.forward.y, c.forward.z,
            c.up.x, c.up.y, c.up.z
        )
    }
}

/// Arcball(volume, **view): the viewer's virtual trackball around the
/// orbit camera of the view options (azimuth, elevation, zoom, projection,
/// fov, view). A drag turns the volume as it does in `voxray view`.
#[pyclass(name = "Arcball", module = "voxray")]
pub struct PyArcball {
    cam: ViewCamera,
    centre: Vec3,
}

#[pymethods]
impl PyArcball {
    #[new]
    #[pyo3(signature = (volume, **view))]
    fn new(
        py: Python<'_>,
        volume: PyRef<'_, PyVolume>,
        view: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let d = view.cloned().unwrap_or_else(|| PyDict::new(py));
        let allowed = |k: &str| {
            matches!(
                k,
                "azimuth" | "elevation" | "zoom" | "projection" | "fov" | "view"
            )
        };
        let p = crate::options::parse(py, &d, voxray::Backend::Cpu, &allowed, "Arcball")?;
        let v = p.options.view();
        v.validate().or_py()?;
        Ok(PyArcball {
            cam: ViewCamera::for_volume(&volume.inner, &v),
            centre: volume.inner.box_size() * 0.5,
        })
    }

    /// A drag from (x0, y0) to (x1, y1), in pixels from the top-left corner
    /// of a `width`×`height` view: turns the volume; returns whether it turned.
    fn drag(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, width: f32, height: f32) -> bool {
        let ok = [x0, y0, x1, y1, width, height]
            .iter()
            .all(|v| v.is_finite());
        ok && self
            .cam
            .drag(self.centre, (x0, y0), (x1, y1), width, height)
            .is_some()
    }

    /// Zooms by `factor` (above 1: closer), within 0.05 to 50.
    fn zoom_by(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.cam.zoom_by(factor);
        }
    }

    /// Moves the view by a drag of (dx, dy) pixels in a view `height` pixels high.
    fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        if dx.is_finite() && dy.is_finite() && height.is_finite() {
            self.cam.pan(self.centre, dx, dy, height);
        }
    }

    #[getter]
    fn zoom(&self) -> f32 {
        self.cam.zoom
    }

    /// The camera to render through now.
    #[getter]
    fn camera(&self) -> PyCamera {
        PyCamera {
            inner: self.cam.camera(self.centre),
        }
    }
}
