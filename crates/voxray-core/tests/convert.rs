//! `voxray convert`'s writers: every volume written in each format and read
//! back gives the same voxels, spacing and orientation (NumPy's .npy has no
//! place for spacing or orientation: there the voxels and their type).

use voxray_core::formats::{self, Format};
use voxray_core::volume::Orientation;
use voxray_core::{Volume, VoxelData};

/// A fresh folder for the test (removed when dropped).
fn dir(test: &str) -> voxray_testkit::TempDir {
    voxray_testkit::TempDir::new(test)
}

/// The output names, one per format `voxray convert` writes.
const OUTPUTS: &[&str] = &["v.nrrd", "v.nii.gz", "v.nii", "v.npy", "v.ome.zarr"];

fn same_geometry(a: &Volume, b: &Volume, what: &str) {
    assert_eq!(a.dims, b.dims, "{what}: dims");
    assert_eq!(a.scalar_type(), b.scalar_type(), "{what}: type");
    assert!(
        a.data.to_le_bytes() == b.data.to_le_bytes(),
        "{what}: voxels differ"
    );
}

fn round_trip(v: &Volume, d: &std::path::Path, what: &str) {
    for out in OUTPUTS {
        let p = d.join(out);
        formats::write(&p, v, &|_, _| {}).unwrap_or_else(|e| panic!("{what} → {out}: {e}"));
        let back = formats::load(&p).unwrap_or_else(|e| panic!("{what} ← {out}: {e}"));
        let w = format!("{what} via {out}");
        same_geometry(v, &back, &w);
        if formats::output_format(&p).unwrap() == Format::Npy {
            continue;
        }
        assert_eq!(back.spacing, v.spacing, "{w}: spacing");
        match (&v.orientation, &back.orientation) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                assert_eq!(a.origin, b.origin, "{w}: origin");
                for k in 0..3 {
                    for c in 0..3 {
                        assert!(
                            (a.directions[k][c] - b.directions[k][c]).abs() < 1e-12,
                            "{w}: directions {:?} vs {:?}",
                            a.directions,
                            b.directions
                        );
                    }
                }
            }
            (a, b) => panic!("{w}: orientation {a:?} became {b:?}"),
        }
    }
}

#[test]
fn every_type_and_an_oblique_orientation_round_trip() {
    let d = dir("types");
    let dims = [5, 4, 3];
    let n = 60;
    let datas = [
        VoxelData::I8(
            (0..n)
                .map(|i| (i as i8).wrapping_mul(37))
                .collect::<Vec<_>>()
                .into(),
        ),
        VoxelData::U8((0..n).map(|i| (i * 7) as u8).collect::<Vec<_>>().into()),
        VoxelData::I16(
            (0..n)
                .map(|i| (i as i16 - 30) * 1000)
                .collect::<Vec<_>>()
                .into(),
        ),
        VoxelData::U16((0..n).map(|i| (i as u16) * 1000).collect::<Vec<_>>().into()),
        VoxelData::I32(
            (0..n)
                .map(|i| (i as i32 - 30) * 100_000)
                .collect::<Vec<_>>()
                .into(),
        ),
        VoxelData::U32(
            (0..n)
                .map(|i| (i as u32) * 70_000_000)
                .collect::<Vec<_>>()
                .into(),
        ),
        VoxelData::F32(
            (0..n)
                .map(|i| (i as f32 * 0.37).sin() * 1e5)
                .collect::<Vec<_>>()
                .into(),
        ),
        VoxelData::F64(
            (0..n)
                .map(|i| (i as f64 * 0.37).cos() / 3.0)
                .collect::<Vec<_>>()
                .into(),
        ),
    ];
    // An oblique, flipped frame with spacings f32 cannot hold exactly.
    let (c, s) = (0.6f64, 0.8f64);
    let oblique = Orientation {
        origin: [-12.345678901, 0.1, 77.7],
        directions: [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, -1.0]],
    };
    for data in datas {
        let ty = data.scalar_type();
        let plain = Volume::new("v", dims, [0.7, 1.1, 2.3], data).unwrap();
        round_trip(&plain, d.root(), &format!("{ty} without orientation"));
        let oriented = plain.clone().with_orientation(oblique).unwrap();
        round_trip(&oriented, d.root(), &format!("{ty} oblique"));
    }
}

#[test]
fn every_shared_volume_round_trips() {
    let Some(shared) = voxray_core::shared_data_dir() else {
        eprintln!("skipped: the shared data (VOXRAY_SHARED_DATA or ../shared/data) is not on this machine");
        return;
    };
    let d = dir("shared");
    let mut files: Vec<_> = std::fs::read_dir(shared.join("volumes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "nrrd"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "the shared volumes are there");
    for f in files {
        let v = formats::load(&f).unwrap();
        round_trip(&v, d.root(), &f.display().to_string());
    }
    // Originals that carry an orientation: NIfTI.
    for name in ["ch2/ch2.nii.gz", "itk_t1/itk_t1.nii.gz"] {
        let v = formats::load(shared.join("originals").join(name)).unwrap();
        assert!(v.orientation.is_some(), "{name} has an orientation");
        round_trip(&v, d.root(), name);
    }
}
