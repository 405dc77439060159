//! Feeds arbitrary bytes to the vti reader's in-memory entry point: it must
//! return Ok or Err, never panic, hang or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use voxray_core::formats::{self, ReadOptions};

fuzz_target!(|data: &[u8]| {
    // A path in no folder: detached data files named by the bytes are not found.
    let path = Path::new("/nonexistent-voxray-fuzz/input.vti");
    for options in [
        ReadOptions::default(),
        ReadOptions {
            channel: Some(1),
            time: Some(1),
            ..Default::default()
        },
    ] {
        let _ = formats::vtk::vti_from_bytes(path, data, &options);
    }
});
