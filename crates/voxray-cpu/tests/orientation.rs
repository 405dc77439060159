//! `--view anterior` and its kin place the camera in patient space: a volume
//! stored with its axes flipped or swapped (and its orientation saying so)
//! renders the same picture as the volume stored plainly, never mirrored.

use voxray_core::volume::Orientation;
use voxray_core::{Camera, Mode, PatientView, RenderSettings, View, Volume, VoxelData};

const N: [usize; 3] = [23, 19, 15];

/// A marker that no flip or turn maps onto itself: a bar along L, a shorter
/// one along P, a blob toward S, each of its own value.
fn marker(i: usize, j: usize, k: usize) -> u8 {
    let (x, y, z) = (i as i32, j as i32, k as i32);
    if (3..=18).contains(&x) && (4..=6).contains(&y) && (4..=6).contains(&z) {
        200
    } else if (3..=5).contains(&x) && (4..=12).contains(&y) && (4..=6).contains(&z) {
        120
    } else if (x - 15).pow(2) + (y - 12).pow(2) + (z - 10).pow(2) <= 9 {
        250
    } else {
        0
    }
}

/// The plain volume: index axes along L, P, S.
fn plain() -> Volume {
    let mut v = Vec::new();
    for k in 0..N[2] {
        for j in 0..N[1] {
            for i in 0..N[0] {
                v.push(marker(i, j, k));
            }
        }
    }
    Volume::new("plain", N, [1.0; 3], VoxelData::U8(v.into()))
        .unwrap()
        .with_orientation(Orientation::default())
        .unwrap()
}

/// The same voxels stored with index axis a along plain axis `perm[a]`,
/// reversed where `flip[a]`, and the orientation that says so.
fn stored(perm: [usize; 3], flip: [bool; 3]) -> Volume {
    let dims = perm.map(|p| N[p]);
    let mut v = Vec::with_capacity(N.iter().product());
    for c in 0..dims[2] {
        for b in 0..dims[1] {
            for a in 0..dims[0] {
                let idx = [a, b, c];
                let mut p = [0usize; 3];
                for axis in 0..3 {
                    let i = idx[axis];
                    p[perm[axis]] = if flip[axis] { dims[axis] - 1 - i } else { i };
                }
                v.push(marker(p[0], p[1], p[2]));
            }
        }
    }
    let mut directions = [[0.0; 3]; 3];
    let mut origin = [0.0; 3];
    for axis in 0..3 {
        directions[axis][perm[axis]] = if flip[axis] { -1.0 } else { 1.0 };
        if flip[axis] {
            origin[perm[axis]] = (dims[axis] - 1) as f64;
        }
    }
    Volume::new("stored", dims, [1.0; 3], VoxelData::U8(v.into()))
        .unwrap()
        .with_orientation(Orientation { origin, directions })
        .unwrap()
}

fn render(v: &Volume, side: PatientView, azimuth: f32, mode: Mode) -> Vec<[f32; 4]> {
    let view = View {
        anatomical: Some(side),
        azimuth,
        elevation: 10.0,
        projection: voxray_core::Projection::Orthographic,
        ..View::default()
    };
    let cam = Camera::for_volume(v, &view, 1.0).unwrap();
    let s = RenderSettings {
        mode,
        window: Some((0.0, 255.0)),
        ..RenderSettings::default()
    };
    voxray_cpu::render(v, &s, &cam, 64, 64)
        .unwrap()
        .image
        .pixels
}

