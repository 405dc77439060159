//! voxray-core: the data model every voxray renderer shares, with no GPU
//! dependency: volumes and their readers, transfer functions, the camera,
//! render settings, the shared ray math, and images.

#![warn(missing_docs)]

pub mod animation;
pub mod blocks;
pub mod bricks;
pub mod bspline;
pub mod cache;
pub mod channels;
pub mod camera;
pub mod error;
pub mod formats;
pub mod image;
#[cfg(all(feature = "zarr", not(target_arch = "wasm32")))]
pub mod mapped;
pub mod math;
mod mem;
pub mod preint;
pub mod render;
pub mod sample;
pub mod settings;
pub mod synth;
pub mod tf;
pub mod trackball;
pub mod volume;

pub use camera::{Camera, PatientView, Projection, View};
pub use error::{Error, Result};
pub use image::Image;
pub use math::{Phong, Vec3};
pub use render::{Frame, Renderer, Stats};
pub use settings::{Interpolation, Mode, RenderSettings, Resolved, VolumeFacts};
pub use tf::TransferFunction;
pub use volume::{Scalar, ScalarType, Volume, VoxelData, VoxelSource, Voxels};

/// Where the shared data sets live (`VOXRAY_SHARED_DATA`, else `../shared/data`
/// beside the workspace), or None when they are not on this machine.
pub fn shared_data_dir() -> Option<std::path::PathBuf> {
    if let Ok(p) = std::env::var("VOXRAY_SHARED_DATA") {
        let p = std::path::PathBuf::from(p);
        return p.is_dir().then_some(p);
    }
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .map(|a| a.join("../shared/data"))
        .find(|p| p.join("volumes").is_dir())
}
