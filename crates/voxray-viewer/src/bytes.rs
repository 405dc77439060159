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
/// first (magic numbers), then by the name's extension, as
/// `formats::detect` finds it for a path.
pub fn detect(name: &str, bytes: &[u8]) -> Result<Format> {
    // A folder dropped on a page arrives as an entry of its name (when it
    // can be read at all): an OME-Zarr store is one.
    if name
        .trim_end_matches('/')
        .to_ascii_lowercase()
        .ends_with(".zarr")
    {
        return Ok(Format::OmeZarr);
    }
    formats::detect_bytes(Path::new(name), bytes).map_err(|_| {
        Error::file(
            Path::new(name),
            "unknown volume format (the page reads NRRD .nrrd, NIfTI .nii/.nii.gz, MetaImage .mha, NumPy .npy, VTK .vtk/.vti, PVM .pvm, single DICOM files and TIFF stacks)",
        )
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
        Format::Nifti => formats::nifti::from_bytes(path, &bytes, &options).map_err(|e| {
            let base = lower.strip_suffix(".gz").unwrap_or(&lower);
            if base.ends_with(".hdr") || base.ends_with(".img") {
                elsewhere(e, "a NIfTI .hdr/.img pair is two files")
            } else {
                e
            }
        }),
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
        Format::Dicom => formats::dicom::from_bytes(path, bytes).and_then(|v| {
            if v.dims[2] < 2 {
                Err(Error::file(
                    path,
                    "is one DICOM slice: a series is a folder of files, which a page cannot open (open an enhanced multi-frame file, or convert the folder: voxray convert SERIES/ OUT.nrrd)",
                ))
            } else {
                Ok(v)
            }
        }),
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

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &[u8] = include_bytes!("../../voxray-core/data/lobster.nrrd");

    #[test]
    fn reads_the_sample_by_its_bytes_whatever_its_name() {
        for name in ["lobster.nrrd", "no-extension", "misnamed.npy"] {
            let v = load_bytes(name, SAMPLE.to_vec()).unwrap();
            assert_eq!(v.dims, [301, 324, 56], "{name}");
        }
    }

    #[test]
    fn what_a_page_cannot_open_says_so() {
        let err =
            |name: &str, bytes: &[u8]| load_bytes(name, bytes.to_vec()).unwrap_err().to_string();
        assert!(err("junk.bin", b"hello").contains("unknown volume format"));
        assert!(err("v.raw", &[0u8; 64]).contains("headerless raw"));
        assert!(err("cells.zarr", b"{}").contains("OME-Zarr is a folder"));
        let nhdr = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: v.raw\n\n";
        let e = err("v.nhdr", nhdr);
        assert!(e.contains("a page is given one file"), "{e}");
        // A truncated file is an error naming it, not a panic.
        let e = err("cut.nrrd", &SAMPLE[..SAMPLE.len() / 2]);
        assert!(e.contains("cut.nrrd"), "{e}");
    }
}
