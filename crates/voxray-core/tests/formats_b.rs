//! DICOM, TIFF and OME-Zarr readers (and the OME-Zarr writer): fixtures made
//! by `tests/fixtures/make_b.py` (pydicom, tifffile, zarr-python; committed,
//! so no Python is needed here), files built byte by byte for the bad cases
//! (each must fail fast with the file and the problem named, never panic),
//! and the fuzzers' regressions.
//!
//! The fixtures' voxels follow formulas (see make_b.py): a ramp
//! `100 k + 10 j + i` scaled and shifted per fixture.

#![cfg(all(feature = "dicom", feature = "tiff", feature = "zarr"))]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use voxray_core::formats::{self, Format, ReadOptions};
use voxray_core::{ScalarType, Volume};

// ---------------------------------------------------------------- helpers

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/b")
        .join(rel)
}

/// A fresh folder under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> TempDir {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "voxray-formats-b-{test}-{}-{}",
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
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Copies a fixture folder (or file) into `dir` under `name`.
fn copy_fixture(rel: &str, dir: &TempDir, name: &str) -> PathBuf {
    let src = fixture(rel);
    let dst = dir.path(name);
    copy_tree(&src, &dst);
    dst
}

fn copy_tree(src: &Path, dst: &Path) {
    if src.is_dir() {
        std::fs::create_dir_all(dst).unwrap();
        for e in std::fs::read_dir(src).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &dst.join(e.file_name()));
        }
    } else {
        std::fs::copy(src, dst).unwrap();
    }
}

fn load(path: &Path) -> Volume {
    load_opts(path, &ReadOptions::default())
}

fn load_opts(path: &Path, options: &ReadOptions) -> Volume {
    match formats::load_with(path, options, &|_, _| {}) {
        Ok(v) => v,
        Err(e) => panic!("{} should load, got error: {e}", path.display()),
    }
}

/// Runs a reader that must fail within a second: no panic, an error naming
/// `named` and containing each of `needles`. Returns the message.
fn expect_err_with<T>(
    named: &Path,
    needles: &[&str],
    f: impl FnOnce() -> voxray_core::Result<T>,
) -> String {
    let start = Instant::now();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    let took = start.elapsed();
    let msg = match result {
        Err(_) => panic!("reader panicked on {}", named.display()),
        Ok(Ok(_)) => panic!("{} was read, expected an error", named.display()),
        Ok(Err(e)) => e.to_string(),
    };
    let shown = named.display().to_string();
    assert!(msg.contains(&shown), "error should name {shown}: {msg}");
    for needle in needles {
        assert!(
            msg.contains(needle),
            "error should contain '{needle}': {msg}"
        );
    }
    assert!(
        took < Duration::from_secs(1),
        "{} took {took:?} to fail",
        named.display()
    );
    msg
}

fn expect_load_err(path: &Path, needles: &[&str]) -> String {
    expect_err_with(path, needles, || formats::load(path))
}

fn expect_load_err_opts(path: &Path, options: &ReadOptions, needles: &[&str]) -> String {
    expect_err_with(path, needles, || {
        formats::load_with(path, options, &|_, _| {})
    })
}

/// Checks every voxel against `f(i, j, k)` within `tol`.
fn check_voxels(v: &Volume, tol: f64, f: impl Fn(usize, usize, usize) -> f64) {
    let [nx, ny, nz] = v.dims;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let (got, want) = (v.value(i, j, k), f(i, j, k));
                assert!(
                    (got - want).abs() <= tol,
                    "{}: voxel ({i}, {j}, {k}) is {got}, want {want}",
                    v.name
                );
            }
        }
    }
}

fn close3(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < 1e-6)
}

fn note<'a>(v: &'a Volume, key: &str) -> Option<&'a str> {
    v.notes
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, val)| val.as_str())
}

fn all_notes(v: &Volume) -> String {
    v.notes
        .iter()
        .map(|(k, val)| format!("{k}: {val}"))
        .collect::<Vec<_>>()
        .join("\n")
}

// ------------------------------------------------------------------ DICOM

