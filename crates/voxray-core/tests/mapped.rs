//! `MappedSource`: a raw NRRD, NIfTI or MetaImage file read in place
//! through a memory map. Level 0 is the reader's volume (voxels, name,
//! spacing, placement), every coarser level the in-memory source's halving
//! (same bytes), the statistics and value ranges those of the dense volume;
//! the pyramid is built once into the cache folder and reused, built again
//! when the file changes, and a file cut short is refused naming it.
#![cfg(feature = "zarr")]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use voxray_core::blocks::Ranges;
use voxray_core::bricks::{BrickSource, VolumeSource};
use voxray_core::formats::{self, ReadOptions};
use voxray_core::mapped::MappedSource;

const COARSEST: usize = 2;

/// One cache folder for the whole binary (set before any test reads it).
fn cache() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // In the build folder, emptied each run (the tests' other folders,
        // `cache().with_extension(…)`, lie beside it), not left in /tmp.
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("mapped");
        let _ = std::fs::remove_dir_all(&root);
        let d = root.join("cache");
        std::env::set_var("VOXRAY_CACHE_DIR", &d);
        d
    })
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/a")
}

fn open(path: &Path) -> (Option<MappedSource>, u64) {
    cache();
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let before = CALLS.load(Ordering::SeqCst);
    let m = MappedSource::open(path, &ReadOptions::default(), COARSEST, &|_, _| {
        CALLS.fetch_add(1, Ordering::SeqCst);
    })
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (m, CALLS.load(Ordering::SeqCst) - before)
}

fn check_against_reader(path: &Path, m: &MappedSource) {
    let name = path.display();
    let v = formats::load(path).unwrap();
    assert_eq!(m.name(), v.name, "{name}");
    assert_eq!(m.scalar_type(), v.scalar_type(), "{name}");
    assert_eq!(m.levels()[0].dims, v.dims, "{name}");
    assert_eq!(m.levels()[0].spacing, v.spacing, "{name}");
    assert_eq!(
        m.read_box(0, [0; 3], v.dims).unwrap(),
        v.data,
        "{name}: level 0"
    );
    let s = m.statistics().unwrap();
    assert_eq!(s.0, v.value_range(), "{name}: value range");
    assert_eq!(s.1, v.threshold(), "{name}: threshold");
    assert_eq!(m.orientation(), v.orientation, "{name}: placement");
    let dense = VolumeSource::new(Arc::new(v), COARSEST);
    assert_eq!(m.levels(), dense.levels(), "{name}: levels");
    for l in 0..dense.levels().len() {
        let want = dense.read_level(l).unwrap();
        assert_eq!(
            m.read_level(l).unwrap().data,
            want.data,
            "{name}: level {l}"
        );
        let r = m
            .ranges(l)
            .unwrap_or_else(|| panic!("{name}: level {l} has no stored ranges"));
        assert_eq!(
            r.to_bytes(),
            Ranges::of_volume(&want).unwrap().to_bytes(),
            "{name}: level {l}'s ranges"
        );
        // A box off the origin (rows, planes and the byte order undone in place).
        let d = want.dims;
        let o = [d[0] / 3, d[1] / 2, d[2] / 4];
        let size = [d[0] - o[0], (d[1] - o[1]).min(3), d[2] - o[2]];
        let whole = dense.read_box(l, o, size).unwrap();
        assert_eq!(
            m.read_box(l, o, size).unwrap(),
            whole,
            "{name}: a box of level {l}"
        );
    }
    assert!(
        m.read_box(0, [1, 0, 0], m.levels()[0].dims).is_err(),
        "{name}: a box past the end"
    );
}

