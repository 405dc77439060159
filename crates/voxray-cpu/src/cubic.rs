//! The tricubic B-spline sampler (`--interp cubic`): eight trilinear
//! samples of the inner sampler per value, 24 per gradient, weighted as
//! `voxray_core::bspline` says (the GPU's rule too).

use crate::sampler::Sampler;
use voxray_core::{bspline, Vec3};

/// Reads a grid through the cubic B-spline, its fetches taken from `inner`
/// (a trilinear `Grid`, which clamps them to the grid).
pub struct Cubic<S> {
    inner: S,
    /// Largest index coordinate per axis (dims − 1).
    max: Vec3,
}

impl<S: Sampler> Cubic<S> {
    /// The spline over `inner`, a trilinear sampler of a grid of `dims` voxels.
    pub fn new(inner: S, dims: [usize; 3]) -> Cubic<S> {
        Cubic {
            inner,
            max: Vec3::new(
                (dims[0] - 1) as f32,
                (dims[1] - 1) as f32,
                (dims[2] - 1) as f32,
            ),
        }
    }
}

impl<S: Sampler> Sampler for Cubic<S> {
    #[inline(always)]
    fn sample(&self, p: Vec3) -> f32 {
        bspline::value(|q| self.inner.sample(q), p, self.max)
    }
    #[inline(always)]
    fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> Vec3 {
        bspline::gradient(|q| self.inner.sample(q), p, self.max, inv_spacing)
    }
}
