//! Zarr metadata JSON (v2 `.zarray`, v3 `zarr.json`, OME multiscales) and one
//! chunk decoded with it. Input: a little-endian u16 length, that many bytes
//! of JSON, then the chunk (`voxray_core::formats::zarr::fuzz_input`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::formats::zarr::fuzz_input(data);
});
