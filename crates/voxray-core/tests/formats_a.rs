//! Readers of NIfTI, MetaImage, NRRD's additions, NumPy, VTK and PVM.

use sha2::{Digest, Sha256};
use std::path::PathBuf;
use voxray_core::formats;

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn shared(name: &str, file: &str) -> Option<(PathBuf, serde_json::Value)> {
    let Some(dir) = voxray_core::shared_data_dir() else {
        println!("skipping {name}: shared data not found (set VOXRAY_SHARED_DATA)");
        return None;
    };
    let d = dir.join("originals").join(name);
    let info = serde_json::from_str(&std::fs::read_to_string(d.join("info.json")).ok()?).ok()?;
    Some((d.join(file), info))
}

#[test]
fn shared_originals_match_their_checksums() {
    for (name, file) in [
        ("ch2", "ch2.nii.gz"),
        ("itk_t1", "itk_t1.nii.gz"),
        ("headmr", "headmr.mhd"),
        ("lobster", "lobster.pvm"),
        ("bucky", "bucky.pvm"),
    ] {
        let Some((path, info)) = shared(name, file) else { return };
        let v = formats::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(sha(&v.data.to_le_bytes()), info["voxels_sha256"].as_str().unwrap(), "{name} voxels");
        println!("{name}: {:?} {:?} {:?} {:?}", v.dims, v.spacing, v.orientation, v.notes);
    }
}
