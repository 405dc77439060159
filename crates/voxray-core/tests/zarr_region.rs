//! `ZarrImage::read_box`, what the bricked renderers read OME-Zarr through:
//! any box of any level equals the same box cut from the whole level, for
//! chunk sizes that do and do not divide the grid, every codec the writer
//! has, and a box past the level's end is refused naming the folder.

use voxray_core::formats::zarr::{self, Compression, WriteOptions, ZarrImage};
use voxray_core::{Volume, VoxelData};

fn cut(v: &Volume, o: [usize; 3], s: [usize; 3]) -> Vec<u16> {
    let VoxelData::U16(d) = &v.data else {
        panic!("u16")
    };
    let mut out = Vec::new();
    for z in o[2]..o[2] + s[2] {
        for y in o[1]..o[1] + s[1] {
            let row = (z * v.dims[1] + y) * v.dims[0];
            out.extend_from_slice(&d[row + o[0]..row + o[0] + s[0]]);
        }
    }
    out
}

#[test]
fn any_box_of_any_level_is_the_box_of_the_whole_level() {
    let dims = [23, 17, 30];
    let data: Vec<u16> = (0..dims[0] * dims[1] * dims[2])
        .map(|i| (i * 7919 % 65521) as u16)
        .collect();
    let volume = Volume::new("boxes", dims, [1.0, 0.5, 2.0], VoxelData::U16(data.into())).unwrap();
    let dir = std::env::temp_dir().join(format!("voxray-zarr-region-{}", std::process::id()));
    for (chunk, compression) in [
        (8, Compression::Zstd),
        (5, Compression::Blosc),
        (64, Compression::None),
    ] {
        let _ = std::fs::remove_dir_all(&dir);
        zarr::write(
            &dir,
            &volume,
            &WriteOptions {
                chunk,
                compression,
                coarsest: 4,
            },
        )
        .unwrap();
        let image = ZarrImage::open(&dir, &Default::default()).unwrap();
        assert!(image.level_count() >= 3);
        assert_eq!(image.statistics().map(|s| s.0), Some(volume.value_range()));
        let mut seed = 17u64;
        let mut next = |n: usize| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as usize % n
        };
        for l in 0..image.level_count() {
            let whole = zarr::read(
                &dir,
                &voxray_core::formats::ReadOptions {
                    level: Some(l),
                    ..Default::default()
                },
                &|_, _| {},
            )
            .unwrap();
            let d = image.dims(l);
            assert_eq!(whole.dims, d);
            for _ in 0..20 {
                let o = [next(d[0]), next(d[1]), next(d[2])];
                let s = [
                    1 + next(d[0] - o[0]),
                    1 + next(d[1] - o[1]),
                    1 + next(d[2] - o[2]),
                ];
                let VoxelData::U16(got) = image.read_box(l, o, s).unwrap() else {
                    panic!("u16")
                };
                assert_eq!(
                    &got[..],
                    &cut(&whole, o, s)[..],
                    "level {l} box {o:?} {s:?} chunk {chunk}"
                );
            }
            let e = image
                .read_box(l, [d[0] - 1, 0, 0], [2, 1, 1])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("does not lie inside") && e.contains("voxray-zarr-region"),
                "{e}"
            );
            assert!(
                image.read_box(l, [0, 0, 0], [0, 1, 1]).is_err(),
                "an empty box"
            );
        }
        assert!(image.read_box(image.level_count(), [0; 3], [1; 3]).is_err());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The fuzzer's region entry point reads a box from a real array's metadata
/// and chunk 0 (and inside chunk 0 it is that chunk's voxels), and refuses
/// what does not fit, without panicking.
#[test]
fn the_region_fuzz_entry_point_reads_and_refuses() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/b/zarr/v2_none.zarr/0");
    let meta = std::fs::read(dir.join(".zarray")).unwrap();
    // Any chunk of this uncompressed array stands in for chunk 0 (chunk 0 itself is missing: all fill).
    let chunk = std::fs::read(dir.join("0/0/1")).unwrap();
    let input = |o: [u16; 3], s: [u16; 3], chunk: &[u8]| {
        let mut v = (meta.len() as u16).to_le_bytes().to_vec();
        v.extend_from_slice(&meta);
        for x in o.iter().chain(&s) {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v.extend_from_slice(chunk);
        v
    };
    // Shape z 6, y 10, x 12; chunks 4, 4, 5: a 5×4×3 box at the origin lies in chunk 0.
    assert_eq!(
        zarr::fuzz_region(&input([0, 0, 0], [5, 4, 3], &chunk)).unwrap(),
        60
    );
    // Across chunks (the others are missing: the fill value).
    assert_eq!(
        zarr::fuzz_region(&input([3, 2, 1], [9, 8, 5], &chunk)).unwrap(),
        360
    );
    assert!(
        zarr::fuzz_region(&input([11, 0, 0], [2, 1, 1], &chunk)).is_err(),
        "past the end"
    );
    assert!(
        zarr::fuzz_region(&input([0, 0, 0], [5, 4, 3], &chunk[..7])).is_err(),
        "a short chunk"
    );
    assert!(zarr::fuzz_region(&[1, 0, 9]).is_err());
}

use voxray_testkit::files::files_under as files;

/// `write_planes` (plane by plane, never the volume whole) writes the files
/// `write` writes for the same volume: every level, chunk and attribute,
/// odd and even sizes, a single plane, and each codec.
#[test]
fn writing_plane_by_plane_gives_the_same_files() {
    let root = std::env::temp_dir().join(format!("voxray-zarr-planes-{}", std::process::id()));
    for (dims, chunk, compression) in [
        ([23, 17, 30], 8, Compression::Zstd),
        ([40, 33, 1], 16, Compression::None),
        ([9, 64, 21], 5, Compression::Blosc),
    ] {
        let n = dims[0] * dims[1] * dims[2];
        let data: Vec<u8> = (0..n)
            .map(|i| ((i * 2654435761) >> 7) as u8 & 0xF7)
            .collect();
        let volume = Volume::new(
            "planes",
            dims,
            [0.7, 1.0, 2.5],
            VoxelData::U8(data.clone().into()),
        )
        .unwrap();
        let options = WriteOptions {
            chunk,
            compression,
            coarsest: 3,
        };
        let (a, b) = (root.join("whole"), root.join("planes"));
        let _ = std::fs::remove_dir_all(&root);
        zarr::write(&a, &volume, &options).unwrap();
        let plane = dims[0] * dims[1];
        zarr::write_planes(
            &b,
            "planes",
            dims,
            [0.7, 1.0, 2.5],
            &options,
            &mut |z, out| {
                out.copy_from_slice(&data[z * plane..(z + 1) * plane]);
                Ok(())
            },
            &|_, _| {},
        )
        .unwrap();
        let (fa, fb) = (files(&a), files(&b));
        assert_eq!(
            fa.keys().collect::<Vec<_>>(),
            fb.keys().collect::<Vec<_>>(),
            "{dims:?}: the same files"
        );
        for (k, v) in &fa {
            assert!(v == &fb[k], "{dims:?}: {k} differs");
        }
        assert!(fa.len() > 4);
    }
    // A plane that fails stops the writer with its error.
    let e = zarr::write_planes(
        root.join("failing"),
        "x",
        [4, 4, 4],
        [1.0; 3],
        &WriteOptions::default(),
        &mut |z, _| {
            if z == 2 {
                Err(voxray_core::Error::invalid("plane 2 failed"))
            } else {
                Ok(())
            }
        },
        &|_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("plane 2 failed"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}
