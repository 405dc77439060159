//! One DICOM file in memory: parsing, the pixel codecs (native, RLE, JPEG,
//! deflate) and the rescale. Every input must give a volume or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::formats::dicom::from_bytes(Path::new("fuzz.dcm"), data.to_vec());
});
