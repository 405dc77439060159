//! What voxray's tests share (a dev-dependency only; never published):
//!
//! - [`TempDir`]: a fresh folder, removed when dropped;
//! - [`Bin`]: runs the `voxray` binary (tests in voxray-cli pass
//!   `env!("CARGO_BIN_EXE_voxray")`) and checks that it succeeded, or failed
//!   with a message and without a panic;
//! - [`skip`]: prerequisites that may be missing (a GPU adapter, the shared
//!   data, a tool): a test prints why it skips, or fails where the environment
//!   says the prerequisite is required (`VOXRAY_REQUIRE_GPU=1`, ...);
//! - [`images`]: hit pixels, small comparisons, PNG sizes;
//! - [`files`]: the files below a folder, and whether two folders hold the same;
//! - [`golden`]: a set of golden images checked together;
//! - [`timeout`]: a call run on its own thread with a time limit, telling a
//!   result from a panic and a hang;
//! - [`arbitrary`]: proptest strategies for settings, cameras, image sizes and
//!   small volumes, valid and not;
//! - [`robustness`]: the renderers' property over those: an image or an
//!   error in time, never a panic or a hang.

#![warn(missing_docs)]

pub mod arbitrary;
pub mod golden;
pub mod images;
pub mod robustness;
pub mod scenes;
pub mod skip;
pub mod timeout;

pub mod bin;
pub mod files;
mod temp;

pub use bin::{text, Bin};
pub use temp::TempDir;