#[test]
fn dicom_series_sorted_by_position_with_rescale() {
    let dir = fixture("dicom/ct_shuffled");
    assert_eq!(formats::detect(&dir).unwrap(), Format::Dicom);
    let progress_calls = AtomicUsize::new(0);
    let v = formats::load_with(&dir, &ReadOptions::default(), &|done, total| {
        assert!(done <= total && total == 5);
        progress_calls.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap();
    assert!(progress_calls.load(Ordering::Relaxed) >= 5);
    assert_eq!(v.name, "ct_shuffled");
    assert_eq!(v.dims, [8, 6, 5]);
    assert_eq!(v.spacing, [0.75, 0.5, 2.5]);
    // Stored 1000 + 100k + 10j + i in 12 of 16 bits (the top bits are set
    // and must be masked), intercept -1024: Hounsfield units as i16.
    assert_eq!(v.scalar_type(), ScalarType::I16);
    check_voxels(&v, 0.0, |i, j, k| {
        (1000 + 100 * k + 10 * j + i) as f64 - 1024.0
    });
    let o = v.orientation.expect("orientation");
    assert!(close3(o.origin, [-10.0, -20.0, 40.0]));
    assert_eq!(
        o.directions,
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    );
    // One file of the series opens the whole series.
    let one = load(&dir.join("q.dcm"));
    assert_eq!(one.dims, [8, 6, 5]);
    assert_eq!(one.name, "q");
    assert_eq!(one.data, v.data);
}

#[test]
fn dicom_several_series_open_the_largest_and_list_the_others() {
    let dir = fixture("dicom/two_series");
    let v = load(&dir);
    assert_eq!(v.dims, [5, 4, 4]);
    assert_eq!(v.scalar_type(), ScalarType::U8);
    check_voxels(&v, 0.0, |i, j, k| (10 * j + i + 50 * k) as f64);
    let notes = all_notes(&v);
    assert!(notes.contains("2 series"), "{notes}");
    assert!(
        notes.contains("1.2.826.0.1.3680043.8.498.202: 2 slices"),
        "{notes}"
    );
    assert!(notes.contains("'series B'"), "{notes}");
    let b = load_opts(
        &dir,
        &ReadOptions {
            series: Some("1.2.826.0.1.3680043.8.498.202".into()),
            ..Default::default()
        },
    );
    assert_eq!(b.dims, [5, 4, 2]);
    check_voxels(&b, 0.0, |i, j, k| (10 * j + i + 50 * k + 1) as f64);
    // A series that is not there: the error lists those that are.
    expect_load_err_opts(
        &dir,
        &ReadOptions {
            series: Some("1.2.3".into()),
            ..Default::default()
        },
        &["no series 1.2.3", "1.2.826.0.1.3680043.8.498.201"],
    );
    // A file of series B opens series B.
    let from_file = load(&dir.join("B1.dcm"));
    assert_eq!(from_file.dims, [5, 4, 2]);
}

#[test]
fn dicom_oblique_flipped_orientation() {
    let v = load(&fixture("dicom/oblique"));
    assert_eq!(v.dims, [4, 3, 3]);
    assert_eq!(v.scalar_type(), ScalarType::I16);
    assert!((v.spacing[2] - 1.5).abs() < 1e-9, "{:?}", v.spacing);
    // Files s0, s1, s2 step against the normal: sorted, s2 comes first.
    check_voxels(&v, 0.0, |i, j, k| {
        (10 * j + i) as f64 - 50.0 * (2 - k) as f64
    });
    let o = v.orientation.unwrap();
    assert!(close3(o.directions[0], [0.0, 1.0, 0.0]));
    assert!(close3(o.directions[1], [0.6, 0.0, -0.8]));
    assert!(close3(o.directions[2], [-0.8, 0.0, -0.6]), "{o:?}");
    assert!(close3(o.origin, [7.4, 6.0, 8.8]), "{o:?}");
}

#[test]
fn dicom_uneven_spacing_is_an_error_naming_the_gap() {
    let dir = fixture("dicom/uneven");
    let msg = expect_load_err(&dir, &["uneven slice spacing", "u2.dcm", "u3.dcm"]);
    assert!(msg.contains("4.0000 mm"), "{msg}");
}

fn ramp16(signed: bool) -> impl Fn(usize, usize, usize) -> f64 {
    move |i, j, k| ((10 * j + i + 100 * k) * 37) as f64 - if signed { 3000.0 } else { 0.0 }
}

#[test]
fn dicom_compressed_syntaxes() {
    for (name, ty, signed) in [
        ("rle", ScalarType::I16, true),
        ("deflate", ScalarType::U16, false),
        ("jpeg_lossless_sv1", ScalarType::I16, true),
        ("jpeg_lossless_p6", ScalarType::U16, false),
    ] {
        let v = load(&fixture(&format!("dicom/{name}")));
        assert_eq!(v.dims, [16, 12, 3], "{name}");
        assert_eq!(v.spacing, [0.75, 0.5, 1.25], "{name}");
        assert_eq!(v.scalar_type(), ty, "{name}");
        check_voxels(&v, 0.0, ramp16(signed));
    }
    // Lossy JPEG: within a few grey levels.
    let v = load(&fixture("dicom/jpeg_baseline"));
    assert_eq!(v.scalar_type(), ScalarType::U8);
    check_voxels(&v, 6.0, |i, j, k| (10 * j + i + 60 * k) as f64);
}

#[test]
fn dicom_enhanced_multiframe() {
    for path in [
        fixture("dicom/enhanced/enhanced_ct.dcm"),
        fixture("dicom/enhanced_implicit/enhanced_implicit.dcm"),
    ] {
        enhanced(&path);
    }
}

fn enhanced(path: &Path) {
    assert_eq!(formats::detect(path).unwrap(), Format::Dicom);
    let v = load(path);
    assert_eq!(v.dims, [6, 5, 4]);
    assert!(v.name.starts_with("enhanced_"));
    assert!(close3(v.spacing, [0.3, 0.4, 0.8]), "{:?}", v.spacing);
    assert_eq!(v.scalar_type(), ScalarType::I16);
    // Frames are stored out of order; slope 2, intercept -100.
    check_voxels(&v, 0.0, |i, j, k| {
        2.0 * (10 * j + i + 100 * k) as f64 - 100.0
    });
    let o = v.orientation.unwrap();
    assert!(close3(o.directions[0], [1.0, 0.0, 0.0]));
    assert!(close3(o.directions[1], [0.0, 0.0, -1.0]));
    assert!(close3(o.directions[2], [0.0, 1.0, 0.0]));
    assert!(close3(o.origin, [1.0, 2.0, 3.0]));
}

// A minimal DICOM writer for the bad cases: explicit VR little endian.

fn element(group: u16, elem: u16, vr: &[u8; 2], value: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(vr);
    let long = matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT");
    let mut v = value.to_vec();
    if v.len() % 2 == 1 {
        v.push(if vr == b"UI" || vr == b"OB" { 0 } else { b' ' });
    }
    if long {
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&(v.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(&v);
    out
}

fn us(v: u16) -> Vec<u8> {
    v.to_le_bytes().to_vec()
}

/// A DICOM file: preamble, meta group with `ts`, then `body`.
fn dicom_file(ts: &str, body: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; 128];
    out.extend_from_slice(b"DICM");
    out.extend(element(0x0002, 0x0010, b"UI", ts.as_bytes()));
    out.extend_from_slice(body);
    out
}

/// The image attributes of a `cols`×`rows` 16-bit unsigned slice at `z`.
fn image_header(rows: u16, cols: u16, z: f64, extra: &[Vec<u8>]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend(element(0x0020, 0x000E, b"UI", b"1.2.3.4"));
    b.extend(element(
        0x0020,
        0x0032,
        b"DS",
        format!("0\\0\\{z}").as_bytes(),
    ));
    b.extend(element(0x0020, 0x0037, b"DS", b"1\\0\\0\\0\\1\\0"));
    b.extend(element(0x0028, 0x0002, b"US", &us(1)));
    for e in extra {
        b.extend_from_slice(e);
    }
    b.extend(element(0x0028, 0x0010, b"US", &us(rows)));
    b.extend(element(0x0028, 0x0011, b"US", &us(cols)));
    b.extend(element(0x0028, 0x0100, b"US", &us(16)));
    b.extend(element(0x0028, 0x0101, b"US", &us(16)));
    b.extend(element(0x0028, 0x0103, b"US", &us(0)));
    b
}

const EXPLICIT: &str = "1.2.840.10008.1.2.1";

#[test]
fn dicom_written_here_reads_back() {
    let dir = TempDir::new("dicom-ok");
    for z in 0..3u16 {
        let mut body = image_header(2, 3, z as f64 * 2.0, &[]);
        let px: Vec<u8> = (0..6u16).flat_map(|v| (v + 10 * z).to_le_bytes()).collect();
        body.extend(element(0x7FE0, 0x0010, b"OW", &px));
        dir.write(&format!("f{z}"), &dicom_file(EXPLICIT, &body));
    }
    let v = load(&dir.0);
    assert_eq!(v.dims, [3, 2, 3]);
    assert_eq!(v.scalar_type(), ScalarType::U16);
    check_voxels(&v, 0.0, |i, j, k| (i + 3 * j + 10 * k) as f64);
}

#[test]
fn dicom_bad_files_fail_fast_naming_the_problem() {
    let dir = TempDir::new("dicom-bad");
    let px: Vec<u8> = vec![0; 12];
    let good = {
        let mut body = image_header(2, 3, 0.0, &[]);
        body.extend(element(0x7FE0, 0x0010, b"OW", &px));
        dicom_file(EXPLICIT, &body)
    };
    // Truncated inside the pixel data.
    let p = dir.write("truncated/t.dcm", &good[..good.len() - 5]);
    expect_load_err(&p, &["truncated"]);
    // An element that claims 4 GB.
    let mut lie = good.clone();
    let at = lie.len() - 12 - 4; // the pixel data's length field
    lie[at..at + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let p = dir.write("lie/l.dcm", &lie);
    expect_load_err(&p, &["claims 4294967280 bytes"]);
    // A text element with an absurd 16-bit length in the middle of the header.
    let mut body = image_header(2, 3, 0.0, &[]);
    let mut bad = element(0x0008, 0x103E, b"LO", b"desc");
    bad[6..8].copy_from_slice(&0xFFF0u16.to_le_bytes());
    body.splice(0..0, bad);
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("lie16/l.dcm", &dicom_file(EXPLICIT, &body));
    expect_load_err(&p, &["claims 65520 bytes"]);
    // Rows and columns the pixel data cannot hold.
    let mut body = image_header(65535, 65535, 0.0, &[]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("huge/h.dcm", &dicom_file(EXPLICIT, &body));
    expect_load_err(&p, &["truncated"]);
    // An absurd number of frames.
    let mut body = image_header(2, 3, 0.0, &[element(0x0028, 0x0008, b"IS", b"16000000")]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("frames/f.dcm", &dicom_file(EXPLICIT, &body));
    expect_load_err(&p, &["NumberOfFrames 16000000"]);
    // An unsupported transfer syntax is named.
    let mut body = image_header(2, 3, 0.0, &[]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("j2k/j.dcm", &dicom_file("1.2.840.10008.1.2.4.90", &body));
    expect_load_err(
        &p,
        &["1.2.840.10008.1.2.4.90", "JPEG 2000", "not supported"],
    );
    // A colour image.
    let mut body = image_header(2, 3, 0.0, &[]);
    let spp = body.len() - 5 * 10 - 2; // SamplesPerPixel's value
    body[spp..spp + 2].copy_from_slice(&3u16.to_le_bytes());
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("rgb/c.dcm", &dicom_file(EXPLICIT, &body));
    expect_load_err(&p, &["colour"]);
    // Sequences nested past the limit.
    let mut nested = element(0x0008, 0x0008, b"CS", b"X");
    for _ in 0..40 {
        let mut item = vec![0xFE, 0xFF, 0x00, 0xE0];
        item.extend_from_slice(&(nested.len() as u32).to_le_bytes());
        item.extend_from_slice(&nested);
        nested = element(0x0040, 0x0275, b"SQ", &item);
    }
    let mut body = nested;
    body.extend(image_header(2, 3, 0.0, &[]));
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let p = dir.write("deep/d.dcm", &dicom_file(EXPLICIT, &body));
    expect_load_err(&p, &["nest deeper"]);
    // RLE whose header claims a huge image from a few bytes (a bomb).
    let mut body = image_header(60000, 60000, 0.0, &[]);
    let mut rle = vec![0u8; 64];
    rle[0..4].copy_from_slice(&2u32.to_le_bytes());
    rle[4..8].copy_from_slice(&64u32.to_le_bytes());
    rle[8..12].copy_from_slice(&66u32.to_le_bytes());
    rle.extend_from_slice(&[0x81, 0, 0x81, 0]);
    let mut encaps = Vec::new();
    for frag in [&[][..], &rle[..]] {
        encaps.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0]);
        encaps.extend_from_slice(&(frag.len() as u32).to_le_bytes());
        encaps.extend_from_slice(frag);
    }
    encaps.extend_from_slice(&[0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
    body.extend_from_slice(&[0xE0, 0x7F, 0x10, 0x00]);
    body.extend_from_slice(b"OB\0\0");
    body.extend_from_slice(&0xFFFF_FFFFu32.to_le_bytes());
    body.extend_from_slice(&encaps);
    let p = dir.write("rle_bomb/r.dcm", &dicom_file("1.2.840.10008.1.2.5", &body));
    expect_load_err(&p, &["RLE data", "cannot hold"]);
    // Deflate bomb: a data set that inflates far past what its header needs.
    let mut body = image_header(2, 3, 0.0, &[]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &px));
    let mut raw = body.clone();
    raw.extend(element(0x0009, 0x0010, b"UN", &vec![0u8; 64 << 20]));
    let deflated = {
        use std::io::Write;
        let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(&raw).unwrap();
        enc.finish().unwrap()
    };
    let p = dir.write(
        "deflate_bomb/d.dcm",
        &dicom_file("1.2.840.10008.1.2.1.99", &deflated),
    );
    // The header is read and the pixels are there: the trailing 64 MiB are
    // never inflated.
    let start = Instant::now();
    let v = load(&p);
    assert!(start.elapsed() < Duration::from_secs(1));
    assert_eq!(v.dims, [3, 2, 1]);
}

#[test]
fn dicom_folder_of_junk_fails_fast_and_skips_junk_beside_a_series() {
    let dir = TempDir::new("dicom-junk");
    for n in 0..3000 {
        dir.write(&format!("junk/{n}.txt"), b"hello, not dicom at all");
    }
    let junk = dir.path("junk");
    // A folder of junk is no known volume.
    expect_load_err(&junk, &["holds no volume"]);
    // A DICOM file among the junk: the series opens quickly.
    let mut body = image_header(2, 3, 0.0, &[]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &[1u8; 12]));
    dir.write("junk/zzz_image", &dicom_file(EXPLICIT, &body));
    let start = Instant::now();
    let v = load(&junk);
    assert!(start.elapsed() < Duration::from_secs(2));
    assert_eq!(v.dims, [3, 2, 1]);
    // A DICOM file that is not an image (no pixel data) beside it is noted.
    dir.write(
        "junk/report.dcm",
        &dicom_file(EXPLICIT, &element(0x0020, 0x000E, b"UI", b"1.2.3.4")),
    );
    let v = load(&junk);
    assert!(note(&v, "skipped files").unwrap().contains("no pixel data"));
}

// ------------------------------------------------------------------- TIFF

fn ramp(scale: f64, offset: f64) -> impl Fn(usize, usize, usize) -> f64 {
    move |i, j, k| offset + scale * (100 * k + 10 * j + i) as f64
}

#[test]
fn tiff_stacks_each_compression_type_tiles_bigtiff() {
    for name in [
        "stack_none",
        "stack_lzw",
        "stack_zlib",
        "stack_packbits",
        "bigtiff",
    ] {
        let p = fixture(&format!("tiff/{name}.tif"));
        assert_eq!(formats::detect(&p).unwrap(), Format::Tiff, "{name}");
        let v = load(&p);
        assert_eq!(v.name, name);
        assert_eq!(v.dims, [8, 6, 3], "{name}");
        assert_eq!(v.scalar_type(), ScalarType::U16, "{name}");
        check_voxels(&v, 0.0, ramp(7.0, 0.0));
    }
    let v = load(&fixture("tiff/stack_zlib_predictor.tif"));
    assert_eq!(v.scalar_type(), ScalarType::I16);
    check_voxels(&v, 0.0, ramp(3.0, -500.0));
    for (ty, st, scale, offset) in [
        ("uint8", ScalarType::U8, 1.0, 0.0),
        ("int16", ScalarType::I16, 5.0, -1000.0),
        ("uint32", ScalarType::U32, 100000.0, 7.0),
        ("int32", ScalarType::I32, -3000.0, 11.0),
        ("float32", ScalarType::F32, 0.25, -2.0),
        ("float64", ScalarType::F64, 0.5, 1e6),
    ] {
        let v = load(&fixture(&format!("tiff/type_{ty}.tif")));
        assert_eq!(v.scalar_type(), st, "{ty}");
        let f = ramp(scale, offset);
        // numpy's astype wraps the ramp's 256 and 257 in uint8.
        let wrap = if st == ScalarType::U8 {
            256.0
        } else {
            f64::INFINITY
        };
        check_voxels(&v, 0.0, |i, j, k| f(i, j, k) % wrap);
    }
    let v = load(&fixture("tiff/tiled.tif"));
    assert_eq!(v.dims, [24, 20, 2]);
    check_voxels(&v, 0.0, ramp(1.0, 0.0));
}

/// The hyperstack's voxel for channel c, time t.
fn hyper(c: usize, t: usize) -> impl Fn(usize, usize, usize) -> f64 {
    move |i, j, z| (100 * z + 10 * j + i + 1000 * c + 5000 * t) as f64
}

#[test]
fn tiff_imagej_hyperstack() {
    let p = fixture("tiff/imagej_hyperstack.tif");
    let v = load(&p);
    assert_eq!(v.dims, [8, 6, 3]);
    assert!(close3(v.spacing, [0.25, 0.5, 2.5]), "{:?}", v.spacing);
    check_voxels(&v, 0.0, hyper(0, 0));
    let progress = AtomicUsize::new(0);
    let v = formats::load_with(
        &p,
        &ReadOptions {
            channel: Some(1),
            time: Some(1),
            ..Default::default()
        },
        &|done, total| {
            assert_eq!(total, 3);
            progress.store(done as usize, Ordering::Relaxed);
        },
    )
    .unwrap();
    assert_eq!(progress.load(Ordering::Relaxed), 3);
    check_voxels(&v, 0.0, hyper(1, 1));
    assert!(all_notes(&v).contains("2 channel(s), 3 slice(s), 2 frame(s)"));
    expect_load_err_opts(
        &p,
        &ReadOptions {
            channel: Some(2),
            ..Default::default()
        },
        &["channel 2 does not exist"],
    );
    expect_load_err_opts(
        &p,
        &ReadOptions {
            time: Some(5),
            ..Default::default()
        },
        &["time 5 does not exist"],
    );
}

#[test]
fn tiff_ome() {
    let p = fixture("tiff/ome.ome.tif");
    let v = load(&p);
    assert_eq!(v.name, "ome");
    assert_eq!(v.dims, [8, 6, 3]);
    assert!(close3(v.spacing, [0.3, 0.4, 1.5]), "{:?}", v.spacing);
    check_voxels(&v, 0.0, hyper(0, 0));
    for (c, t) in [(1, 0), (0, 1), (1, 1)] {
        let v = load_opts(
            &p,
            &ReadOptions {
                channel: Some(c),
                time: Some(t),
                ..Default::default()
            },
        );
        check_voxels(&v, 0.0, hyper(c, t));
    }
}

#[test]
fn tiff_folder_of_slices_in_natural_order() {
    let dir = fixture("tiff/slices");
    assert_eq!(formats::detect(&dir).unwrap(), Format::Tiff);
    let v = load(&dir);
    assert_eq!(v.name, "slices");
    assert_eq!(v.dims, [4, 3, 11]);
    check_voxels(&v, 0.0, |i, j, k| (10 * j + i + 20 * k) as f64);
    // A slice of another size is named.
    let tmp = TempDir::new("tiff-slices");
    let copy = copy_fixture("tiff/slices", &tmp, "slices");
    std::fs::copy(fixture("tiff/stack_none.tif"), copy.join("slice_5.tif")).unwrap();
    expect_err_with(
        &copy.join("slice_5.tif"),
        &["the slices must agree"],
        || formats::load(&copy),
    );
}

/// A classic little-endian TIFF with one page of one strip.
fn tiff_file(
    w: u32,
    h: u32,
    bits: u16,
    compression: u16,
    strip: &[u8],
    count: Option<u32>,
) -> Vec<u8> {
    let entries: Vec<(u16, u16, u32, u32)> = vec![
        (256, 4, 1, w),
        (257, 4, 1, h),
        (258, 3, 1, bits as u32),
        (259, 3, 1, compression as u32),
        (262, 3, 1, 1),
        (273, 4, 1, 0), // strip offset, patched below
        (277, 3, 1, 1),
        (278, 4, 1, h),
        (279, 4, 1, count.unwrap_or(strip.len() as u32)),
    ];
    let ifd_at = 8u32;
    let ifd_len = 2 + 12 * entries.len() as u32 + 4;
    let data_at = ifd_at + ifd_len;
    let mut out = b"II*\0".to_vec();
    out.extend_from_slice(&ifd_at.to_le_bytes());
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, ty, n, v) in entries {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&n.to_le_bytes());
        let v = if tag == 273 { data_at } else { v };
        if ty == 3 {
            out.extend_from_slice(&(v as u16).to_le_bytes());
            out.extend_from_slice(&[0, 0]);
        } else {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(strip);
    out
}

fn zlib(data: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

#[test]
fn tiff_bad_files_fail_fast_naming_the_problem() {
    let dir = TempDir::new("tiff-bad");
    // Written here and read back, to check the builder.
    let p = dir.write(
        "ok.tif",
        &tiff_file(4, 2, 8, 1, &[1, 2, 3, 4, 5, 6, 7, 8], None),
    );
    assert_eq!(load(&p).dims, [4, 2, 1]);
    // Truncated: the strip runs past the end of the file.
    let p = dir.write("trunc.tif", &tiff_file(4, 2, 8, 1, &[1, 2, 3], Some(8)));
    expect_load_err(&p, &["past the end of the file"]);
    // A file cut inside its header.
    let whole = std::fs::read(fixture("tiff/stack_lzw.tif")).unwrap();
    let p = dir.write("cut.tif", &whole[..40]);
    expect_load_err(&p, &[]);
    // Absurd dimensions from a few bytes.
    let p = dir.write(
        "huge.tif",
        &tiff_file(1 << 30, 1 << 30, 16, 1, &[0; 16], None),
    );
    expect_load_err(&p, &[]);
    // A deflate bomb whose header claims a huge page.
    let p = dir.write(
        "bomb_big.tif",
        &tiff_file(60000, 60000, 8, 8, &zlib(&[0; 1 << 16]), None),
    );
    expect_load_err(&p, &["compression bomb"]);
    // A deflate bomb whose header claims a small page: only the page is inflated.
    let bomb = zlib(&vec![0u8; 256 << 20]);
    let p = dir.write("bomb_small.tif", &tiff_file(8, 8, 8, 8, &bomb, None));
    let start = Instant::now();
    let r = formats::load(&p);
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(r.unwrap().dims, [8, 8, 1]);
    // Corrupt compressed data.
    let p = dir.write(
        "corrupt_zlib.tif",
        &tiff_file(8, 8, 8, 8, &[0x78, 0x9c, 0xff, 0xff, 0x12, 0x34], None),
    );
    expect_load_err(&p, &["page 1"]);
    let p = dir.write("corrupt_lzw.tif", &tiff_file(8, 8, 8, 5, &[0xff; 7], None));
    expect_load_err(&p, &["page 1"]);
    // An unsupported compression is named.
    let p = dir.write("jpeg.tif", &tiff_file(8, 8, 8, 7, &[0; 64], None));
    expect_load_err(&p, &["compression 7 is not supported"]);
    // Pages that disagree.
    let mut two = tiff_file(4, 2, 8, 1, &[0; 8], None);
    let second = tiff_file(2, 2, 8, 1, &[0; 4], None);
    let base = two.len() as u32;
    // Link the first IFD to a second one appended after it (offsets shifted).
    let next_at = 8 + 2 + 12 * 9;
    two[next_at..next_at + 4].copy_from_slice(&(base + 8).to_le_bytes());
    let mut ifd2 = second[8..].to_vec();
    // Patch the second IFD's strip offset (entry 6, value field).
    let off_field = 2 + 12 * 5 + 8;
    let data2 = base + 8 + (2 + 12 * 9 + 4);
    ifd2[off_field..off_field + 4].copy_from_slice(&data2.to_le_bytes());
    two.extend_from_slice(&[0; 8]);
    two.extend_from_slice(&ifd2);
    let p = dir.write("mixed.tif", &two);
    expect_load_err(&p, &["page 2 is 2×2", "must agree"]);
}

// --------------------------------------------------------------- OME-Zarr

/// The per-codec fixtures: v = 100 z + 10 y + x - 300 as i16, the chunk at
/// [0:4, 0:4, 0:5] (z, y, x) all zero (left out by zarr-python).
fn codec_fixture(i: usize, j: usize, k: usize) -> f64 {
    if k < 4 && j < 4 && i < 5 {
        0.0
    } else {
        (100 * k + 10 * j + i) as f64 - 300.0
    }
}

#[test]
fn zarr_each_codec_v2_and_v3() {
    for name in [
        "v2_zstd",
        "v2_gzip",
        "v2_zlib",
        "v2_blosc_lz4",
        "v2_blosc_lz4hc",
        "v2_blosc_zlib_noshuffle",
        "v2_blosc_zstd_blocks",
        "v2_none",
        "v3_zstd",
        "v3_gzip_crc32c",
        "v3_blosc",
        "v3_big_endian",
        "v3_sharded",
    ] {
        let p = fixture(&format!("zarr/{name}.zarr"));
        assert_eq!(formats::detect(&p).unwrap(), Format::OmeZarr, "{name}");
        let v = load(&p);
        assert_eq!(v.name, name);
        assert_eq!(v.dims, [12, 10, 6], "{name}");
        assert_eq!(v.spacing, [0.75, 1.5, 3.0], "{name}");
        assert_eq!(v.scalar_type(), ScalarType::I16, "{name}");
        check_voxels(&v, 0.0, codec_fixture);
    }
    // A plain array (no OME metadata) reads as z, y, x; so does its .zarray.
    let plain = fixture("zarr/v2_zstd.zarr/0");
    assert_eq!(formats::detect(&plain).unwrap(), Format::OmeZarr);
    let v = load(&plain);
    assert_eq!(v.dims, [12, 10, 6]);
    assert_eq!(v.spacing, [1.0; 3]);
    check_voxels(&v, 0.0, codec_fixture);
    assert_eq!(load(&plain.join(".zarray")).dims, [12, 10, 6]);
    // The all-zero chunk was left out: the reader filled it.
    assert!(!fixture("zarr/v2_zstd.zarr/0/0/0/0").exists());
}

#[test]
fn zarr_ome_zarr_py_v04_and_v05_levels_channels_time() {
    for name in [
        "omezarr_v04.ome.zarr",
        "omezarr_v05.ome.zarr",
        "omezarr_v05_sharded.ome.zarr",
    ] {
        let p = fixture(&format!("zarr/{name}"));
        assert_eq!(formats::detect(&p).unwrap(), Format::OmeZarr);
        let v = load(&p);
        assert_eq!(v.name, name.trim_end_matches(".ome.zarr"));
        assert_eq!(v.dims, [12, 10, 6], "{name}");
        assert_eq!(v.spacing, [0.25, 0.5, 2.0], "{name}");
        assert_eq!(v.scalar_type(), ScalarType::U16);
        check_voxels(&v, 0.0, hyper(0, 0));
        let levels = note(&v, "levels").unwrap();
        assert!(levels.contains("2 resolution level(s)"), "{levels}");
        assert!(levels.contains("1: 6×5×6"), "{levels}");
        assert!(note(&v, "channels").unwrap().starts_with('2'));
        for (c, t) in [(1, 0), (0, 1), (1, 1)] {
            let v = load_opts(
                &p,
                &ReadOptions {
                    channel: Some(c),
                    time: Some(t),
                    ..Default::default()
                },
            );
            check_voxels(&v, 0.0, hyper(c, t));
        }
        let l1 = load_opts(
            &p,
            &ReadOptions {
                level: Some(1),
                ..Default::default()
            },
        );
        assert_eq!(l1.dims, [6, 5, 6]);
        assert_eq!(l1.spacing, [0.5, 1.0, 2.0]);
        assert_eq!(l1.value(0, 0, 1), 106.0);
        assert_eq!(l1.value(3, 2, 1), 151.0);
        expect_load_err_opts(
            &p,
            &ReadOptions {
                level: Some(2),
                ..Default::default()
            },
            &["level 2 does not exist"],
        );
        expect_load_err_opts(
            &p,
            &ReadOptions {
                channel: Some(2),
                ..Default::default()
            },
            &["channel 2 does not exist"],
        );
    }
}

#[test]
fn zarr_writer_round_trip_with_pyramid_and_orientation() {
    let dir = TempDir::new("zarr-write");
    let v = Volume::from_f32("w", [150, 70, 9], [0.5, 0.25, 2.0], |i, j, k| {
        (i as f32) * 0.5 - (j as f32) * 2.0 + (k * k) as f32
    })
    .unwrap();
    // As u16 (integer type with rounding) and f32.
    let u = Volume::new(
        "w16",
        v.dims,
        v.spacing,
        voxray_core::VoxelData::U16(
            (0..v.voxel_count())
                .map(|n| (n % 60000) as u16)
                .collect::<Vec<_>>()
                .into(),
        ),
    )
    .unwrap()
    .with_orientation(voxray_core::volume::Orientation {
        origin: [10.0, -5.0, 3.5],
        directions: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    })
    .unwrap();
    for (vol, comp) in [
        (&v, formats::zarr::Compression::Zstd),
        (&u, formats::zarr::Compression::Blosc),
        (&u, formats::zarr::Compression::None),
    ] {
        let out = dir.path(&format!("{}_{comp:?}.ome.zarr", vol.name));
        formats::zarr::write(
            &out,
            vol,
            &formats::zarr::WriteOptions {
                compression: comp,
                ..Default::default()
            },
        )
        .unwrap();
        let back = load(&out);
        assert_eq!(back.data, vol.data, "{comp:?}");
        assert_eq!(back.dims, vol.dims);
        assert_eq!(back.spacing, vol.spacing);
        assert_eq!(back.orientation, vol.orientation);
        // Levels: 150 → 75 → 38 (≤ 64 along the longest axis).
        let levels = note(&back, "levels").unwrap();
        assert!(levels.contains("3 resolution level(s)"), "{levels}");
        let l2 = load_opts(
            &out,
            &ReadOptions {
                level: Some(2),
                ..Default::default()
            },
        );
        assert_eq!(l2.dims, [38, 18, 3]);
        assert_eq!(l2.spacing, [2.0, 1.0, 8.0]);
        if let Some(o) = vol.orientation {
            // The coarse voxel (0,0,0) is centred on the 4×4×4 it averages.
            let got = l2.orientation.unwrap().origin;
            let want = [
                o.origin[0] - 0.375,
                o.origin[1] + 0.75 * 1.0,
                o.origin[2] + 3.0,
            ];
            assert!(close3(got, want), "{got:?} vs {want:?}");
        }
        if comp == formats::zarr::Compression::Zstd {
            // Level 1 voxel (0,0,0) is the mean of the 2×2×2 block.
            let l1 = load_opts(
                &out,
                &ReadOptions {
                    level: Some(1),
                    ..Default::default()
                },
            );
            let mut mean = 0.0;
            for (i, j, k) in [
                (0, 0, 0),
                (1, 0, 0),
                (0, 1, 0),
                (1, 1, 0),
                (0, 0, 1),
                (1, 0, 1),
                (0, 1, 1),
                (1, 1, 1),
            ] {
                mean += vol.value(i, j, k) / 8.0;
            }
            assert!((l1.value(0, 0, 0) - mean).abs() < 1e-5);
        }
    }
    // `VOXRAY_KEEP_ZARR=DIR` keeps copies for `make_b.py check DIR/...`.
    if let Ok(keep) = std::env::var("VOXRAY_KEEP_ZARR") {
        for (vol, comp) in [
            (&v, formats::zarr::Compression::Zstd),
            (&u, formats::zarr::Compression::Blosc),
        ] {
            let opts = formats::zarr::WriteOptions {
                compression: comp,
                ..Default::default()
            };
            let out = Path::new(&keep).join(format!("{}_{comp:?}.ome.zarr", vol.name));
            formats::zarr::write(&out, vol, &opts).unwrap();
        }
    }
    // A folder that is something else is not overwritten.
    let other = dir.write("other/keep.txt", b"mine");
    let err = formats::zarr::write(dir.path("other"), &v, &Default::default()).unwrap_err();
    assert!(err.to_string().contains("not overwritten"), "{err}");
    assert!(other.exists());
}

#[test]
fn zarr_shared_volume_round_trip() {
    let Some(shared) = voxray_core::shared_data_dir() else {
        println!("skipping: shared data not found (set VOXRAY_SHARED_DATA)");
        return;
    };
    let src = shared.join("volumes/bucky.nrrd");
    if !src.exists() {
        println!("skipping: {} not found", src.display());
        return;
    }
    let v = load(&src);
    let dir = TempDir::new("zarr-shared");
    let out = dir.path("bucky.ome.zarr");
    formats::zarr::write(&out, &v, &Default::default()).unwrap();
    let back = load(&out);
    assert_eq!(back.data, v.data);
    assert_eq!(back.spacing, v.spacing);
}

/// Copies the `v2_zstd` fixture and replaces one chunk or the metadata.
fn broken_zarr(dir: &TempDir, name: &str) -> PathBuf {
    copy_fixture("zarr/v2_zstd.zarr", dir, name)
}

#[test]
fn zarr_bad_files_fail_fast_naming_the_problem() {
    let dir = TempDir::new("zarr-bad");
    // A corrupt chunk.
    let z = broken_zarr(&dir, "corrupt.zarr");
    let chunk = z.join("0/1/1/1");
    std::fs::write(&chunk, b"\x28\xb5\x2f\xfdgarbage garbage garbage").unwrap();
    expect_err_with(&chunk, &["zstd"], || formats::load(&z));
    // A truncated chunk.
    let z = broken_zarr(&dir, "trunc.zarr");
    let chunk = z.join("0/1/1/1");
    let bytes = std::fs::read(&chunk).unwrap();
    std::fs::write(&chunk, &bytes[..bytes.len() / 2]).unwrap();
    expect_err_with(&chunk, &[], || formats::load(&z));
    // Compression bombs whose metadata claims small chunks: zstd, gzip, zlib, blosc.
    let big = vec![0u8; 16 << 20];
    let bombs: Vec<(&str, &str, Vec<u8>)> = vec![
        ("zstd", r#"{"id":"zstd","level":1}"#, ruzstd_compress(&big)),
        ("gzip", r#"{"id":"gzip","level":1}"#, gzip_bytes(&big)),
        ("zlib", r#"{"id":"zlib","level":1}"#, zlib(&big)),
        (
            "blosc",
            r#"{"id":"blosc","cname":"zlib","clevel":1,"shuffle":0}"#,
            blosc_bomb(&zlib(&big)),
        ),
    ];
    for (what, compressor, payload) in bombs {
        let z = broken_zarr(&dir, &format!("bomb_{what}.zarr"));
        let meta = z.join("0/.zarray");
        let text = std::fs::read_to_string(&meta).unwrap();
        let j: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut j = j;
        j["compressor"] = serde_json::from_str(compressor).unwrap();
        std::fs::write(&meta, j.to_string()).unwrap();
        // Only the bomb is left among the chunks.
        for c in ["0", "1"] {
            std::fs::remove_dir_all(z.join("0").join(c)).unwrap();
        }
        let chunk = z.join("0/1/1/1");
        std::fs::create_dir_all(chunk.parent().unwrap()).unwrap();
        std::fs::write(&chunk, &payload).unwrap();
        expect_err_with(&chunk, &["bomb"], || formats::load(&z));
    }
    // Metadata that lies: absurd shape, absurd chunks, wrong dimensions.
    for (name, shape, chunks, needle) in [
        (
            "shape.zarr",
            "[1000000, 1000000, 1000000]",
            "[4, 4, 5]",
            "chunks",
        ),
        (
            "chunks.zarr",
            "[6, 10, 12]",
            "[4000000000, 4000000000, 5]",
            "absurdly large",
        ),
        ("dims.zarr", "[6, 10]", "[4, 4]", "dimensions"),
    ] {
        let z = broken_zarr(&dir, name);
        let meta = z.join("0/.zarray");
        let mut j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
        j["shape"] = serde_json::from_str(shape).unwrap();
        j["chunks"] = serde_json::from_str(chunks).unwrap();
        std::fs::write(&meta, j.to_string()).unwrap();
        let named = if name == "dims.zarr" {
            z.join("0")
        } else {
            meta.clone()
        };
        let named = if name == "shape.zarr" {
            z.join("0")
        } else {
            named
        };
        expect_err_with(&named, &[needle], || formats::load(&z));
    }
    // Metadata that is not JSON, and a level path leaving the folder.
    let z = broken_zarr(&dir, "json.zarr");
    std::fs::write(z.join(".zattrs"), b"{not json").unwrap();
    expect_err_with(&z.join(".zattrs"), &["not valid JSON"], || {
        formats::load(&z)
    });
    let z = broken_zarr(&dir, "escape.zarr");
    let attrs = std::fs::read_to_string(z.join(".zattrs")).unwrap();
    std::fs::write(z.join(".zattrs"), attrs.replace("\"0\"", "\"../../etc\"")).unwrap();
    expect_load_err(&z, &["leaves the image folder"]);
    // Shards: one too short for its index, one whose index points past its end.
    let z = copy_fixture("zarr/v3_sharded.zarr", &dir, "shard_short.zarr");
    let shard = z.join("0/c/0/0/0");
    std::fs::write(&shard, [1u8; 10]).unwrap();
    expect_err_with(&shard, &["cannot hold its index"], || formats::load(&z));
    let z = copy_fixture("zarr/v3_sharded.zarr", &dir, "shard_lie.zarr");
    let shard = z.join("0/c/0/0/0");
    let mut bytes = std::fs::read(&shard).unwrap();
    let at = bytes.len() - 4 - 16 * 8; // the first inner chunk's offset
    bytes[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    std::fs::write(&shard, &bytes).unwrap();
    expect_err_with(&shard, &["past the end of the shard"], || formats::load(&z));
    // A chunk file far larger than any chunk.
    let z = broken_zarr(&dir, "huge_chunk.zarr");
    let chunk = z.join("0/1/1/1");
    std::fs::write(&chunk, vec![7u8; 1 << 20]).unwrap();
    expect_err_with(&chunk, &["more than a chunk"], || formats::load(&z));
}

fn ruzstd_compress(data: &[u8]) -> Vec<u8> {
    // zstd frames from the writer's own encoder (the writer writes them).
    let dir = TempDir::new("zstd-bomb");
    let v = Volume::new(
        "b",
        [2048, 2048, data.len() / (2048 * 2048)],
        [1.0; 3],
        voxray_core::VoxelData::U8(data.to_vec().into()),
    )
    .unwrap();
    let out = dir.path("b.zarr");
    formats::zarr::write(
        &out,
        &v,
        &formats::zarr::WriteOptions {
            chunk: 2048,
            coarsest: usize::MAX,
            ..Default::default()
        },
    )
    .unwrap();
    std::fs::read(out.join("0/0/0/0")).unwrap()
}

fn gzip_bytes(data: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

/// A Blosc header claiming `data` holds 16 MiB in one zlib-compressed block.
fn blosc_bomb(zlib_block: &[u8]) -> Vec<u8> {
    let n: u32 = 16 << 20;
    let mut out = vec![2u8, 1, 0x10 | (3 << 5), 1];
    out.extend_from_slice(&n.to_le_bytes());
    out.extend_from_slice(&n.to_le_bytes());
    out.extend_from_slice(&((16 + 4 + 4 + zlib_block.len()) as u32).to_le_bytes());
    out.extend_from_slice(&20u32.to_le_bytes());
    out.extend_from_slice(&(zlib_block.len() as u32).to_le_bytes());
    out.extend_from_slice(zlib_block);
    out
}

// ------------------------------------------------------------ fuzz regressions

/// Replays every input under `tests/fuzz_regressions/<target>/` through the
/// entry point its fuzz target drives: each must give a volume or an error,
/// never a panic, and quickly.
#[test]
fn fuzz_regressions_replay() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions");
    let mut replayed = 0;
    for target in ["fuzz_dicom", "fuzz_tiff", "fuzz_zarr_meta"] {
        let dir = root.join(target);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
        files.sort();
        for f in files {
            let data = std::fs::read(&f).unwrap();
            let start = Instant::now();
            let r = std::panic::catch_unwind(|| match target {
                "fuzz_dicom" => {
                    formats::dicom::from_bytes(Path::new("fuzz.dcm"), data.clone()).map(|_| ())
                }
                "fuzz_tiff" => {
                    formats::tiff::from_bytes(Path::new("fuzz.tif"), &data, &ReadOptions::default())
                        .map(|_| ())
                }
                _ => formats::zarr::fuzz_input(&data).map(|_| ()),
            });
            assert!(r.is_ok(), "{} panicked", f.display());
            assert!(
                start.elapsed() < Duration::from_secs(2),
                "{} took {:?}",
                f.display(),
                start.elapsed()
            );
            replayed += 1;
        }
    }
    println!("replayed {replayed} fuzz regression inputs");
}

/// Damages every fixture file in a few ways (cut short, bytes flipped in the
/// middle, the second half zeroed); each damaged copy must load or fail
/// naming itself, within a second, without a panic.
#[test]
fn damaged_fixtures_fail_cleanly() {
    let dir = TempDir::new("damaged");
    let mut files: Vec<PathBuf> = Vec::new();
    for sub in [
        "dicom/rle",
        "dicom/deflate",
        "dicom/jpeg_baseline",
        "dicom/jpeg_lossless_sv1",
        "dicom/enhanced",
        "tiff",
    ] {
        for e in std::fs::read_dir(fixture(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                files.push(p);
            }
        }
    }
    let mut checked = 0;
    for src in &files {
        let bytes = std::fs::read(src).unwrap();
        let n = bytes.len();
        let mut damages: Vec<(&str, Vec<u8>)> = vec![
            ("cut", bytes[..n * 2 / 3].to_vec()),
            ("zeroed", {
                let mut b = bytes.clone();
                b[n / 2..].iter_mut().for_each(|x| *x = 0);
                b
            }),
        ];
        for at in [n / 3, n / 2, n * 3 / 4, n - 8] {
            let mut b = bytes.clone();
            for x in &mut b[at..(at + 6).min(n)] {
                *x ^= 0xA5;
            }
            damages.push(("flipped", b));
        }
        for (i, (what, b)) in damages.into_iter().enumerate() {
            let name = format!("{what}{i}_{}", src.file_name().unwrap().to_string_lossy());
            // Alone in a folder, so a DICOM file does not pick up its series.
            let p = dir.write(&format!("{checked}/{name}"), &b);
            let start = Instant::now();
            let r = std::panic::catch_unwind(|| formats::load(&p));
            assert!(r.is_ok(), "{} panicked", p.display());
            assert!(
                start.elapsed() < Duration::from_secs(1),
                "{} was slow",
                p.display()
            );
            if let Ok(Err(e)) = r {
                let folder = p.parent().unwrap().display().to_string();
                assert!(e.to_string().contains(&folder), "{}: {e}", p.display());
            }
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}

/// The brief's worst case, run by hand (`cargo test -p voxray-core --test
/// formats_b -- --ignored`): 100 000 junk files beside one DICOM image.
#[test]
#[ignore]
fn dicom_folder_of_100k_junk_files() {
    let dir = TempDir::new("dicom-100k");
    let junk = dir.path("junk");
    std::fs::create_dir_all(&junk).unwrap();
    for n in 0..100_000 {
        std::fs::write(junk.join(format!("{n}.txt")), b"not dicom").unwrap();
    }
    let mut body = image_header(2, 3, 0.0, &[]);
    body.extend(element(0x7FE0, 0x0010, b"OW", &[1u8; 12]));
    dir.write("junk/zzz_image", &dicom_file(EXPLICIT, &body));
    let start = Instant::now();
    let v = load(&junk);
    println!("100 000 junk files and one image: {:?}", start.elapsed());
    assert_eq!(v.dims, [3, 2, 1]);
    let empty = dir.path("junk/zzz_image");
    std::fs::remove_file(&empty).unwrap();
    let start = Instant::now();
    expect_load_err(&junk, &["holds no volume"]);
    println!("100 000 junk files alone: {:?}", start.elapsed());
}
