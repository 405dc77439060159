//! Volumes from bytes in memory: what the page opens (a file dropped on it,
//! chosen with its file input, or fetched with `?url=`), where there is no
//! file system. The format is found as `voxray_core::formats::detect` finds
//! it — the first bytes, then the name — and read by the format's in-memory
//! entry point. What needs a second file or a folder (a detached NRRD or
//! MetaImage header, a NIfTI .hdr/.img pair, a DICOM series, OME-Zarr, TIFF
//! slices in a folder) or a layout typed by hand (headerless raw) gets an
//! error saying so. Natively the viewer opens paths, with every reader.

use std::path::Path;
use voxray_core::formats::{self, Format, ReadOptions};
use voxray_core::{Error, Result, Volume};

/// The format of a file named `name` whose bytes are `bytes`: by content
/// first (magic numbers), then by the name's extension.
pub fn detect(name: &str, bytes: &[u8]) -> Result<Format> {
    let path = Path::new(name);
    let magic = &bytes[..bytes.len().min(352)];
    if magic.starts_with(b"NRRD") {
        return Ok(Format::Nrrd);
    }
    if formats::nifti::is_nifti_header(magic) {
        return Ok(Format::Nifti);
    }
    if formats::npy::is_npy(magic) {
        return Ok(Format::Npy);
    }
    if formats::pvm::is_pvm(magic) {
        return Ok(Format::Pvm);
    }
    if magic.starts_with(b"# vtk DataFile") {
        return Ok(Format::VtkLegacy);
    }
    if formats::vtk::looks_like_vti(magic) {
        return Ok(Format::Vti);
    }
    if magic.len() >= 132 && &magic[128..132] == b"DICM" {
        return Ok(Format::Dicom);
    }
    if [b"II*\0", b"MM\0*", b"II+\0", b"MM\0+"]
        .iter()
        .any(|m| magic.starts_with(*m))
    {
        return Ok(Format::Tiff);
    }
    if formats::metaimage::looks_like_metaimage(magic) {
        return Ok(Format::MetaImage);
    }
    let lower = name.to_ascii_lowercase();
    let base = lower.strip_suffix(".gz").unwrap_or(&lower);
    if base.ends_with(".nii") || base.ends_with(".hdr") || base.ends_with(".img") {
        return Ok(Format::Nifti);
    }
    if lower.ends_with(".zarr") || lower.ends_with("zarr.json") || lower.ends_with(".zattrs") {
        return Ok(Format::OmeZarr);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    Ok(match ext.as_str() {
        "nrrd" | "nhdr" => Format::Nrrd,
        "mha" | "mhd" => Format::MetaImage,
        "npy" => Format::Npy,
        "pvm" => Format::Pvm,
        "vtk" => Format::VtkLegacy,
        "vti" => Format::Vti,
        "dcm" | "dicom" | "ima" => Format::Dicom,
        "tif" | "tiff" | "btf" | "tf8" => Format::Tiff,
        "raw" => Format::Raw,
        _ => {
            return Err(Error::file(
                path,
                "unknown volume format (the page reads NRRD .nrrd, NIfTI .nii/.nii.gz, MetaImage .mha, NumPy .npy, VTK .vtk/.vti, PVM .pvm, single DICOM files and TIFF stacks)",
            ))
        }
    })
}

/// Reads the volume in `bytes`, a file named `name`.
pub fn load_bytes(name: &str, bytes: Vec<u8>) -> Result<Volume> {
    let path = Path::new(name);
    let options = ReadOptions::default();
    let format = detect(name, &bytes)?;
    // What lives in a second file, which a page is not given with the first.
    let elsewhere = |e: Error, what: &str| {
        Error::file(
            path,
            format!("{e} ({what}; a page is given one file: use a single-file format)"),
        )
    };
    let lower = name.to_ascii_lowercase();
    match format {
        Format::Nrrd => formats::nrrd::from_bytes(path, bytes).map_err(|e| {
            if lower.ends_with(".nhdr") {
                elsewhere(e, "a detached header's voxels are in the data file it names")
            } else {
                e
            }
        }),
        Format::Nifti => formats::nifti::from_bytes(path, &bytes, &options),
        Format::MetaImage => formats::metaimage::from_bytes(path, &bytes, &options).map_err(|e| {
            if lower.ends_with(".mhd") {
                elsewhere(e, "a .mhd header's voxels are in the data file it names")
            } else {
                e
            }
        }),
        Format::Npy => formats::npy::from_bytes(path, &bytes, &options),
        Format::Pvm => formats::pvm::from_bytes(path, &bytes, &options),
        Format::VtkLegacy => formats::vtk::legacy_from_bytes(path, &bytes, &options),
        Format::Vti => formats::vtk::vti_from_bytes(path, &bytes, &options),
        Format::Dicom => formats::dicom::from_bytes(path, bytes),
        Format::Tiff => formats::tiff::from_bytes(path, &bytes, &options),
        Format::OmeZarr => Err(Error::file(
            path,
            "OME-Zarr is a folder, which a page cannot open: convert it (voxray convert IN.ome.zarr OUT.nrrd) and open the file",
        )),
        Format::Raw => Err(Error::file(
            path,
            "a headerless raw file needs its layout (--dims, --type), which a page cannot ask for: convert it (voxray convert) or give it a header",
        )),
    }
}
