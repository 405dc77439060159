//! Readers of NIfTI, MetaImage, NRRD's additions, NumPy, VTK and PVM.

use sha2::{Digest, Sha256};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use voxray_core::formats::{self, ReadOptions};
use voxray_core::volume::Orientation;
use voxray_core::{Volume, VoxelData};

// ------------------------------------------------------------- helpers

/// Records the largest single allocation each thread makes, so a test can
/// tell that a reader did not allocate what a lying header declares.
struct Tracking;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = LARGEST.try_with(|l| l.set(l.get().max(layout.size())));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = LARGEST.try_with(|l| l.set(l.get().max(new_size)));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Tracking = Tracking;

/// A fresh folder under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> TempDir {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "voxray-formats-a-{test}-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

fn zlib(data: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

fn bzip2(data: &[u8]) -> Vec<u8> {
    let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

/// About 1 GiB of zeros as 1024 concatenated members of 1 MiB each: a bomb
/// in a small file.
fn bomb(kind: &str) -> Vec<u8> {
    let one = match kind {
        "gzip" => gzip(&vec![0u8; 1 << 20]),
        "zlib" => zlib(&vec![0u8; 1 << 20]),
        _ => bzip2(&vec![0u8; 1 << 20]),
    };
    if kind == "zlib" {
        // zlib has no members: one long stream of zeros instead (~1000:1).
        return zlib(&vec![0u8; 64 << 20]);
    }
    one.repeat(1024)
}

fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 24) as u8
        })
        .collect()
}

/// Loads a file that must fail: quickly, without a panic, without a large
/// allocation, with an error naming `named` and containing `needle`.
fn fails(path: &Path, options: &ReadOptions, named: &Path, needle: &str) -> String {
    LARGEST.with(|l| l.set(0));
    let t = Instant::now();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        formats::load_with(path, options, &|_, _| {})
    }));
    let took = t.elapsed();
    let largest = LARGEST.with(|l| l.get());
    let msg = match result {
        Err(_) => panic!("reader panicked on {}", path.display()),
        Ok(Ok(v)) => panic!(
            "{} was read ({:?}), expected an error containing '{needle}'",
            path.display(),
            v.dims
        ),
        Ok(Err(e)) => e.to_string(),
    };
    assert!(
        took < Duration::from_secs(1),
        "{}: took {took:?} to fail: {msg}",
        path.display()
    );
    assert!(
        largest < 80 << 20,
        "{}: allocated {largest} bytes at once: {msg}",
        path.display()
    );
    if std::env::var_os("VOXRAY_SHOW_ERRORS").is_some() {
        eprintln!("{msg}");
    }
    let shown = named.display().to_string();
    assert!(msg.contains(&shown), "error should name {shown}: {msg}");
    assert!(
        msg.contains(needle),
        "error should contain '{needle}': {msg}"
    );
    msg
}

