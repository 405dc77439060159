//! One TIFF file in memory: pages, ImageJ and OME-XML descriptions, the
//! checks of strips and tiles against the file, and decoding.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use voxray_core::formats::ReadOptions;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::formats::tiff::from_bytes(Path::new("fuzz.tif"), data, &ReadOptions::default());
});
