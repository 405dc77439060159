//! A stored value-ranges file (`voxray-ranges/<level>.ranges` in an OME-Zarr
//! image voxray wrote, or the cache folder's): `voxray_core::blocks::fuzz_ranges`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::blocks::fuzz_ranges(data);
});