fn fails_plain(path: &Path, needle: &str) -> String {
    fails(path, &ReadOptions::default(), path, needle)
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixtures().join(name)).unwrap()
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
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
        let Some((path, info)) = shared(name, file) else {
            return;
        };
        let v = formats::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            sha(&v.data.to_le_bytes()),
            info["voxels_sha256"].as_str().unwrap(),
            "{name} voxels"
        );
        println!(
            "{name}: {:?} {:?} {:?} {:?}",
            v.dims, v.spacing, v.orientation, v.notes
        );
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
    assert!(
        cases.len() >= 50,
        "expected.json lists {} fixtures",
        cases.len()
    );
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
        let dims: Vec<usize> = c["dims"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect();
        if v.dims[..] != dims[..] {
            failures.push(format!("{file}: dims {:?}, expected {dims:?}", v.dims));
        }
        if v.scalar_type().nrrd_name() != c["type"].as_str().unwrap() {
            failures.push(format!(
                "{file}: type {}, expected {}",
                v.scalar_type(),
                c["type"]
            ));
        }
        if sha(&v.data.to_le_bytes()) != c["sha256"].as_str().unwrap() {
            failures.push(format!("{file}: voxels differ"));
        }
        let spacing: Vec<f64> = c["spacing"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_f64().unwrap())
            .collect();
        if (0..3).any(|a| !close(v.spacing[a], spacing[a], 1e-6)) {
            failures.push(format!(
                "{file}: spacing {:?}, expected {spacing:?}",
                v.spacing
            ));
        }
        match (&v.orientation, c["orientation"].is_null()) {
            (None, true) => {}
            (Some(o), true) => failures.push(format!("{file}: orientation {o:?}, expected none")),
            (None, false) => failures.push(format!(
                "{file}: no orientation, expected {}",
                c["orientation"]
            )),
            (Some(o), false) => {
                let want = &c["orientation"];
                let origin: Vec<f64> = want["origin"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| s.as_f64().unwrap())
                    .collect();
                let ok_origin = (0..3).all(|a| close(o.origin[a], origin[a], 1e-5));
                let ok_dirs = (0..3).all(|i| {
                    (0..3).all(|r| {
                        close(
                            o.directions[i][r],
                            want["directions"][i][r].as_f64().unwrap(),
                            1e-5,
                        )
                    })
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
    assert!(
        failures.is_empty(),
        "{} of {} fixtures failed:\n  {}",
        failures.len(),
        cases.len(),
        failures.join("\n  ")
    );
}

// ------------------------------------------------------------- NIfTI

/// A NIfTI-1 single file (little-endian) with the given dims and datatype, and `data` after byte 352.
fn nifti1(dims: &[i16], datatype: i16, bitpix: i16, data: &[u8]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    h[40..42].copy_from_slice(&(dims.len() as i16).to_le_bytes());
    for (i, d) in dims.iter().enumerate() {
        h[42 + 2 * i..44 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    for i in 0..8 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}

#[test]
fn nifti_time_and_component_axes() {
    let dir = fixtures();
    let p = dir.join("n1_time3.nii.gz");
    let msg = fails_plain(&p, "--time");
    assert!(msg.contains("3 time points"), "{msg}");
    let bad = ReadOptions {
        time: Some(3),
        ..Default::default()
    };
    fails(&p, &bad, &p, "--time 3");
    let v = formats::load_with(
        &p,
        &ReadOptions {
            time: Some(0),
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    assert!(
        v.notes
            .iter()
            .any(|(k, v)| k == "time point" && v.starts_with('0')),
        "{:?}",
        v.notes
    );
    // A 5-D file with three components: --channel picks one.
    let t = TempDir::new("nifti5");
    let data: Vec<u8> = (0..24u8).collect();
    let p = t.write("vec.nii", &nifti1(&[2, 2, 2, 1, 3], 2, 8, &data));
    fails_plain(&p, "--channel");
    let v = formats::load_with(
        &p,
        &ReadOptions {
            channel: Some(2),
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(v.data, VoxelData::U8((16..24).collect::<Vec<_>>().into()));
    assert_eq!(v.orientation, None, "no qform or sform: no orientation");
    let p = t.write("six.nii", &nifti1(&[2, 2, 2, 1, 1, 2], 2, 8, &[0; 16]));
    fails_plain(&p, "more than five dimensions");
}

#[test]
fn nifti_bad_files() {
    let t = TempDir::new("nifti-bad");
    let good = fixture("n1_rot_i16.nii");
    // Truncated data, and a header alone.
    let p = t.write("cut.nii", &good[..good.len() - 1]);
    fails_plain(&p, "truncated");
    let p = t.write("hdronly.nii", &good[..348]);
    fails_plain(&p, "truncated");
    let p = t.write("halfhdr.nii", &good[..200]);
    fails_plain(&p, "");
    // Sizes that lie: huge dims in a small file, raw and gzip.
    let huge = nifti1(&[32767, 32767, 32767], 16, 32, &[0; 64]);
    let p = t.write("huge.nii", &huge);
    fails_plain(&p, "truncated");
    let p = t.write("huge.nii.gz", &gzip(&huge));
    fails_plain(&p, "gzip");
    let p = t.write("zero.nii", &nifti1(&[4, 0, 4], 2, 8, &[0; 16]));
    fails_plain(&p, "dim[2] = 0");
    let p = t.write("neg.nii", &nifti1(&[4, -3, 4], 2, 8, &[0; 16]));
    fails_plain(&p, "must be positive");
    let mut d9 = nifti1(&[2, 2, 2], 2, 8, &[0; 8]);
    d9[40] = 9;
    let p = t.write("dim9.nii", &d9);
    fails_plain(&p, "dim[0] = 9");
    let p = t.write("rgb.nii", &nifti1(&[2, 2, 2], 128, 24, &[0; 24]));
    fails_plain(&p, "RGB24");
    let p = t.write("i64.nii", &nifti1(&[2, 2, 2], 1024, 64, &[0; 64]));
    fails_plain(&p, "int64");
    let mut vo = nifti1(&[2, 2, 2], 2, 8, &[0; 8]);
    vo[108..112].copy_from_slice(&f32::NAN.to_le_bytes());
    let p = t.write("nanoffset.nii", &vo);
    fails_plain(&p, "vox_offset");
    vo[108..112].copy_from_slice(&100f32.to_le_bytes());
    let p = t.write("inside.nii", &vo);
    fails_plain(&p, "inside");
    let mut an = nifti1(&[2, 2, 2], 2, 8, &[0; 8]);
    an[344..348].copy_from_slice(b"\0\0\0\0");
    let p = t.write("analyze.nii", &an);
    fails_plain(&p, "Analyze");
    // NIfTI-2 with sizes past what an axis may hold.
    let mut n2 = fixture("n2_f64.nii");
    n2[24..32].copy_from_slice(&(1i64 << 40).to_le_bytes());
    let p = t.write("n2huge.nii", &n2);
    fails_plain(&p, "longer than voxray handles");
    // Corrupt and truncated gzip, and a gzip bomb whose header claims 8 voxels.
    let gz = fixture("n1_be_f32.nii.gz");
    let p = t.write("cut.nii.gz", &gz[..gz.len() / 2]);
    fails_plain(&p, "gzip");
    let mut bad = gz.clone();
    let n = bad.len();
    for b in &mut bad[n / 2..n - 8] {
        *b ^= 0x5a;
    }
    let p = t.write("corrupt.nii.gz", &bad);
    fails_plain(&p, "");
    let mut small = nifti1(&[2, 2, 2], 2, 8, &[]);
    small.truncate(352);
    let mut boom = gzip(&small);
    boom.extend_from_slice(&bomb("gzip"));
    let p = t.write("bomb.nii.gz", &boom);
    // The voxels are the stream's first 8 bytes after the header: they read,
    // and the reader stops there.
    LARGEST.with(|l| l.set(0));
    let start = Instant::now();
    let v = formats::load(&p).unwrap();
    assert_eq!(v.dims, [2, 2, 2]);
    assert!(start.elapsed() < Duration::from_secs(1));
    assert!(LARGEST.with(|l| l.get()) < 8 << 20);
    // A pair whose .img is missing, and an .img without its .hdr.
    let p = t.write("lonely.hdr", &fixture("n1_pair_i32.hdr"));
    fails_plain(&p, "no .img file");
    let p = t.write("orphan.img", &[0; 108]);
    fails_plain(&p, "no .hdr file");
    // Its .img a folder.
    let p = t.write("dir.hdr", &fixture("n1_pair_i32.hdr"));
    std::fs::create_dir(t.path("dir.img")).unwrap();
    let _ = p;
    let p = t.write("dirpair.hdr", &fixture("n1_pair_i32.hdr"));
    std::fs::create_dir(t.path("dirpair.img")).unwrap();
    fails_plain(&p, "");
}

// --------------------------------------------------------- MetaImage

const MHD: &str = "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nElementSpacing = 1 1 1\n";

#[test]
fn metaimage_bad_files() {
    let t = TempDir::new("mhd-bad");
    let mhd = |name: &str, fields: &str| t.write(name, format!("{MHD}{fields}").as_bytes());
    // Data files that are no files, or missing.
    let p = mhd(
        "zero.mhd",
        "DimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = /dev/zero\n",
    );
    fails(
        &p,
        &ReadOptions::default(),
        Path::new("/dev/zero"),
        "not a regular file",
    );
    std::fs::create_dir(t.path("folder")).unwrap();
    let p = mhd(
        "folder.mhd",
        "DimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = folder\n",
    );
    fails(
        &p,
        &ReadOptions::default(),
        &t.path("folder"),
        "is a folder",
    );
    let p = mhd(
        "missing.mhd",
        "DimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = nothere.raw\n",
    );
    fails(
        &p,
        &ReadOptions::default(),
        &t.path("nothere.raw"),
        "no such file",
    );
    // Truncated and over-long raw data.
    t.write("short.raw", &[0; 63]);
    let p = mhd(
        "short.mhd",
        "DimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = short.raw\n",
    );
    fails(
        &p,
        &ReadOptions::default(),
        &t.path("short.raw"),
        "truncated",
    );
    t.write("long.raw", &[7; 100]);
    let p = mhd(
        "long.mhd",
        "DimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = long.raw\n",
    );
    fails(
        &p,
        &ReadOptions::default(),
        &t.path("long.raw"),
        "does not match the sizes",
    );
    // Huge sizes in a small file.
    let p = mhd(
        "huge.mha",
        "DimSize = 100000 100000 100000\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n",
    );
    std::fs::OpenOptions::new()
        .append(true)
        .open(&p)
        .unwrap()
        .write_all(&[0; 1000])
        .unwrap();
    fails_plain(&p, "truncated");
    let p = mhd("hugez.mha", "DimSize = 100000 100000 100000\nElementType = MET_UCHAR\nCompressedData = True\nElementDataFile = LOCAL\n");
    std::fs::OpenOptions::new()
        .append(true)
        .open(&p)
        .unwrap()
        .write_all(&zlib(&[0; 1000]))
        .unwrap();
    fails_plain(&p, "zlib");
    // Corrupt zlib, a zlib bomb that claims 64 voxels, a CompressedDataSize that lies.
    let body = zlib(&noise(64, 3));
    let mut corrupt = body.clone();
    corrupt[5] ^= 0xff;
    corrupt[9] ^= 0xff;
    let local = |name: &str, extra: &str, data: &[u8]| {
        let mut b = format!(
            "{MHD}DimSize = 4 4 4\nElementType = MET_UCHAR\n{extra}ElementDataFile = LOCAL\n"
        )
        .into_bytes();
        b.extend_from_slice(data);
        t.write(name, &b)
    };
    let p = local("ok.mha", "CompressedData = True\n", &body);
    assert_eq!(
        formats::load(&p).unwrap().data,
        VoxelData::U8(noise(64, 3).into())
    );
    let p = local("corrupt.mha", "CompressedData = True\n", &corrupt);
    fails_plain(&p, "zlib");
    let p = local("bomb.mha", "CompressedData = True\n", &bomb("zlib"));
    fails_plain(&p, "does not match the sizes");
    let p = local(
        "size.mha",
        &format!(
            "CompressedData = True\nCompressedDataSize = {}\n",
            body.len() + 100
        ),
        &body,
    );
    fails_plain(&p, "CompressedDataSize");
    let p = local(
        "cut.mha",
        "CompressedData = True\n",
        &body[..body.len() / 2],
    );
    fails_plain(&p, "zlib");
    // Header problems.
    for (name, fields, needle) in [
        ("channels.mha", "DimSize = 2 2 2\nElementNumberOfChannels = 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "ElementNumberOfChannels = 3"),
        ("longlong.mha", "DimSize = 2 2 2\nElementType = MET_LONG_LONG\nElementDataFile = LOCAL\n", "MET_LONG_LONG"),
        ("nodims.mha", "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "DimSize"),
        ("dims2.mha", "DimSize = 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "2 entries"),
        ("zero.mha", "DimSize = 2 0 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "positive"),
        ("nodata.mha", "DimSize = 2 2 2\nElementType = MET_UCHAR\n", "ElementDataFile"),
        ("list.mhd", "DimSize = 2 2 3\nElementType = MET_UCHAR\nElementDataFile = LIST\na.raw\nb.raw\n", "names 2 files"),
        ("pattern.mhd", "DimSize = 2 2 3\nElementType = MET_UCHAR\nElementDataFile = s%d%d.raw 1 3 1\n", "pattern"),
        ("time.mha", "NDims = 4\nDimSize = 2 2 2 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", "4-D"),
    ] {
        let p = t.write(name, format!("{MHD}{fields}").replace("NDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nElementSpacing = 1 1 1\nNDims = 4", "NDims = 4").as_bytes());
        fails_plain(&p, needle);
    }
    let p = t.write("spacing.mha", b"NDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 0 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n\0\0\0\0\0\0\0\0");
    fails_plain(&p, "spacing must be positive");
    // One slice file of a LIST is a folder.
    std::fs::create_dir(t.path("s2.raw")).unwrap();
    t.write("s1.raw", &[0; 4]);
    let p = mhd(
        "slices.mhd",
        "DimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LIST\ns1.raw\ns2.raw\n",
    );
    fails(&p, &ReadOptions::default(), &p, "is a folder");
}

#[test]
fn metaimage_notes_and_header_size() {
    let v = formats::load(fixtures().join("m_be.mhd")).unwrap();
    assert!(
        v.notes
            .contains(&("anatomical orientation".into(), "RAI".into())),
        "{:?}",
        v.notes
    );
    // HeaderSize skips bytes before the voxels; -1 takes the file's last bytes.
    let t = TempDir::new("mhd-hs");
    let mut data = b"SKIP".to_vec();
    data.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
    t.write("hs.raw", &data);
    for hs in ["4", "-1"] {
        let p = t.write("hs.mhd", format!("{MHD}DimSize = 2 2 2\nHeaderSize = {hs}\nElementType = MET_UCHAR\nElementDataFile = hs.raw\n").as_bytes());
        assert_eq!(
            formats::load(&p).unwrap().data,
            VoxelData::U8(vec![1, 2, 3, 4, 5, 6, 7, 8].into()),
            "HeaderSize {hs}"
        );
    }
    // ASCII data (BinaryData = False).
    let p = t.write("ascii.mha", b"NDims = 3\nDimSize = 2 1 1\nBinaryData = False\nElementType = MET_SHORT\nElementDataFile = LOCAL\n-5 300\n");
    assert_eq!(
        formats::load(&p).unwrap().data,
        VoxelData::I16(vec![-5, 300].into())
    );
}

// -------------------------------------------------------------- NRRD

fn nrrd_file(fields: &str, data: &[u8]) -> Vec<u8> {
    let mut out = format!("NRRD0004\n{}\n\n", fields.trim_end()).into_bytes();
    out.extend_from_slice(data);
    out
}

#[test]
fn nrrd_bad_files() {
    let t = TempDir::new("nrrd-bad");
    let u8s = "type: uint8\ndimension: 3\nsizes: 4 4 4\n";
    // Detached data that is no file.
    let p = t.write(
        "zero.nhdr",
        format!("NRRD0004\n{u8s}encoding: raw\ndata file: /dev/zero\n").as_bytes(),
    );
    fails(
        &p,
        &ReadOptions::default(),
        Path::new("/dev/zero"),
        "not a regular file",
    );
    std::fs::create_dir(t.path("dir")).unwrap();
    let p = t.write(
        "dir.nhdr",
        format!("NRRD0004\n{u8s}encoding: raw\ndata file: dir\n").as_bytes(),
    );
    fails(&p, &ReadOptions::default(), &t.path("dir"), "is a folder");
    // bzip2: corrupt, truncated, a bomb that claims 64 bytes, huge sizes.
    let bz = bzip2(&noise(64, 5));
    let p = t.write("ok.nrrd", &nrrd_file(&format!("{u8s}encoding: bzip2"), &bz));
    assert_eq!(
        formats::load(&p).unwrap().data,
        VoxelData::U8(noise(64, 5).into())
    );
    let mut bad = bz.clone();
    let n = bad.len();
    bad[n / 2] ^= 0x77;
    bad[n / 2 + 1] ^= 0x77;
    let p = t.write(
        "corrupt.nrrd",
        &nrrd_file(&format!("{u8s}encoding: bzip2"), &bad),
    );
    fails_plain(&p, "bzip2");
    let p = t.write(
        "cut.nrrd",
        &nrrd_file(&format!("{u8s}encoding: bzip2"), &bz[..n - 10]),
    );
    fails_plain(&p, "bzip2");
    let p = t.write(
        "bomb.nrrd",
        &nrrd_file(&format!("{u8s}encoding: bzip2"), &bomb("bzip2")),
    );
    fails_plain(&p, "does not match the sizes");
    let p = t.write(
        "bombgz.nrrd",
        &nrrd_file(&format!("{u8s}encoding: gzip"), &bomb("gzip")),
    );
    fails_plain(&p, "does not match the sizes");
    let p = t.write(
        "huge.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: bzip2",
            &bz,
        ),
    );
    fails_plain(&p, "bzip2");
    // byte skip -1 with compressed data: too little, and a bomb.
    let p = t.write(
        "skipshort.nrrd",
        &nrrd_file(
            &format!("{u8s}byte skip: -1\nencoding: gzip"),
            &gzip(&[1; 10]),
        ),
    );
    fails_plain(&p, "truncated");
    let p = t.write(
        "skipbomb.nrrd",
        &nrrd_file(
            &format!("{u8s}byte skip: -1\nencoding: bzip2"),
            &bomb("bzip2"),
        ),
    );
    fails_plain(&p, "byte skip -1");
    let p = t.write(
        "skipcorrupt.nrrd",
        &nrrd_file(
            &format!("{u8s}byte skip: -1\nencoding: gzip"),
            &noise(100, 1),
        ),
    );
    fails_plain(&p, "byte skip -1");
    // Raw data with trailing bytes that are not whitespace, or too many.
    let mut data = vec![1u8; 64];
    data.extend_from_slice(b"\n\n x");
    let p = t.write(
        "tail.nrrd",
        &nrrd_file(&format!("{u8s}encoding: raw"), &data),
    );
    fails_plain(&p, "does not match the sizes");
    let mut data = vec![1u8; 64];
    data.extend_from_slice(&[b'\n'; 17]);
    let p = t.write(
        "tail17.nrrd",
        &nrrd_file(&format!("{u8s}encoding: raw"), &data),
    );
    fails_plain(&p, "does not match the sizes");
    let mut data = vec![1u8; 64];
    data.extend_from_slice(b"\r\n");
    let p = t.write(
        "crlf.nrrd",
        &nrrd_file(&format!("{u8s}encoding: raw"), &data),
    );
    assert_eq!(formats::load(&p).unwrap().voxel_count(), 64);
    // 4-D without --channel, and with one out of range.
    let p = fixtures().join("r_4d_vector.nrrd");
    let msg = fails_plain(&p, "--channel");
    assert!(msg.contains("3 channels"), "{msg}");
    fails(
        &p,
        &ReadOptions {
            channel: Some(3),
            ..Default::default()
        },
        &p,
        "--channel 3",
    );
    let p = fixtures().join("r_4d_time.nrrd");
    fails_plain(&p, "--time");
    // Space origin or directions that cannot place the volume.
    let p = t.write("origin.nrrd", &nrrd_file(&format!("{u8s}space: RAS\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (1,2)\nencoding: raw"), &[0; 64]));
    fails_plain(&p, "space origin");
    let p = t.write(
        "zerodir.nrrd",
        &nrrd_file(
            &format!("{u8s}space: RAS\nspace directions: (1,0,0) (0,0,0) (0,0,1)\nencoding: raw"),
            &[0; 64],
        ),
    );
    fails_plain(&p, "a zero or non-finite vector");
}

#[test]
fn nrrd_round_trip_keeps_the_orientation() {
    let t = TempDir::new("nrrd-rt");
    let s = 1.0 / 3.0;
    let c = (0.6f64, 0.8f64);
    let cases = [
        // Flips and a permutation: exact.
        Orientation {
            origin: [-12.5, 100.0 / 3.0, 7.0],
            directions: [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
        },
        // An oblique frame: the same up to rounding.
        Orientation {
            origin: [1e-3, -2.0, s],
            directions: [[c.0, c.1, 0.0], [-c.1, c.0, 0.0], [0.0, 0.0, 1.0]],
        },
    ];
    for (i, o) in cases.into_iter().enumerate() {
        let vol = Volume::from_f32("rt", [5, 4, 3], [0.5, s, 2.4933155080213902], |x, y, z| {
            (x * 100 + y * 10 + z) as f32
        })
        .unwrap()
        .with_orientation(o)
        .unwrap();
        for gz in [false, true] {
            let p = t.path(&format!("rt{i}{gz}.nrrd"));
            formats::nrrd::write(&p, &vol, gz).unwrap();
            let text = String::from_utf8_lossy(&std::fs::read(&p).unwrap()).into_owned();
            assert!(text.contains("space: left-posterior-superior\n"), "{text}");
            let back = formats::load(&p).unwrap();
            assert_eq!(back.data, vol.data);
            let got = back.orientation.expect("orientation kept");
            if i == 0 {
                assert_eq!(back.spacing, vol.spacing);
                assert_eq!(got, o);
            } else {
                for a in 0..3 {
                    assert!(
                        (back.spacing[a] - vol.spacing[a]).abs() < 1e-14,
                        "{:?}",
                        back.spacing
                    );
                    assert!((got.origin[a] - o.origin[a]).abs() < 1e-14);
                    for r in 0..3 {
                        assert!(
                            (got.directions[a][r] - o.directions[a][r]).abs() < 1e-14,
                            "{got:?}"
                        );
                    }
                }
            }
        }
    }
    // Without an orientation: spacings, no space.
    let vol = Volume::from_f32("plain", [2, 2, 2], [1.5, 2.0, 0.25], |x, _, _| x as f32).unwrap();
    let p = t.path("plain.nrrd");
    formats::nrrd::write(&p, &vol, false).unwrap();
    let back = formats::load(&p).unwrap();
    assert_eq!((back.spacing, back.orientation), (vol.spacing, None));
}

// ------------------------------------------------------------- NumPy

#[test]
fn npy_round_trip_and_numpy_layout() {
    let t = TempDir::new("npy-rt");
    for data in [
        VoxelData::I8(vec![-128, -1, 0, 1, 2, 3, 127, 5, 6, 7, 8, 9].into()),
        VoxelData::U16(vec![0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, u16::MAX].into()),
        VoxelData::F64(
            vec![
                0.1,
                -0.0,
                1e300,
                -1.5,
                2.0,
                3.0,
                4.0,
                5.0,
                6.0,
                7.0,
                8.0,
                f64::MIN_POSITIVE,
            ]
            .into(),
        ),
        VoxelData::U32((0..12).map(|i| i * 1000000).collect::<Vec<_>>().into()),
    ] {
        let vol = Volume::new("a", [3, 2, 2], [1.0; 3], data).unwrap();
        let p = t.path(&format!("v_{}.npy", vol.scalar_type().short_name()));
        formats::npy::write(&p, &vol).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0, "the data is 64-byte aligned");
        assert!(String::from_utf8_lossy(&bytes[10..10 + hlen]).contains("'shape': (2, 2, 3)"));
        let back = formats::load(&p).unwrap();
        assert_eq!(
            (back.dims, back.spacing, back.orientation),
            (vol.dims, vol.spacing, None)
        );
        assert_eq!(back.data.to_le_bytes(), vol.data.to_le_bytes());
    }
    // x is numpy's last axis.
    let v = formats::load(fixtures().join("np_i2_le.npy")).unwrap();
    assert_eq!(v.dims, [5, 4, 3]);
}

#[test]
fn npy_bad_files() {
    let t = TempDir::new("npy-bad");
    let npy = |name: &str, dict: &str, data: &[u8]| {
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        b.extend_from_slice(dict.as_bytes());
        b.extend_from_slice(data);
        t.write(name, &b)
    };
    let cases: &[(&str, &str, usize, &str)] = &[
        (
            "short.npy",
            "{'descr': '<i2', 'fortran_order': False, 'shape': (2, 2, 2), }",
            15,
            "truncated",
        ),
        (
            "long.npy",
            "{'descr': '<i2', 'fortran_order': False, 'shape': (2, 2, 2), }",
            17,
            "does not match",
        ),
        (
            "huge.npy",
            "{'descr': '<f8', 'fortran_order': False, 'shape': (100000, 100000, 100000), }",
            64,
            "truncated",
        ),
        (
            "overflow.npy",
            "{'descr': '<f8', 'fortran_order': False, 'shape': (18446744073709551615, 2, 2), }",
            64,
            "",
        ),
        (
            "c8.npy",
            "{'descr': '<c8', 'fortran_order': False, 'shape': (1, 1, 1), }",
            8,
            "<c8",
        ),
        (
            "i8.npy",
            "{'descr': '<i8', 'fortran_order': False, 'shape': (1, 1, 1), }",
            8,
            "<i8",
        ),
        (
            "fields.npy",
            "{'descr': [('a', '<i2')], 'fortran_order': False, 'shape': (1, 1, 1), }",
            2,
            "structured",
        ),
        (
            "4d.npy",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 2, 2, 2), }",
            16,
            "(z, y, x)",
        ),
        (
            "empty.npy",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (0, 2, 2), }",
            0,
            "empty",
        ),
        (
            "noshape.npy",
            "{'descr': '|u1', 'fortran_order': False}",
            0,
            "shape",
        ),
        (
            "garbage.npy",
            "{'descr': '|u1', 'fortran_order': Maybe, 'shape': (1,)}",
            1,
            "cannot read",
        ),
    ];
    for (name, dict, n, needle) in cases {
        let p = npy(name, dict, &vec![0u8; *n]);
        fails_plain(&p, needle);
    }
    let mut b = b"\x93NUMPY\x02\x00".to_vec();
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    fails_plain(&t.write("bighdr.npy", &b), "too long");
    fails_plain(
        &t.write("v9.npy", b"\x93NUMPY\x09\x00\x10\x00"),
        "version 9",
    );
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&500u16.to_le_bytes());
    b.extend_from_slice(b"{'descr'");
    fails_plain(&t.write("cuthdr.npy", &b), "truncated");
}

// --------------------------------------------------------------- VTK

#[test]
fn vtk_bad_files() {
    let t = TempDir::new("vtk-bad");
    let legacy = |name: &str, kind: &str, dims: &str, points: u64, ty: &str, data: &[u8]| {
        let mut b = format!("# vtk DataFile Version 3.0\ntest\n{kind}\nDATASET STRUCTURED_POINTS\nDIMENSIONS {dims}\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA {points}\nSCALARS s {ty}\nLOOKUP_TABLE default\n").into_bytes();
        b.extend_from_slice(data);
        t.write(name, &b)
    };
    let p = legacy(
        "ok.vtk",
        "BINARY",
        "2 2 2",
        8,
        "short",
        &[0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 1, 0],
    );
    assert_eq!(
        formats::load(&p).unwrap().data,
        VoxelData::I16(vec![1, 2, 3, 4, 5, 6, 7, 256].into())
    );
    fails_plain(
        &legacy("short.vtk", "BINARY", "2 2 2", 8, "short", &[0; 15]),
        "truncated",
    );
    fails_plain(
        &legacy(
            "huge.vtk",
            "BINARY",
            "100000 100000 100000",
            1_000_000_000_000_000,
            "float",
            &[0; 100],
        ),
        "truncated",
    );
    fails_plain(
        &legacy("points.vtk", "BINARY", "2 2 2", 9, "short", &[0; 16]),
        "POINT_DATA 9",
    );
    fails_plain(
        &legacy("few.vtk", "ASCII", "2 2 2", 8, "float", b"1 2 3"),
        "truncated",
    );
    fails_plain(
        &legacy("word.vtk", "ASCII", "2 2 2", 8, "float", b"1 2 3 x 5 6 7 8"),
        "not a number",
    );
    fails_plain(
        &legacy("bit.vtk", "BINARY", "2 2 2", 8, "bit", &[0; 1]),
        "bit",
    );
    fails_plain(
        &legacy("mode.vtk", "BINARI", "2 2 2", 8, "short", &[0; 16]),
        "neither ASCII nor BINARY",
    );
    let p = t.write(
        "grid.vtk",
        b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET RECTILINEAR_GRID\n",
    );
    fails_plain(&p, "STRUCTURED_POINTS");
    let p = t.write(
        "cut.vtk",
        b"# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\n",
    );
    fails_plain(&p, "truncated");

    // .vti: take the fixtures apart.
    let text = String::from_utf8(fixture("v_binary_zlib_64.vti")).unwrap();
    let replace = |name: &str, from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        t.write(name, text.replacen(from, to, 1).as_bytes())
    };
    fails_plain(
        &replace("extent.vti", "WholeExtent=\"2 6", "WholeExtent=\"2 7"),
        "differs from WholeExtent",
    );
    let big = text
        .replacen(
            "WholeExtent=\"2 6 -1 2 3 5\"",
            "WholeExtent=\"0 99999 0 99999 0 99999\"",
            1,
        )
        .replacen(
            "Extent=\"2 6 -1 2 3 5\"",
            "Extent=\"0 99999 0 99999 0 99999\"",
            1,
        );
    fails_plain(&t.write("hugeext.vti", big.as_bytes()), "");
    fails_plain(
        &replace("lz4.vti", "vtkZLibDataCompressor", "vtkLZ4DataCompressor"),
        "vtkLZ4DataCompressor",
    );
    fails_plain(
        &replace("type.vti", "type=\"Float32\"", "type=\"Int64\""),
        "Int64",
    );
    fails_plain(
        &replace("fmt.vti", "format=\"binary\"", "format=\"hex\""),
        "hex",
    );
    fails_plain(
        &replace("name.vti", "Scalars=\"density\"", "Scalars=\"other\""),
        "'other'",
    );
    // Base64 that is garbage, or cut.
    let start = text.find("format=\"binary\"").unwrap();
    let data_at = text[start..].find('>').unwrap() + start + 1;
    let mut g = text.clone();
    g.replace_range(data_at + 20..data_at + 24, "*!*!");
    fails_plain(&t.write("b64.vti", g.as_bytes()), "base64");
    let end = text[data_at..].find("</DataArray>").unwrap() + data_at;
    let mut g = text.clone();
    g.replace_range(end - 40..end, "");
    fails_plain(&t.write("b64cut.vti", g.as_bytes()), "");
    // A raw appended zlib block made a bomb: the header says 60 bytes, the block holds more.
    let raw = fixture("v_appended-raw_zlib_32.vti");
    let us = raw.iter().rposition(|&b| b == b'_').unwrap() + 1;
    let mut boom = raw[..us].to_vec();
    let block = zlib(&vec![0u8; 64 << 20]);
    for w in [1u32, 60, 60, block.len() as u32] {
        boom.extend_from_slice(&w.to_le_bytes());
    }
    boom.extend_from_slice(&block);
    boom.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
    fails_plain(&t.write("bomb.vti", &boom), "");
    // Compressed sizes larger than the file.
    let mut lie = raw[..us].to_vec();
    for w in [1u32, 60, 60, 1 << 30] {
        lie.extend_from_slice(&w.to_le_bytes());
    }
    lie.extend_from_slice(&[0; 20]);
    fails_plain(&t.write("lie.vti", &lie), "truncated");
    // An appended offset past the end.
    let text = String::from_utf8_lossy(&fixture("v_appended_none_64.vti")).into_owned();
    let p = t.write(
        "offset.vti",
        text.replacen("offset=\"0\"", "offset=\"999999\"", 1)
            .as_bytes(),
    );
    fails_plain(&p, "offset");
}

// --------------------------------------------------------------- PVM

#[test]
fn pvm_bad_files() {
    let t = TempDir::new("pvm-bad");
    fails_plain(
        &t.write("short.pvm", b"PVM\n4 4 4\n1\n\x01\x02"),
        "truncated",
    );
    fails_plain(
        &t.write(
            "huge.pvm",
            b"PVM2\n100000 100000 100000\n1 1 1\n2\n\0\0\0\0",
        ),
        "truncated",
    );
    fails_plain(
        &t.write("rgb.pvm", b"PVM\n2 2 2\n3\n\0\0\0"),
        "3 bytes per voxel",
    );
    fails_plain(
        &t.write("dims.pvm", b"PVM\n2 2\n1\n\0\0\0\0"),
        "three whole numbers",
    );
    fails_plain(
        &t.write("scale.pvm", b"PVM3\n2 2 2\n1 0 1\n1\n\0\0\0\0\0\0\0\0"),
        "positive",
    );
    fails_plain(&t.write("nohdr.pvm", b"PVM3\n2 2 2"), "truncated");
    let mut long = b"PVM\n2 2 1\n1\n\0\0\0\0".to_vec();
    long.extend_from_slice(&vec![0u8; 100_000]);
    fails_plain(&t.write("long.pvm", &long), "far more");
    // DDS: cut, garbage, and a stream that decodes to a non-PVM.
    let dds = fixture("p_dds.pvm");
    fails_plain(&t.write("cut.pvm", &dds[..dds.len() / 2]), "");
    let mut g = b"DDS v3d\n".to_vec();
    g.extend_from_slice(&noise(5000, 9));
    fails_plain(&t.write("garbage.pvm", &g), "does not decode to a PVM");
    // The largest stream of zero-width runs: 127 bytes per 10 bits, no more.
    let mut z = b"DDS v3d\n".to_vec();
    z.extend_from_slice(&[0xff; 64 << 10]);
    fails_plain(&t.write("ones.pvm", &z), "");
}

// --------------------------------------------------------- detection

#[test]
fn formats_are_told_by_content_then_extension() {
    let dir = fixtures();
    use formats::Format::*;
    for (file, want) in [
        ("n1_rot_i16.nii", Nifti),
        ("n1_be_f32.nii.gz", Nifti),
        ("n1_pair_i32.hdr", Nifti),
        ("n1_pair_i32.img", Nifti),
        ("n1_pairgz_i32.hdr.gz", Nifti),
        ("m_short.mha", MetaImage),
        ("m_be.mhd", MetaImage),
        ("np_v3.npy", Npy),
        ("v_legacy_binary.vtk", VtkLegacy),
        ("v_ascii_none_32.vti", Vti),
        ("p_dds.pvm", Pvm),
        ("p_v1.pvm", Pvm),
        ("r_bzip2.nrrd", Nrrd),
    ] {
        assert_eq!(formats::detect(&dir.join(file)).unwrap(), want, "{file}");
    }
    // Content wins over a wrong extension.
    let t = TempDir::new("detect");
    for (file, want) in [
        ("n1_rot_i16.nii", Nifti),
        ("m_short.mha", MetaImage),
        ("np_v2.npy", Npy),
        ("v_legacy_ascii.vtk", VtkLegacy),
        ("v_binary_none_32.vti", Vti),
        ("p_dds.pvm", Pvm),
    ] {
        let p = t.write(&format!("{file}.dat"), &fixture(file));
        assert_eq!(formats::detect(&p).unwrap(), want, "{file} as .dat");
        formats::load(&p).unwrap_or_else(|e| panic!("{file} as .dat: {e}"));
    }
}

#[test]
fn progress_is_reported() {
    let calls = AtomicUsize::new(0);
    let last = AtomicUsize::new(0);
    for file in [
        "n1_rot_i16.nii",
        "m_be.mhd",
        "np_f8_be.npy",
        "p_dds.pvm",
        "v_binary_zlib_64.vti",
    ] {
        calls.store(0, Ordering::Relaxed);
        formats::load_with(
            fixtures().join(file),
            &ReadOptions::default(),
            &|done, total| {
                calls.fetch_add(1, Ordering::Relaxed);
                last.store((done == total) as usize, Ordering::Relaxed);
            },
        )
        .unwrap();
        assert!(calls.load(Ordering::Relaxed) > 0, "{file}: no progress");
        assert_eq!(
            last.load(Ordering::Relaxed),
            1,
            "{file}: progress did not end at its total"
        );
    }
}

// ------------------------------------------------------ fuzz findings

/// Every input under tests/fuzz_regressions/<target>/ (crashes the fuzz
/// targets found, and a few hand-made edge cases) goes through the same entry
/// point as its target: Ok or Err, never a panic, and quickly.
#[test]
fn fuzz_regressions_never_panic() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions");
    let Ok(targets) = std::fs::read_dir(&root) else {
        println!("no fuzz regressions in {}", root.display());
        return;
    };
    let tmp = TempDir::new("fuzz-replay");
    let mut replayed = 0;
    for target in targets.flatten() {
        let name = target.file_name().to_string_lossy().into_owned();
        let mut files: Vec<PathBuf> = std::fs::read_dir(target.path())
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        files.sort();
        for file in files {
            let data = std::fs::read(&file).unwrap();
            let shown = file.display().to_string();
            let start = Instant::now();
            let outcome = std::panic::catch_unwind(|| {
                let path = Path::new("/nonexistent-voxray-fuzz/input");
                for options in [
                    ReadOptions::default(),
                    ReadOptions {
                        channel: Some(1),
                        time: Some(1),
                        ..Default::default()
                    },
                ] {
                    let _ = match name.as_str() {
                        "fuzz_nrrd" => formats::nrrd::from_bytes_with(
                            &path.with_extension("nrrd"),
                            data.clone(),
                            &options,
                        ),
                        "fuzz_nifti" => {
                            formats::nifti::from_bytes(&path.with_extension("nii"), &data, &options)
                        }
                        "fuzz_metaimage" => formats::metaimage::from_bytes(
                            &path.with_extension("mha"),
                            &data,
                            &options,
                        ),
                        "fuzz_npy" => {
                            formats::npy::from_bytes(&path.with_extension("npy"), &data, &options)
                        }
                        "fuzz_vtk" => formats::vtk::legacy_from_bytes(
                            &path.with_extension("vtk"),
                            &data,
                            &options,
                        ),
                        "fuzz_vti" => formats::vtk::vti_from_bytes(
                            &path.with_extension("vti"),
                            &data,
                            &options,
                        ),
                        "fuzz_pvm" => {
                            formats::pvm::from_bytes(&path.with_extension("pvm"), &data, &options)
                        }
                        // Another reader's target: through a file, detected by content.
                        _ => {
                            let p = tmp.write("input", &data);
                            formats::load_with(&p, &options, &|_, _| {})
                        }
                    };
                }
            });
            assert!(outcome.is_ok(), "{shown}: the reader panicked");
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "{shown}: took {:?}",
                start.elapsed()
            );
            replayed += 1;
        }
    }
    println!("replayed {replayed} fuzz regression inputs");
}

#[test]
fn vtk_color_scalars_out_of_range_are_refused() {
    // ASCII COLOR_SCALARS hold floats in [0, 1] (vtkDataWriter's bytes / 255).
    let t = TempDir::new("vtk-color");
    let text = "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 1 1\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 2\nCOLOR_SCALARS c 1\n0.5 1\n";
    let ok = t.write("ok.vtk", text.as_bytes());
    assert_eq!(
        formats::load(&ok).unwrap().data,
        VoxelData::U8(vec![128, 255].into())
    );
    fails_plain(
        &t.write("bad.vtk", text.replace("0.5 1", "0.5 2").as_bytes()),
        "outside [0, 1]",
    );
}
