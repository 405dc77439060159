//! Readers. Every reader checks the sizes a header declares against the bytes
//! the file really holds *before* it allocates for them, and names the file
//! and the problem in its error.

pub(crate) mod common;
#[cfg(feature = "dicom")]
pub mod dicom;
pub mod metaimage;
pub mod nifti;
pub mod npy;
pub mod nrrd;
pub mod pvm;
pub mod raw;
#[cfg(feature = "tiff")]
pub mod tiff;
pub mod vtk;
#[cfg(feature = "zarr")]
pub mod zarr;

use crate::error::{Error, Result};
use crate::volume::Volume;
use std::io::Read;
use std::path::Path;

pub use raw::RawSpec;

/// What the user chose beyond the file: the flags every command shares
/// (`--series`, `--level`, `--channel`, `--time`, and the raw layout).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// DICOM: the SeriesInstanceUID to open (default: the series with the most slices).
    pub series: Option<String>,
    /// OME-Zarr: the resolution level (default 0, the finest).
    pub level: Option<usize>,
    /// OME-Zarr, TIFF hyperstacks, NRRD/NIfTI with a channel axis: the channel (default 0 where there is one).
    pub channel: Option<usize>,
    /// OME-Zarr and other time series: the time point (default 0).
    pub time: Option<usize>,
    /// A headerless raw file's layout (then no format is detected).
    pub raw: Option<RawSpec>,
}

/// Called as a reader makes progress: (done, total) in the reader's units
/// (bytes or slices), total 0 when unknown. The CLI draws a bar from it, the
/// viewer a progress line.
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// The formats voxray reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// NRRD (`.nrrd`, or a `.nhdr` header beside its data).
    Nrrd,
    /// NIfTI-1 and NIfTI-2 (`.nii`, `.nii.gz`, `.hdr`/`.img` pairs).
    Nifti,
    /// MetaImage (`.mha`, or a `.mhd` header beside its data).
    MetaImage,
    /// A DICOM series (a folder of slices, or `.dcm` / `.ima` files).
    Dicom,
    /// A TIFF stack (`.tif`, `.tiff`, BigTIFF).
    Tiff,
    /// Legacy `.vtk` STRUCTURED_POINTS.
    VtkLegacy,
    /// XML ImageData `.vti`.
    Vti,
    /// PVM (`.pvm`, V^3's format, DDS-compressed or not).
    Pvm,
    /// A NumPy array (`.npy`).
    Npy,
    /// OME-Zarr (a folder with `.zattrs`, `.zgroup` or `zarr.json`).
    OmeZarr,
    /// A headerless raw file, its layout given by the flags (`RawSpec`).
    Raw,
}

impl Format {
    /// The format's name as messages print it ("NRRD", "OME-Zarr", ...).
    pub fn name(self) -> &'static str {
        match self {
            Format::Nrrd => "NRRD",
            Format::Nifti => "NIfTI",
            Format::MetaImage => "MetaImage",
            Format::Dicom => "DICOM",
            Format::Tiff => "TIFF",
            Format::VtkLegacy => "VTK legacy",
            Format::Vti => "VTK ImageData",
            Format::Pvm => "PVM",
            Format::Npy => "NumPy",
            Format::OmeZarr => "OME-Zarr",
            Format::Raw => "raw",
        }
    }
}

/// Opens a volume file (or folder) with the default options.
pub fn load(path: impl AsRef<Path>) -> Result<Volume> {
    load_with(path, &ReadOptions::default(), &|_, _| {})
}