#[test]
fn flipped_and_swapped_storage_renders_the_same_picture() {
    let reference = plain();
    let variants = [
        ([0, 1, 2], [true, false, false]),
        ([0, 1, 2], [false, true, true]),
        ([1, 0, 2], [false, false, false]),
        ([1, 0, 2], [true, false, false]),
        ([2, 0, 1], [false, true, false]),
        ([2, 1, 0], [true, true, true]),
    ];
    for side in PatientView::ALL {
        for mode in [Mode::Mip, Mode::Composite] {
            let want = render(&reference, side, 25.0, mode);
            let lit = want.iter().filter(|p| p[0] > 0.05).count();
            assert!(lit > 100, "{side:?}: the marker must show ({lit} pixels)");
            for (perm, flip) in variants {
                let got = render(&stored(perm, flip), side, 25.0, mode);
                // The same samples up to float rounding of the positions.
                let worst = want
                    .iter()
                    .zip(&got)
                    .map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
                    .fold(0.0, f32::max);
                let off = want
                    .iter()
                    .zip(&got)
                    .filter(|(a, b)| (0..4).any(|c| (a[c] - b[c]).abs() > 2.0 / 255.0))
                    .count();
                assert!(
                    off <= want.len() / 100,
                    "{side:?} {mode:?} perm {perm:?} flip {flip:?}: {off} pixels differ (worst {worst})"
                );
            }
        }
    }
}

#[test]
fn the_sides_are_where_the_patient_has_them() {
    // Seen from above (superior, anterior up), the patient's right is on the
    // image's right, as when looking down at a head; from below (inferior)
    // it is on the left. The short P bar sits at low x, the patient's right.
    let v = plain();
    let column_of_bar_start = |side| {
        let px = render(&v, side, 0.0, Mode::Mip);
        // The shorter P bar sits at the bar's start (x 3..5): find the lit
        // columns of value ~120 (the P bar) and of ~200 (the L bar).
        let mean_col = |target: f32| {
            let cols: Vec<usize> = (0..64 * 64)
                .filter(|&i| (px[i][0] - target / 255.0).abs() < 0.02)
                .map(|i| i % 64)
                .collect();
            cols.iter().sum::<usize>() as f32 / cols.len().max(1) as f32
        };
        (mean_col(120.0), mean_col(200.0))
    };
    let (p_bar, l_bar) = column_of_bar_start(PatientView::Superior);
    assert!(
        p_bar > l_bar,
        "from above, the patient's right (low x) is on the image's right: {p_bar} vs {l_bar}"
    );
    let (p_bar, l_bar) = column_of_bar_start(PatientView::Inferior);
    assert!(
        p_bar < l_bar,
        "from below, on the image's left: {p_bar} vs {l_bar}"
    );
}

/// The same marker written by nibabel (NIfTI: sform, and a qform with a
/// reflection) and pydicom (DICOM series, one written last slice first),
/// stored flipped, swapped and turned (tests/fixtures/make_orientation.py):
/// every variant renders the plain one's picture under the same view.
#[test]
fn nifti_and_dicom_files_stored_flipped_and_turned_render_the_same_picture() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../voxray-core/tests/fixtures/orientation");
    let load = |name: &str| voxray_core::formats::load(dir.join(name)).unwrap();
    let reference = load("plain.nii.gz");
    assert!(reference.orientation.is_some());
    let variants = [
        "flip_i.nii.gz",
        "flip_jk.nii.gz",
        "swap_ij.nii.gz",
        "turn.nii.gz",
        "all.nii.gz",
        "dicom_plain",
        "dicom_flip_i",
        "dicom_swap_ij",
        "dicom_flip_jk",
    ];
    for side in PatientView::ALL {
        let want = render(&reference, side, 20.0, Mode::Mip);
        let lit = want.iter().filter(|p| p[0] > 0.05).count();
        assert!(lit > 100, "{side:?}: the marker must show ({lit} pixels)");
        for name in variants {
            let v = load(name);
            let got = render(&v, side, 20.0, Mode::Mip);
            let off = want
                .iter()
                .zip(&got)
                .filter(|(a, b)| (0..4).any(|c| (a[c] - b[c]).abs() > 2.0 / 255.0))
                .count();
            assert!(
                off <= want.len() / 100,
                "{name} seen from {side:?}: {off} pixels differ from the plain file's picture"
            );
        }
    }
}
