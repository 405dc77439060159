//! Errors. Every error that comes from a file names the file, so a user who
//! passed ten paths knows which one is bad and why.

use std::path::{Path, PathBuf};

/// What can go wrong in voxray: a bad input file, an unusable setting, or a
/// cancelled render.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A problem with one input file: it could not be opened, or its contents
    /// are not what its header (or the flags) promise.
    #[error("{}: {message}", path.display())]
    File {
        /// The file, as the caller named it.
        path: PathBuf,
        /// What is wrong with it, in words the user can act on.
        message: String,
    },
    /// A setting or argument that cannot be used (bad window, zero step, ...).
    #[error("{0}")]
    Invalid(String),
    /// The caller asked a render to stop (`Renderer::render_cancellable`).
    #[error("the render was cancelled")]
    Cancelled,
}

impl Error {
    /// An error in the file at `path`, with what is wrong with it.
    pub fn file(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::File {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }
    /// An unusable setting or argument, with the message to show the user.
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::Invalid(message.into())
    }
    /// Wraps an I/O error with the file it happened on, in words a user can act on.
    pub fn io(path: impl AsRef<Path>, err: std::io::Error) -> Self {
        let message = match err.kind() {
            std::io::ErrorKind::NotFound => "no such file".to_string(),
            std::io::ErrorKind::PermissionDenied => "permission denied".to_string(),
            _ => err.to_string(),
        };
        Error::file(path, message)
    }
}

/// `std::result::Result` with voxray's `Error`.
pub type Result<T> = std::result::Result<T, Error>;