/// Opens a volume file or folder: the format is picked by content first,
/// then by extension (`detect`).
pub fn load_with(
    path: impl AsRef<Path>,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let path = path.as_ref();
    if let Some(spec) = &options.raw {
        return raw::read(path, spec);
    }
    match detect(path)? {
        Format::Nrrd => nrrd::read_with(path, options, progress),
        Format::Nifti => nifti::read(path, options, progress),
        Format::MetaImage => metaimage::read(path, options, progress),
        Format::Npy => npy::read(path, options, progress),
        Format::Pvm => pvm::read(path, options, progress),
        Format::VtkLegacy => vtk::read_legacy(path, options, progress),
        Format::Vti => vtk::read_vti(path, options, progress),
        #[cfg(feature = "dicom")]
        Format::Dicom => dicom::read(path, options, progress),
        #[cfg(feature = "tiff")]
        Format::Tiff => tiff::read(path, options, progress),
        #[cfg(feature = "zarr")]
        Format::OmeZarr => zarr::read(path, options, progress),
        Format::Raw => Err(Error::file(
            path,
            "a headerless raw file: give its layout with --dims X,Y,Z --type TYPE (and --spacing, --endian, --offset as needed)",
        )),
        // Reached only in a build without one of the format features.
        #[allow(unreachable_patterns)]
        other => Err(Error::file(
            path,
            format!(
                "{} files are not supported by this build of voxray (its '{}' feature is off)",
                other.name(),
                other.name().to_ascii_lowercase()
            ),
        )),
    }
}

/// Which reader a path needs: by its first bytes (magic numbers), then by
/// its extension; a folder by what it holds.
pub fn detect(path: &Path) -> Result<Format> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        if path.join("zarr.json").is_file()
            || path.join(".zattrs").is_file()
            || path.join(".zgroup").is_file()
            || path.join(".zarray").is_file()
        {
            return Ok(Format::OmeZarr);
        }
        if let Some(format) = detect_folder(path)? {
            return Ok(format);
        }
        return Err(Error::file(
            path,
            "is a folder, and holds no volume voxray recognises (a DICOM series, TIFF slices or OME-Zarr)",
        ));
    }
    // The first bytes: enough for a NIfTI-1 header's magic at byte 344.
    let mut magic = Vec::with_capacity(DETECT_BYTES);
    std::fs::File::open(path)
        .and_then(|f| f.take(DETECT_BYTES as u64).read_to_end(&mut magic))
        .map_err(|e| Error::io(path, e))?;
    detect_bytes(path, &magic)
}

/// How many first bytes `detect_bytes` looks at (a NIfTI-1 header's magic is at byte 344).
pub const DETECT_BYTES: usize = 352;

/// Which reader a file named `path` whose first bytes are `magic` needs (`detect` for a file whose bytes are
/// in memory, as in a web page): by the bytes first, then by the name.
pub fn detect_bytes(path: &Path, magic: &[u8]) -> Result<Format> {
    let magic = &magic[..magic.len().min(DETECT_BYTES)];
    if magic.starts_with(b"NRRD") {
        return Ok(Format::Nrrd);
    }
    if nifti::is_nifti_header(magic) {
        return Ok(Format::Nifti);
    }
    if npy::is_npy(magic) {
        return Ok(Format::Npy);
    }
    if pvm::is_pvm(magic) {
        return Ok(Format::Pvm);
    }
    if magic.starts_with(b"# vtk DataFile") {
        return Ok(Format::VtkLegacy);
    }
    if vtk::looks_like_vti(magic) {
        return Ok(Format::Vti);
    }
    if magic.len() >= 132 && &magic[128..132] == b"DICM" {
        return Ok(Format::Dicom);
    }
    if is_tiff_magic(magic) {
        return Ok(Format::Tiff);
    }
    if metaimage::looks_like_metaimage(magic) {
        return Ok(Format::MetaImage);
    }
    let name = path
        .file_name()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if matches!(
        name.as_str(),
        "zarr.json" | ".zattrs" | ".zgroup" | ".zarray"
    ) {
        return Ok(Format::OmeZarr);
    }
    let base = name.strip_suffix(".gz").unwrap_or(&name);
    if base.ends_with(".nii") || base.ends_with(".hdr") || base.ends_with(".img") {
        return Ok(Format::Nifti);
    }
    match ext.as_str() {
        "nrrd" | "nhdr" => Ok(Format::Nrrd),
        "mha" | "mhd" => Ok(Format::MetaImage),
        "npy" => Ok(Format::Npy),
        "pvm" => Ok(Format::Pvm),
        "vtk" => Ok(Format::VtkLegacy),
        "vti" => Ok(Format::Vti),
        "dcm" | "dicom" | "ima" => Ok(Format::Dicom),
        "tif" | "tiff" | "btf" | "tf8" => Ok(Format::Tiff),
        "raw" => Ok(Format::Raw),
        _ => Err(Error::file(
            path,
            "unknown volume format (voxray reads NRRD .nrrd/.nhdr, NIfTI .nii/.nii.gz/.hdr+.img, MetaImage .mha/.mhd, NumPy .npy, VTK .vtk/.vti, PVM .pvm, DICOM series, TIFF stacks, OME-Zarr, and headerless raw with --dims and --type)",
        )),
    }
}

