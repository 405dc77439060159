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

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/a")
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn every_fixture_reads_as_its_writer_says() {
    let dir = fixtures();
    let text = std::fs::read_to_string(dir.join("expected.json")).unwrap();
    let cases: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    assert!(cases.len() >= 50, "expected.json lists {} fixtures", cases.len());
    let mut failures = Vec::new();
    for c in &cases {
        let file = c["file"].as_str().unwrap();
        let options = formats::ReadOptions {
            channel: c["options"]["channel"].as_u64().map(|v| v as usize),
            time: c["options"]["time"].as_u64().map(|v| v as usize),
            ..Default::default()
        };
        let v = match formats::load_with(dir.join(file), &options, &|_, _| {}) {
            Ok(v) => v,
            Err(e) => {
                failures.push(format!("{file}: {e}"));
                continue;
            }
        };
        let dims: Vec<usize> = c["dims"].as_array().unwrap().iter().map(|d| d.as_u64().unwrap() as usize).collect();
        if v.dims[..] != dims[..] {
            failures.push(format!("{file}: dims {:?}, expected {dims:?}", v.dims));
        }
        if v.scalar_type().nrrd_name() != c["type"].as_str().unwrap() {
            failures.push(format!("{file}: type {}, expected {}", v.scalar_type(), c["type"]));
        }
        if sha(&v.data.to_le_bytes()) != c["sha256"].as_str().unwrap() {
            failures.push(format!("{file}: voxels differ"));
        }
        let spacing: Vec<f64> = c["spacing"].as_array().unwrap().iter().map(|s| s.as_f64().unwrap()).collect();
        if (0..3).any(|a| !close(v.spacing[a], spacing[a], 1e-6)) {
            failures.push(format!("{file}: spacing {:?}, expected {spacing:?}", v.spacing));
        }
        match (&v.orientation, c["orientation"].is_null()) {
            (None, true) => {}
            (Some(o), true) => failures.push(format!("{file}: orientation {o:?}, expected none")),
            (None, false) => failures.push(format!("{file}: no orientation, expected {}", c["orientation"])),
            (Some(o), false) => {
                let want = &c["orientation"];
                let origin: Vec<f64> = want["origin"].as_array().unwrap().iter().map(|s| s.as_f64().unwrap()).collect();
                let ok_origin = (0..3).all(|a| close(o.origin[a], origin[a], 1e-5));
                let ok_dirs = (0..3).all(|i| {
                    (0..3).all(|r| close(o.directions[i][r], want["directions"][i][r].as_f64().unwrap(), 1e-5))
                });
                if !(ok_origin && ok_dirs) {
                    failures.push(format!("{file}: orientation {o:?}, expected {want}"));
                }
            }
        }
        let stem = file.split('.').next().unwrap();
        if v.name != stem {
            failures.push(format!("{file}: name '{}', expected '{stem}'", v.name));
        }
    }
    assert!(failures.is_empty(), "{} of {} fixtures failed:\n  {}", failures.len(), cases.len(), failures.join("\n  "));
}
