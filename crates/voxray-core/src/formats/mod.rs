//! Readers. Every reader checks the sizes a header declares against the bytes
//! the file really holds *before* it allocates for them, and names the file
//! and the problem in its error.

pub mod nrrd;
pub mod raw;

use crate::error::{Error, Result};
use crate::volume::Volume;
use std::io::Read;
use std::path::Path;

pub use raw::RawSpec;

/// Opens a volume file, choosing the reader by extension, then by content.
pub fn load(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "nrrd" | "nhdr" => nrrd::read(path),
        "raw" => Err(Error::file(
            path,
            "a headerless raw file: give its layout with --dims X,Y,Z --type TYPE (and --spacing, --endian, --offset as needed)",
        )),
        _ => {
            let mut magic = [0u8; 8];
            let n = std::fs::File::open(path)
                .and_then(|mut f| f.read(&mut magic))
                .map_err(|e| Error::io(path, e))?;
            if magic[..n].starts_with(b"NRRD") {
                nrrd::read(path)
            } else {
                Err(Error::file(
                    path,
                    "unknown volume format (voxray reads NRRD .nrrd/.nhdr, and headerless raw with --dims and --type)",
                ))
            }
        }
    }
}

/// The name a volume gets from its file: the stem without `.nrrd`, `.raw`, ...
pub(crate) fn volume_name(path: &Path) -> String {
    path.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("volume")
        .to_string()
}

/// Checks that `dims` are all positive and that their product, times the
/// voxel size, fits in memory arithmetic; returns (voxel count, byte count).
pub(crate) fn checked_sizes(
    path: &Path,
    dims: [u64; 3],
    voxel_size: usize,
) -> Result<(usize, usize)> {
    if dims.iter().any(|&d| d == 0) {
        return Err(Error::file(
            path,
            format!(
                "sizes must be positive, got {} {} {}",
                dims[0], dims[1], dims[2]
            ),
        ));
    }
    let overflow = || {
        Error::file(
            path,
            format!(
                "sizes {} × {} × {} are too large (the voxel count overflows)",
                dims[0], dims[1], dims[2]
            ),
        )
    };
    let count = dims[0]
        .checked_mul(dims[1])
        .and_then(|n| n.checked_mul(dims[2]))
        .ok_or_else(overflow)?;
    let bytes = count.checked_mul(voxel_size as u64).ok_or_else(overflow)?;
    if bytes > isize::MAX as u64 {
        return Err(overflow());
    }
    if let Some(&d) = dims.iter().find(|&&d| d > crate::volume::MAX_AXIS as u64) {
        return Err(Error::file(
            path,
            format!(
                "sizes {} × {} × {}: an axis of {d} voxels is longer than voxray handles ({})",
                dims[0],
                dims[1],
                dims[2],
                crate::volume::MAX_AXIS
            ),
        ));
    }
    Ok((count as usize, bytes as usize))
}

/// Opens a file to read voxels from: a regular file (not a folder, a device
/// such as `/dev/zero`, a pipe or a socket, whose length says nothing about
/// what reading it would give). Returns it with its length.
pub(crate) fn open_regular(path: &Path) -> Result<(std::fs::File, u64)> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Err(Error::file(path, "is a folder, not a data file"));
    }
    if !meta.is_file() {
        return Err(Error::file(
            path,
            "is not a regular file (a device, pipe or socket): voxray reads volumes from files only",
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok((file, meta.len()))
}