/// Writes `volume` in the format `path`'s extension names: `.nrrd` (gzip,
/// with its orientation), `.nii` / `.nii.gz` (with an sform), `.npy`
/// (indexed z, y, x) or `.ome.zarr` (OME-Zarr 0.4 with a pyramid).
pub fn write(path: impl AsRef<Path>, volume: &Volume, progress: Progress) -> Result<()> {
    let path = path.as_ref();
    let _ = progress;
    match output_format(path)? {
        Format::Nrrd => nrrd::write(path, volume, true),
        Format::Nifti => nifti::write(path, volume),
        Format::Npy => npy::write(path, volume),
        #[cfg(feature = "zarr")]
        Format::OmeZarr => zarr::write(path, volume, &zarr::WriteOptions::default()),
        #[allow(unreachable_patterns)]
        other => Err(Error::file(
            path,
            format!("this build of voxray does not write {}", other.name()),
        )),
    }
}

/// Writes `header` then the voxels' little-endian bytes to `path`, the
/// voxels gzip-compressed at `gzip`'s level where given (the header too when
/// `whole_file_gzip`, as `.nii.gz` is; NRRD's stays text), streaming: the file is made beside
/// `path` and renamed onto it when complete, so a failed write leaves no
/// half file and the volume is never copied whole.
pub(crate) fn write_voxels(
    path: &Path,
    header: &[u8],
    data: &crate::volume::VoxelData,
    gzip: Option<flate2::Compression>,
    whole_file_gzip: bool,
) -> Result<()> {
    use std::io::Write;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let part = path.with_file_name(format!(".{name}.part{}", std::process::id()));
    let written = (|| -> std::io::Result<()> {
        let file = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&part)?);
        match gzip {
            Some(level) => {
                let mut file = file;
                if !whole_file_gzip {
                    file.write_all(header)?;
                }
                let mut enc = flate2::write::GzEncoder::new(file, level);
                if whole_file_gzip {
                    enc.write_all(header)?;
                }
                data.write_le_to(&mut enc)?;
                enc.finish()?
                    .into_inner()
                    .map_err(|e| e.into_error())?
                    .sync_all()
            }
            None => {
                let mut file = file;
                file.write_all(header)?;
                data.write_le_to(&mut file)?;
                file.into_inner().map_err(|e| e.into_error())?.sync_all()
            }
        }
    })()
    .and_then(|()| std::fs::rename(&part, path));
    written.map_err(|e| {
        let _ = std::fs::remove_file(&part);
        Error::io(path, e)
    })
}

/// The format a path's extension asks to write.
pub fn output_format(path: &Path) -> Result<Format> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let ends = |e: &str| name.ends_with(e);
    Ok(if ends(".nrrd") {
        Format::Nrrd
    } else if ends(".nii") || ends(".nii.gz") {
        Format::Nifti
    } else if ends(".npy") {
        Format::Npy
    } else if ends(".ome.zarr") || ends(".zarr") {
        Format::OmeZarr
    } else {
        return Err(Error::file(
            path,
            "the output's extension names no format voxray writes (.nrrd, .nii.gz, .nii, .npy, .ome.zarr)",
        ));
    })
}

/// TIFF's byte-order marks and version: classic "II*\0" / "MM\0*", BigTIFF "II+\0" / "MM\0+".
fn is_tiff_magic(magic: &[u8]) -> bool {
    magic.starts_with(b"II*\0")
        || magic.starts_with(b"MM\0*")
        || magic.starts_with(b"II+\0")
        || magic.starts_with(b"MM\0+")
}

