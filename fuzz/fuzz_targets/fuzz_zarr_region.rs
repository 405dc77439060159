//! A box of voxels read from a Zarr array (what the bricked renderers read
//! OME-Zarr through): `.zarray` JSON, the box, and chunk 0, written to a
//! folder and read back (`voxray_core::formats::zarr::fuzz_region`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::formats::zarr::fuzz_region(data);
});
