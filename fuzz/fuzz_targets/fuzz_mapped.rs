//! A raw NRRD, NIfTI or MetaImage file read in place through a memory map
//! (`voxray_core::mapped::fuzz_mapped`): its layout worked out from the
//! header and checked against the file, every plane read.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = voxray_core::mapped::fuzz_mapped(data);
});
