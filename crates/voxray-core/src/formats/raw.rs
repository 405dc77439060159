//! Headerless raw volumes, described by flags.

use crate::error::{Error, Result};
use crate::volume::{ScalarType, Volume, VoxelData};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The layout of a headerless raw file.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSpec {
    /// Voxels along x, y and z.
    pub dims: [u64; 3],
    /// The stored type.
    pub scalar_type: ScalarType,
    /// Distance between voxel centres along x, y and z (default 1).
    pub spacing: [f64; 3],
    /// Multi-byte values are big-endian (default little-endian).
    pub big_endian: bool,
    /// Bytes to skip at the start of the file (a header of another format).
    pub offset: u64,
}

impl RawSpec {
    /// The layout of `dims` voxels of `scalar_type`: unit spacing, little-endian, no offset.
    pub fn new(dims: [u64; 3], scalar_type: ScalarType) -> Self {
        RawSpec {
            dims,
            scalar_type,
            spacing: [1.0; 3],
            big_endian: false,
            offset: 0,
        }
    }
}

/// The checks `read` makes before reading: positive spacing, sizes that
/// fit, and a file of exactly the offset and the voxels. The voxels' bytes.
fn check(path: &Path, spec: &RawSpec) -> Result<usize> {
    if let Some(s) = spec.spacing.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(Error::file(
            path,
            format!("spacing must be positive, got {s}"),
        ));
    }
    let (_, bytes) = super::checked_sizes(path, spec.dims, spec.scalar_type.size())?;
    let (_, len) = super::open_regular(path)?;
    let needed = spec.offset.checked_add(bytes as u64).unwrap_or(u64::MAX);
    let [x, y, z] = spec.dims;
    if len != needed {
        let what = if len < needed {
            "too short"
        } else {
            "too long"
        };
        return Err(Error::file(
            path,
            format!(
                "file is {what}: {x}×{y}×{z} {} voxels after an offset of {} need {needed} bytes, the file has {len}",
                spec.scalar_type.short_name(),
                spec.offset
            ),
        ));
    }
    Ok(bytes)
}

/// Where `read` would find the voxels, for reading them in place.
pub fn layout(path: &Path, spec: &RawSpec) -> Result<super::RawLayout> {
    check(path, spec)?;
    let [x, y, z] = spec.dims;
    Ok(super::RawLayout {
        data: path.to_path_buf(),
        offset: spec.offset,
        scalar_type: spec.scalar_type,
        big_endian: spec.big_endian,
        dims: [x as usize, y as usize, z as usize],
        spacing: spec.spacing,
        orientation: None,
        name: super::volume_name(path),
    })
}

/// Reads a raw file. The file must hold exactly `offset + X·Y·Z·size` bytes:
/// fewer means it is truncated, more means the flags are wrong.
pub fn read(path: impl AsRef<Path>, spec: &RawSpec) -> Result<Volume> {
    let path = path.as_ref();
    let bytes = check(path, spec)?;
    let (mut file, _) = super::open_regular(path)?;
    let [x, y, z] = spec.dims;
    file.seek(SeekFrom::Start(spec.offset))
        .map_err(|e| Error::io(path, e))?;
    let mut buf = vec![0u8; bytes];
    file.read_exact(&mut buf).map_err(|e| Error::io(path, e))?;
    let data = VoxelData::from_byte_vec(spec.scalar_type, buf, spec.big_endian);
    Volume::new(
        super::volume_name(path),
        [x as usize, y as usize, z as usize],
        spec.spacing,
        data,
    )
    .map_err(|e| Error::file(path, e.to_string()))
}
