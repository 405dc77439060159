//! Speed versus quality studies and the gallery.
//!
//! A study renders one volume over a grid of settings (step size, image
//! size, interpolation, opacity correction, CPU and GPU), times each, scores
//! it against a fine reference (PSNR, SSIM, difference images) and writes an
//! HTML report with plots, a narrative drawn from the figures, CSV and JSON.
//! The gallery renders volumes with presets chosen to look their best.

#![warn(missing_docs)]

pub mod gallery;
pub mod metrics;
pub mod narrative;
pub mod plots;
pub mod report;
pub mod resample;
pub mod scene;
pub mod study;

pub use resample::Rect;
pub use study::{run, Backend, Config, Measurement, Series, Setting, Study, Sweep};