#[test]
fn raw_files_read_in_place_equal_the_readers_volumes_at_every_level() {
    let mut mapped = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(fixtures())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !matches!(ext, "nrrd" | "nhdr" | "nii" | "hdr" | "mha" | "mhd") {
            continue;
        }
        if formats::load(&path).is_err() {
            continue; // the fixtures the readers refuse (their own tests say why)
        }
        let (m, _) = open(&path);
        if let Some(m) = m {
            check_against_reader(&path, &m);
            mapped.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    // Each family's raw files are mapped, and the compressed ones are not.
    for want in ["r_", "n1_", "m_"] {
        assert!(
            mapped.iter().any(|m| m.starts_with(want)),
            "no {want} fixture mapped: {mapped:?}"
        );
    }
    assert!(
        mapped.iter().any(|m| m.ends_with(".hdr")),
        "the .hdr/.img pair: {mapped:?}"
    );
    assert!(
        mapped.iter().any(|m| m.ends_with(".mhd")),
        "a MetaImage with a data file: {mapped:?}"
    );
    assert!(!mapped.iter().any(|m| m.ends_with(".gz")), "{mapped:?}");
    assert!(!mapped.iter().any(|m| m == "r_bzip2.nrrd"), "{mapped:?}");
}

/// A raw NRRD of `dims` u16 voxels written to `dir`.
fn write_nrrd(path: &Path, dims: [usize; 3], seed: u16, big_endian: bool) {
    let mut bytes = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {} {} {}\nspacings: 1 0.5 2\nencoding: raw\nendian: {}\n\n",
        dims[0],
        dims[1],
        dims[2],
        if big_endian { "big" } else { "little" }
    )
    .into_bytes();
    for i in 0..dims.iter().product::<usize>() {
        // Mostly zero, with a bright corner: stored ranges that can skip.
        let v = if i % dims[0] < dims[0] / 3 {
            (i as u16).wrapping_mul(31).wrapping_add(seed)
        } else {
            0
        };
        bytes.extend(if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        });
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn the_pyramid_is_built_once_reused_and_built_again_when_the_file_changes() {
    let dir = cache().with_extension("files");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("big.nrrd");
    let dims = [37, 20, 33];
    write_nrrd(&path, dims, 5, true);
    let (m, built) = open(&path);
    let m = m.unwrap();
    assert!(
        built >= dims[2] as u64,
        "the first open reads every plane ({built} progress calls)"
    );
    assert!(
        m.pyramid_folder().starts_with(cache()),
        "{}",
        m.pyramid_folder().display()
    );
    assert!(m.levels().len() >= 4);
    check_against_reader(&path, &m);
    drop(m);

    let (m, again) = open(&path);
    assert_eq!(again, 0, "the second open builds nothing");
    check_against_reader(&path, &m.unwrap());

    // Another file's voxels at the same path: a new entry, the new voxels.
    std::thread::sleep(std::time::Duration::from_millis(20));
    write_nrrd(&path, [dims[0], dims[1], dims[2] + 2], 9, false);
    let (m, rebuilt) = open(&path);
    assert!(rebuilt > 0, "an edited file is built again");
    check_against_reader(&path, &m.unwrap());

    // A damaged entry (a file in it deleted) is built again: it is derived data.
    let (m, _) = open(&path);
    let folder = m.unwrap().pyramid_folder().to_path_buf();
    std::fs::remove_file(folder.join("statistics.json")).unwrap();
    let (m, built) = open(&path);
    assert!(built > 0, "a damaged entry is built again");
    check_against_reader(&path, &m.unwrap());
    std::fs::remove_dir_all(&folder).unwrap();
    let (m, built) = open(&path);
    assert!(built > 0 && m.is_some(), "a deleted entry is built again");
}

#[test]
fn a_file_cut_short_is_refused_naming_it() {
    let dir = cache().with_extension("short");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("short.nrrd");
    write_nrrd(&path, [16, 16, 16], 1, false);
    let len = std::fs::metadata(&path).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(len - 100).unwrap();
    let err = MappedSource::open(&path, &ReadOptions::default(), COARSEST, &|_, _| {})
        .err()
        .expect("a short file is an error")
        .to_string();
    assert!(err.contains("short.nrrd"), "{err}");
}

/// `convert_to_zarr` streams a headerless raw file of each voxel type (big-
/// and little-endian) into the files `zarr::write` writes for the volume read
/// whole: the chunks, the metadata, the statistics and the stored ranges.
#[test]
fn streamed_conversion_writes_the_whole_conversions_files_for_every_type() {
    use voxray_core::formats::raw::RawSpec;
    use voxray_core::formats::zarr::{self, WriteOptions};
    use voxray_core::{ScalarType, Volume, VoxelData};
    let dir = cache().with_extension("convert");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let dims = [19usize, 14, 23];
    let n = dims.iter().product::<usize>();
    let wave = |i: usize| ((i * 37 % 101) as f64 - 40.0) * if i % 7 == 0 { 0.0 } else { 1.5 };
    let cases: Vec<(VoxelData, bool)> = vec![
        (
            VoxelData::U8(
                (0..n)
                    .map(|i| (wave(i).abs() as u8).wrapping_mul(3))
                    .collect::<Vec<_>>()
                    .into(),
            ),
            false,
        ),
        (
            VoxelData::I8(
                (0..n)
                    .map(|i| (wave(i) as i8) / 2)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            false,
        ),
        (
            VoxelData::U16(
                (0..n)
                    .map(|i| (wave(i).abs() * 400.0) as u16)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            true,
        ),
        (
            VoxelData::I16(
                (0..n)
                    .map(|i| (wave(i) * 300.0) as i16)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            false,
        ),
        (
            VoxelData::I32(
                (0..n)
                    .map(|i| (wave(i) * 1e5) as i32)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            true,
        ),
        (
            VoxelData::U32(
                (0..n)
                    .map(|i| (wave(i).abs() * 1e6) as u32)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            false,
        ),
        (
            VoxelData::F32(
                (0..n)
                    .map(|i| wave(i) as f32 * 0.37)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            true,
        ),
        (
            VoxelData::F64((0..n).map(|i| wave(i) * 1.1e-3).collect::<Vec<_>>().into()),
            false,
        ),
    ];
    let options = WriteOptions {
        chunk: 8,
        coarsest: 4,
        ..WriteOptions::default()
    };
    for (data, big_endian) in cases {
        let ty: ScalarType = data.scalar_type();
        let raw = dir.join(format!("v_{}.raw", ty.short_name()));
        std::fs::write(&raw, bytes_of(&data, big_endian)).unwrap();
        let spec = RawSpec {
            spacing: [0.5, 1.0, 2.0],
            big_endian,
            ..RawSpec::new(dims.map(|d| d as u64), ty)
        };
        let read = ReadOptions {
            raw: Some(spec),
            ..ReadOptions::default()
        };
        let volume: Volume = formats::load_with(&raw, &read, &|_, _| {}).unwrap();
        assert_eq!(volume.data, data);
        let whole = dir.join(format!("whole_{}.ome.zarr", ty.short_name()));
        let streamed = dir.join(format!("streamed_{}.ome.zarr", ty.short_name()));
        zarr::write(&whole, &volume, &options).unwrap();
        assert!(
            voxray_core::mapped::convert_to_zarr(&raw, &read, &streamed, &options, &|_, _| {})
                .unwrap()
        );
        let listed = voxray_testkit::files::files_under(&whole);
        assert!(
            listed.keys().any(|f| f.starts_with(zarr::RANGES_DIR)),
            "{:?}",
            listed.keys()
        );
        voxray_testkit::files::same_files(&whole, &streamed)
            .unwrap_or_else(|e| panic!("{ty:?}: {e}"));
    }
    // Not raw: nothing written, false.
    let gz = fixtures().join("n1_scaled_u8.nii.gz");
    let out = dir.join("gz.ome.zarr");
    assert!(!voxray_core::mapped::convert_to_zarr(
        &gz,
        &ReadOptions::default(),
        &out,
        &options,
        &|_, _| {}
    )
    .unwrap());
    assert!(!out.exists());
}

/// The voxels as a raw file holds them.
fn bytes_of(data: &voxray_core::VoxelData, big_endian: bool) -> Vec<u8> {
    use voxray_core::VoxelData as D;
    macro_rules! bytes {
        ($($v:ident),*) => {
            match data {
                $(D::$v(d) => d
                    .iter()
                    .flat_map(|x| if big_endian { x.to_be_bytes().to_vec() } else { x.to_le_bytes().to_vec() })
                    .collect(),)*
            }
        };
    }
    bytes!(I8, U8, I16, U16, I32, U32, F32, F64)
}

/// The fuzz target's entry point on the raw fixtures, whole and cut at every
/// length down their headers and a little past: Ok or Err, never a panic.
#[test]
fn the_fuzz_entry_point_survives_cut_fixtures() {
    let mut read = 0;
    for (name, pick) in [
        ("r_las.nrrd", 0u8),
        ("n1_rot_i16.nii", 1),
        ("m_short.mha", 2),
    ] {
        let bytes = std::fs::read(fixtures().join(name)).unwrap();
        let mut input = vec![pick];
        input.extend_from_slice(&bytes);
        read += voxray_core::mapped::fuzz_mapped(&input).unwrap();
        for cut in (1..input.len()).step_by(7).take(200) {
            let _ = voxray_core::mapped::fuzz_mapped(&input[..cut]);
        }
    }
    assert!(read > 0, "the whole fixtures are read");
}