/// A folder of DICOM files (a series) or of TIFF files (a stack of slices):
/// the first file that starts like either decides. Only the first bytes of
/// each file are read, so a folder of many other files costs little.
fn detect_folder(path: &Path) -> Result<Option<Format>> {
    let mut tiff = false;
    for entry in std::fs::read_dir(path).map_err(|e| Error::io(path, e))? {
        let Ok(entry) = entry else { continue };
        let p = entry.path();
        if !entry.file_type().map(|t| t.is_file()).unwrap_or(false) && !p.is_file() {
            continue;
        }
        let mut magic = Vec::with_capacity(132);
        if std::fs::File::open(&p)
            .and_then(|f| f.take(132).read_to_end(&mut magic))
            .is_err()
        {
            continue;
        }
        if magic.len() >= 132 && &magic[128..132] == b"DICM" {
            return Ok(Some(Format::Dicom));
        }
        tiff |= is_tiff_magic(&magic);
    }
    Ok(tiff.then_some(Format::Tiff))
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

/// Where a file's voxels lie uncompressed, one contiguous block (x fastest),
/// so that a box of them can be read in place (`bricks::MappedSource`)
/// instead of the whole file: what the header says, checked against the
/// file's length, and the grid and placement the reader would give.
#[derive(Clone, Debug, PartialEq)]
pub struct RawLayout {
    /// The file holding the voxels (the header's own, or its data file).
    pub data: std::path::PathBuf,
    /// Where the first voxel starts in it.
    pub offset: u64,
    /// The stored type.
    pub scalar_type: crate::ScalarType,
    /// The voxels' byte order.
    pub big_endian: bool,
    /// Voxels per axis.
    pub dims: [usize; 3],
    /// Voxel spacing per axis.
    pub spacing: [f64; 3],
    /// The placement in patient space, as the reader gives it.
    pub orientation: Option<crate::volume::Orientation>,
    /// The volume's name, as the reader gives it.
    pub name: String,
}

/// The uncompressed layout of an NRRD (raw encoding), NIfTI (`.nii`,
/// `.hdr`/`.img`, unscaled) or MetaImage (binary, uncompressed, one data
/// file) volume, or of a headerless raw file whose layout the options give;
/// None for any other file, or one whose voxels are
/// compressed, scaled, ASCII, split over files or one of several channels
/// or time points, or when the options pick a series, level, channel or
/// time point (those are read whole). A bad header is an error, as the
/// reader's.
pub fn raw_layout(path: &Path, options: &ReadOptions) -> Result<Option<RawLayout>> {
    if let Some(spec) = &options.raw {
        return raw::layout(path, spec).map(Some);
    }
    // Choices that pick part of a file are the readers' (with their errors).
    let picks = options.series.is_some()
        || options.level.is_some()
        || options.channel.is_some()
        || options.time.is_some();
    if picks
        || std::fs::metadata(path)
            .map_err(|e| Error::io(path, e))?
            .is_dir()
    {
        return Ok(None);
    }
    let layout = match detect(path)? {
        Format::Nrrd => nrrd::raw_layout(path, options)?,
        Format::Nifti => nifti::raw_layout(path, options)?,
        Format::MetaImage => metaimage::raw_layout(path)?,
        _ => None,
    };
    if let Some(l) = &layout {
        let bytes = l
            .dims
            .iter()
            .try_fold(l.scalar_type.size() as u64, |a, &d| a.checked_mul(d as u64));
        let len = std::fs::metadata(&l.data)
            .map_err(|e| Error::io(&l.data, e))?
            .len();
        match bytes.and_then(|b| b.checked_add(l.offset)) {
            Some(end) if end <= len => {}
            _ => {
                return Err(Error::file(
                    &l.data,
                    format!(
                        "data is truncated: {}×{}×{} {} voxels from byte {} need more than its {len} bytes",
                        l.dims[0], l.dims[1], l.dims[2], l.scalar_type, l.offset
                    ),
                ))
            }
        }
    }
    Ok(layout)
}
