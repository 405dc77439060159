//! Reader tests: every shared volume against its recorded checksum, NRRD
//! variants written here, bad input (which must give an error naming the
//! file, never a panic, and fail fast), and the headerless raw reader.

use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use voxray_core::formats::{self, nrrd, raw, RawSpec};
use voxray_core::{ScalarType, Volume, VoxelData};
use voxray_testkit::TempDir;

// ---------------------------------------------------------------- helpers

/// An attached NRRD: the magic, the given header lines, an empty line, the data.
fn nrrd_file(fields: &str, data: &[u8]) -> Vec<u8> {
    let mut out = format!("NRRD0004\n{}\n\n", fields.trim_end()).into_bytes();
    out.extend_from_slice(data);
    out
}

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(data).unwrap();
    enc.finish().unwrap()
}

/// Deterministic bytes that do not compress (xorshift).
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

fn load_ok(path: &Path) -> Volume {
    match formats::load(path) {
        Ok(v) => v,
        Err(e) => panic!("{} should load, got error: {e}", path.display()),
    }
}

/// Runs a reader that must fail: no panic, an error whose text names `named`
/// (the file at fault) and contains `needle`. Returns the message.
fn expect_err_with<T>(
    named: &Path,
    needle: &str,
    f: impl FnOnce() -> voxray_core::Result<T>,
) -> String {
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    let msg = match result {
        Err(_) => panic!(
            "reader panicked on {} (expected an error containing '{needle}')",
            named.display()
        ),
        Ok(Ok(_)) => panic!(
            "{} was read, expected an error containing '{needle}'",
            named.display()
        ),
        Ok(Err(e)) => e.to_string(),
    };
    let shown = named.display().to_string();
    assert!(msg.contains(&shown), "error should name {shown}: {msg}");
    assert!(
        msg.contains(needle),
        "error should contain '{needle}': {msg}"
    );
    msg
}

/// `formats::load(path)` must fail naming `path` with `needle` in the message.
fn expect_load_err(path: &Path, needle: &str) -> String {
    expect_err_with(path, needle, || formats::load(path))
}

fn assert_same_voxels(got: &VoxelData, want: &VoxelData, what: &str) {
    assert_eq!(got.scalar_type(), want.scalar_type(), "{what}: type");
    // Compare bytes, so NaN and -0.0 count as read back exactly.
    assert_eq!(
        got.to_le_bytes(),
        want.to_le_bytes(),
        "{what}: voxels differ"
    );
}

/// Per type: the voxels as VoxelData, little-endian bytes and big-endian bytes.
/// Eight values each (extremes, zero, and a few in between), for dims 2×2×2.
fn typed_values(ty: ScalarType) -> (VoxelData, Vec<u8>, Vec<u8>) {
    macro_rules! make {
        ($t:ty, $variant:ident, [$($v:expr),* $(,)?]) => {{
            let v: Vec<$t> = vec![$($v),*];
            let le: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            let be: Vec<u8> = v.iter().flat_map(|x| x.to_be_bytes()).collect();
            (VoxelData::$variant(v.into()), le, be)
        }};
    }
    match ty {
        ScalarType::I8 => make!(i8, I8, [i8::MIN, -100, -1, 0, 1, 7, 100, i8::MAX]),
        ScalarType::U8 => make!(u8, U8, [0, 1, 2, 3, 100, 128, 200, u8::MAX]),
        ScalarType::I16 => make!(i16, I16, [i16::MIN, -1000, -1, 0, 1, 258, 12345, i16::MAX]),
        ScalarType::U16 => make!(u16, U16, [0, 1, 255, 256, 258, 4095, 40000, u16::MAX]),
        ScalarType::I32 => make!(
            i32,
            I32,
            [i32::MIN, -70000, -1, 0, 1, 16909060, 70000, i32::MAX]
        ),
        ScalarType::U32 => make!(
            u32,
            U32,
            [
                0,
                1,
                255,
                65536,
                16909060,
                3_000_000_000,
                u32::MAX - 1,
                u32::MAX
            ]
        ),
        ScalarType::F32 => make!(
            f32,
            F32,
            [
                -1.5,
                -0.0,
                0.0,
                0.1,
                3.25,
                1e-30,
                f32::MAX,
                f32::MIN_POSITIVE
            ]
        ),
        ScalarType::F64 => make!(
            f64,
            F64,
            [
                -1.5,
                -0.0,
                0.0,
                0.1,
                3.25,
                1e-300,
                f64::MAX,
                std::f64::consts::PI
            ]
        ),
    }
}

// ---------------------------------------------------------- shared volumes

fn nrrd_type_of_dtype(dtype: &str) -> Option<&'static str> {
    let t = dtype.trim();
    // Lossy previews say "float32 (zfp); original uint8": the shared .nrrd
    // stores them quantised back to the original type (its header says
    // `type: uint8`, and voxels_sha256 hashes those uint8 voxels).
    let t = match t.split_once("original") {
        Some((_, orig)) => orig.trim(),
        None => t,
    };
    ScalarType::parse(t).map(ScalarType::nrrd_name)
}

#[test]
fn every_shared_volume_matches_its_checksum() {
    let Some(shared) = voxray_testkit::skip::shared_data() else {
        return;
    };
    let mut names: Vec<String> = std::fs::read_dir(shared.join("volumes"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("nrrd"))
        .filter_map(|p| p.file_stem().and_then(|s| s.to_str()).map(String::from))
        .collect();
    names.sort();
    assert!(
        !names.is_empty(),
        "no volumes in {}",
        shared.join("volumes").display()
    );

    let mut failures: Vec<String> = Vec::new();
    let mut checked = 0;
    for name in &names {
        let path = shared.join("volumes").join(format!("{name}.nrrd"));
        let info_path = shared.join("originals").join(name).join("info.json");
        let info: serde_json::Value = match std::fs::read_to_string(&info_path)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
        {
            Ok(v) => v,
            Err(e) => {
                failures.push(format!("{name}: cannot read {}: {e}", info_path.display()));
                continue;
            }
        };
        let volume = match formats::load(&path) {
            Ok(v) => v,
            Err(e) => {
                failures.push(format!("{name}: load failed: {e}"));
                continue;
            }
        };
        let digest = {
            let bytes = volume.data.to_le_bytes();
            let d = Sha256::digest(&bytes);
            d.iter().map(|b| format!("{b:02x}")).collect::<String>()
        };
        match info["voxels_sha256"].as_str() {
            Some(want) if want.eq_ignore_ascii_case(&digest) => {}
            Some(want) => failures.push(format!(
                "{name}: voxels_sha256 {digest}, info.json says {want}"
            )),
            None => failures.push(format!("{name}: info.json has no voxels_sha256")),
        }
        let dims: Option<Vec<usize>> = info["dims"].as_array().map(|a| {
            a.iter()
                .filter_map(|d| d.as_u64().map(|d| d as usize))
                .collect()
        });
        if dims.as_deref() != Some(&volume.dims[..]) {
            failures.push(format!(
                "{name}: dims {:?}, info.json says {:?}",
                volume.dims, info["dims"]
            ));
        }
        let spacing: Option<Vec<f64>> = info["spacing"]
            .as_array()
            .map(|a| a.iter().filter_map(|s| s.as_f64()).collect());
        match spacing {
            // The shared .nrrd headers store spacing to 6 significant digits
            // (backpack: 2.49332 for 2.4933155...), so allow half a unit in
            // the 6th digit where that is more than 1e-6.
            Some(s) if s.len() == 3 => {
                if (0..3).any(|a| (volume.spacing[a] - s[a]).abs() > 1e-6f64.max(5e-6 * s[a].abs()))
                {
                    failures.push(format!(
                        "{name}: spacing {:?}, info.json says {s:?}",
                        volume.spacing
                    ));
                }
            }
            _ => failures.push(format!(
                "{name}: info.json spacing {:?} is not 3 numbers",
                info["spacing"]
            )),
        }
        let dtype = info["dtype"].as_str().unwrap_or("");
        match nrrd_type_of_dtype(dtype) {
            Some(want) if want == volume.scalar_type().nrrd_name() => {}
            Some(want) => failures.push(format!(
                "{name}: type {}, expected {want} (info.json dtype '{dtype}')",
                volume.scalar_type().nrrd_name()
            )),
            None => failures.push(format!(
                "{name}: cannot interpret info.json dtype '{dtype}'"
            )),
        }
        drop(volume);
        checked += 1;
    }
    println!("checked {checked} of {} shared volumes", names.len());
    assert!(
        failures.is_empty(),
        "{} of {} shared volumes failed:\n  {}",
        failures.len(),
        names.len(),
        failures.join("\n  ")
    );
}

// ------------------------------------------------------------ NRRD variants

#[test]
fn attached_raw_little_endian() {
    let dir = TempDir::new("raw-le");
    let vals: Vec<u16> = (0..12).map(|i| i * 1000 + 7).collect();
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    let p = dir.write(
        "le.nrrd",
        &nrrd_file(
            "type: unsigned short\ndimension: 3\nsizes: 3 2 2\nendian: little\nencoding: raw",
            &bytes,
        ),
    );
    let v = load_ok(&p);
    assert_eq!(v.dims, [3, 2, 2]);
    assert_eq!(v.spacing, [1.0, 1.0, 1.0]);
    assert_eq!(v.name, "le");
    assert_eq!(v.data, VoxelData::U16(vals.into()));
    assert_eq!(v.value_range(), (7.0, 11007.0));
    assert_eq!(v.value(2, 1, 1), 11007.0);
    assert_eq!(v.value(1, 0, 0), 1007.0);
}

#[test]
fn attached_raw_crlf_comments_and_key_values() {
    let dir = TempDir::new("crlf");
    let header =
        "NRRD0005\r\n# a comment\r\ntype: uint8\r\ndimension: 3\r\nsizes: 2 2 2\r\nunits:=mm\r\nencoding: raw\r\n\r\n";
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
    let v = load_ok(&dir.write("crlf.nrrd", &bytes));
    assert_eq!(v.data, VoxelData::U8(vec![1, 2, 3, 4, 5, 6, 7, 8].into()));
}

#[test]
fn big_endian_int16_float_double_read_back_exactly() {
    let dir = TempDir::new("be");
    for (type_name, ty) in [
        ("int16", ScalarType::I16),
        ("float", ScalarType::F32),
        ("double", ScalarType::F64),
    ] {
        let (want, _le, be) = typed_values(ty);
        let p = dir.write(
            &format!("be_{type_name}.nrrd"),
            &nrrd_file(
                &format!(
                    "type: {type_name}\ndimension: 3\nsizes: 2 2 2\nendian: big\nencoding: raw"
                ),
                &be,
            ),
        );
        let v = load_ok(&p);
        assert_eq!(v.dims, [2, 2, 2]);
        assert_same_voxels(&v.data, &want, &format!("big endian {type_name}"));
    }
    // Known values spelled out, in case typed_values and the reader share a mistake.
    let p = dir.write(
        "be_known.nrrd",
        &nrrd_file(
            "type: short\ndimension: 3\nsizes: 2 1 1\nendian: big\nencoding: raw",
            &[0x01, 0x02, 0xff, 0xfe],
        ),
    );
    assert_eq!(load_ok(&p).data, VoxelData::I16(vec![0x0102, -2].into()));
    let p = dir.write(
        "be_known_f.nrrd",
        &nrrd_file(
            "type: float\ndimension: 3\nsizes: 1 1 1\nendian: big\nencoding: raw",
            &[0x40, 0x49, 0x0f, 0xdb],
        ),
    );
    assert_eq!(
        load_ok(&p).data,
        VoxelData::F32(vec![std::f32::consts::PI].into())
    );
    let p = dir.write(
        "be_known_d.nrrd",
        &nrrd_file(
            "type: double\ndimension: 3\nsizes: 1 1 1\nendian: big\nencoding: raw",
            &[0xc0, 0x04, 0, 0, 0, 0, 0, 0],
        ),
    );
    assert_eq!(load_ok(&p).data, VoxelData::F64(vec![-2.5].into()));
}

#[test]
fn all_eight_types_and_their_aliases() {
    let dir = TempDir::new("types");
    let spellings: &[(&str, ScalarType)] = &[
        ("int8", ScalarType::I8),
        ("signed char", ScalarType::I8),
        ("int8_t", ScalarType::I8),
        ("uint8", ScalarType::U8),
        ("uchar", ScalarType::U8),
        ("unsigned char", ScalarType::U8),
        ("uint8_t", ScalarType::U8),
        ("int16", ScalarType::I16),
        ("short", ScalarType::I16),
        ("short int", ScalarType::I16),
        ("signed short", ScalarType::I16),
        ("signed short int", ScalarType::I16),
        ("int16_t", ScalarType::I16),
        ("uint16", ScalarType::U16),
        ("ushort", ScalarType::U16),
        ("unsigned short", ScalarType::U16),
        ("unsigned short int", ScalarType::U16),
        ("uint16_t", ScalarType::U16),
        ("int32", ScalarType::I32),
        ("int", ScalarType::I32),
        ("signed int", ScalarType::I32),
        ("int32_t", ScalarType::I32),
        ("uint32", ScalarType::U32),
        ("uint", ScalarType::U32),
        ("unsigned int", ScalarType::U32),
        ("uint32_t", ScalarType::U32),
        ("float", ScalarType::F32),
        ("double", ScalarType::F64),
    ];
    for ty in ScalarType::ALL {
        assert!(spellings.iter().any(|(_, t)| *t == ty), "{ty} not covered");
    }
    for (i, &(name, ty)) in spellings.iter().enumerate() {
        let (want, le, be) = typed_values(ty);
        for (endian, bytes) in [("little", &le), ("big", &be)] {
            let p = dir.write(
                &format!("t{i}_{endian}.nrrd"),
                &nrrd_file(
                    &format!(
                        "type: {name}\ndimension: 3\nsizes: 2 2 2\nendian: {endian}\nencoding: raw"
                    ),
                    bytes,
                ),
            );
            let v = load_ok(&p);
            assert_eq!(v.scalar_type(), ty, "type '{name}'");
            assert_eq!(v.scalar_type().nrrd_name(), ty.nrrd_name());
            assert_same_voxels(&v.data, &want, &format!("type '{name}', {endian} endian"));
        }
    }
}

#[test]
fn gzip_encoding() {
    let dir = TempDir::new("gzip");
    for ty in ScalarType::ALL {
        let (want, le, _) = typed_values(ty);
        let p = dir.write(
            &format!("gz_{}.nrrd", ty.nrrd_name()),
            &nrrd_file(
                &format!(
                    "type: {}\ndimension: 3\nsizes: 2 2 2\nendian: little\nencoding: gzip",
                    ty.nrrd_name()
                ),
                &gzip(&le),
            ),
        );
        assert_same_voxels(&load_ok(&p).data, &want, &format!("gzip {ty}"));
    }
    // A larger, compressible volume, "gz" spelling, big endian.
    let vals: Vec<u16> = (0..40 * 30 * 20).map(|i| (i % 977) as u16).collect();
    let be: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
    let p = dir.write(
        "big.nrrd",
        &nrrd_file(
            "type: uint16\ndimension: 3\nsizes: 40 30 20\nendian: big\nencoding: gz",
            &gzip(&be),
        ),
    );
    let v = load_ok(&p);
    assert_eq!(v.dims, [40, 30, 20]);
    assert_eq!(v.data, VoxelData::U16(vals.into()));
    // Byte skip applies to the decompressed data.
    let mut skipped = vec![9u8, 9, 9];
    skipped.extend_from_slice(&[10, 20, 30, 40, 50, 60, 70, 80]);
    let p = dir.write(
        "skip.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nbyte skip: 3\nencoding: gzip",
            &gzip(&skipped),
        ),
    );
    assert_eq!(
        load_ok(&p).data,
        VoxelData::U8(vec![10, 20, 30, 40, 50, 60, 70, 80].into())
    );
}

#[test]
fn ascii_encoding() {
    let dir = TempDir::new("ascii");
    let p = dir.write(
        "a.nrrd",
        &nrrd_file(
            "type: int16\ndimension: 3\nsizes: 3 2 1\nencoding: ascii",
            b"-5 0 7\n12\t-32768   32767\n",
        ),
    );
    let v = load_ok(&p);
    assert_eq!(v.dims, [3, 2, 1]);
    assert_eq!(
        v.data,
        VoxelData::I16(vec![-5, 0, 7, 12, -32768, 32767].into())
    );
    let p = dir.write(
        "f.nrrd",
        &nrrd_file(
            "type: float\ndimension: 3\nsizes: 2 2 1\nencoding: text",
            b"0.5, -1.25, 3e2, 0\n",
        ),
    );
    assert_eq!(
        load_ok(&p).data,
        VoxelData::F32(vec![0.5, -1.25, 300.0, 0.0].into())
    );
    let p = dir.write(
        "d.nrrd",
        &nrrd_file(
            "type: double\ndimension: 3\nsizes: 1 1 2\nencoding: ascii",
            b"0.1 -2.5e-300",
        ),
    );
    assert_eq!(
        load_ok(&p).data,
        VoxelData::F64(vec![0.1, -2.5e-300].into())
    );

    // Bad ascii: not a number, not an integer, out of range, too few, too many.
    for (i, (data, needle)) in [
        (&b"1 2 x 4"[..], "not a number"),
        (b"1 2 3.5 4", "not an integer"),
        (b"1 2 300 4", "does not fit"),
        (b"1 2 3", "truncated"),
        (b"1 2 3 4 5", "more than"),
    ]
    .into_iter()
    .enumerate()
    {
        let p = dir.write(
            &format!("bad{i}.nrrd"),
            &nrrd_file(
                "type: uint8\ndimension: 3\nsizes: 2 2 1\nencoding: ascii",
                data,
            ),
        );
        expect_load_err(&p, needle);
    }
}

#[test]
fn detached_header_with_relative_data_file() {
    let dir = TempDir::new("nhdr");
    let (want, le, be) = typed_values(ScalarType::I32);
    dir.write("vol.raw", &le);
    let h = dir.write(
        "vol.nhdr",
        b"NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 2 2\nspacings: 0.5 0.5 2\nendian: little\nencoding: raw\ndata file: vol.raw\n",
    );
    let v = load_ok(&h);
    assert_eq!(v.name, "vol");
    assert_eq!(v.spacing, [0.5, 0.5, 2.0]);
    assert_same_voxels(&v.data, &want, "detached raw");

    // A data file in a subfolder, gzip, big endian, with a line skip.
    let mut data = b"a line to skip\n".to_vec();
    data.extend_from_slice(&be);
    let mut gz = b"text before the gzip stream\n".to_vec();
    gz.extend_from_slice(&gzip(&be));
    dir.write("data/vol2.raw", &data);
    dir.write("data/vol3.raw.gz", &gz);
    let h = dir.write(
        "vol2.nhdr",
        b"NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 2 2\nendian: big\nencoding: raw\nline skip: 1\ndatafile: ./data/vol2.raw\n",
    );
    assert_same_voxels(&load_ok(&h).data, &want, "detached raw, line skip");
    let h = dir.write(
        "vol3.nhdr",
        b"NRRD0004\ntype: int32\ndimension: 3\nsizes: 2 2 2\nendian: big\nencoding: gzip\nline skip: 1\ndata file: data/vol3.raw.gz\n",
    );
    assert_same_voxels(&load_ok(&h).data, &want, "detached gzip");
}

#[test]
fn spacings_and_space_directions() {
    let dir = TempDir::new("spacing");
    let data = [0u8; 8];
    let p = dir.write(
        "s.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 0.5 0.25 2\nencoding: raw",
            &data,
        ),
    );
    assert_eq!(load_ok(&p).spacing, [0.5, 0.25, 2.0]);
    let p = dir.write(
        "d.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nspace: left-posterior-superior\nsizes: 2 2 2\nspace directions: (1,0,0) (0,2,0) (0,0,3.5)\nspace origin: (0,0,0)\nencoding: raw",
            &data,
        ),
    );
    assert_eq!(load_ok(&p).spacing, [1.0, 2.0, 3.5]);
    // Oblique directions: the spacing is each vector's length.
    let p = dir.write(
        "o.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nspace directions: (0.6,0.8,0) (0, 0, -2) (3,0,4)\nencoding: raw",
            &data,
        ),
    );
    let s = load_ok(&p).spacing;
    for (got, want) in s.iter().zip([1.0, 2.0, 5.0]) {
        assert!((got - want).abs() < 1e-12, "{s:?}");
    }
    // A one-component leading axis (dimension 4, "none" direction).
    let p = dir.write(
        "v.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 4\nsizes: 1 2 2 2\nspace directions: none (1,0,0) (0,2,0) (0,0,3.5)\nencoding: raw",
            &[1, 2, 3, 4, 5, 6, 7, 8],
        ),
    );
    let v = load_ok(&p);
    assert_eq!(v.dims, [2, 2, 2]);
    assert_eq!(v.spacing, [1.0, 2.0, 3.5]);
    assert_eq!(v.data, VoxelData::U8(vec![1, 2, 3, 4, 5, 6, 7, 8].into()));
    // Zero, negative-by-direction is fine, but zero length is not.
    let p = dir.write(
        "z.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 0 1\nencoding: raw",
            &data,
        ),
    );
    expect_load_err(&p, "spacing must be positive");
    let p = dir.write(
        "n.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 -2 1\nencoding: raw",
            &data,
        ),
    );
    assert_eq!(load_ok(&p).spacing, [1.0, 2.0, 1.0]);
}

#[test]
fn write_round_trip_gzip_and_raw() {
    let dir = TempDir::new("write");
    for ty in ScalarType::ALL {
        let (data, _, _) = typed_values(ty);
        let vol = Volume::new("orig", [2, 2, 2], [0.5, 1.25, 3.0], data).unwrap();
        for gz in [false, true] {
            let p = dir.path(&format!(
                "rt_{}_{}.nrrd",
                ty.nrrd_name(),
                if gz { "gz" } else { "raw" }
            ));
            nrrd::write(&p, &vol, gz).unwrap();
            let back = load_ok(&p);
            assert_eq!(back.dims, vol.dims);
            assert_eq!(back.spacing, vol.spacing);
            assert_same_voxels(&back.data, &vol.data, &format!("round trip {ty} gzip={gz}"));
            assert_eq!(back.name, p.file_stem().unwrap().to_str().unwrap());
        }
    }
    // A bigger one with awkward spacing.
    let vol = Volume::from_f32(
        "f",
        [17, 9, 5],
        [0.1, 1.0 / 3.0, 2.4933155080213902],
        |i, j, k| (i as f32).sin() * 100.0 + j as f32 - k as f32 * 0.5,
    )
    .unwrap();
    for gz in [false, true] {
        let p = dir.path(&format!("f_{gz}.nrrd"));
        nrrd::write(&p, &vol, gz).unwrap();
        let back = load_ok(&p);
        assert_eq!(back.spacing, vol.spacing, "spacing must round-trip exactly");
        assert_eq!(back.data, vol.data);
        assert_eq!(back.value_range(), vol.value_range());
    }
}

// ---------------------------------------------------------------- bad input

#[test]
fn missing_file() {
    let dir = TempDir::new("missing");
    for name in ["nosuch.nrrd", "nosuch.nhdr", "nosuch", "nosuch.vol"] {
        let p = dir.path(name);
        expect_load_err(&p, "no such file");
    }
    let p = dir.path("nosuch.nrrd");
    expect_err_with(&p, "no such file", || nrrd::read(&p));
}

#[test]
fn not_nrrd() {
    let dir = TempDir::new("notnrrd");
    let png: &[u8] = &[
        0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n', 0, 0, 0, 13, b'I', b'H', b'D', b'R', 0,
        0, 0, 1,
    ];
    for (name, bytes, needle) in [
        ("image.nrrd", png, "not a NRRD file"),
        ("image.png", png, "unknown volume format"),
        ("hello.nrrd", &b"hello\n"[..], "not a NRRD file"),
        ("hello.txt", b"hello", "unknown volume format"),
        ("empty.nrrd", b"", "not a NRRD file"),
        ("empty.dat", b"", "unknown volume format"),
        ("nrrdish.nrrd", b"NRRD is a format\n\n", "not a NRRD file"),
    ] {
        let p = dir.write(name, bytes);
        expect_load_err(&p, needle);
    }
    let p = dir.write("also.nrrd", b"hello");
    expect_err_with(&p, "not a NRRD file", || nrrd::read(&p));
    let p = dir.write("headerless.raw", &[0u8; 64]);
    expect_load_err(&p, "--dims");
}

#[test]
fn bad_header_fields() {
    let dir = TempDir::new("header");
    let body = [0u8; 64];
    let cases: &[(&str, &str, &str)] = &[
        ("int64", "type: int64\ndimension: 3\nsizes: 4 4 4\nendian: little\nencoding: raw", "unsupported type"),
        ("banana", "type: banana\ndimension: 3\nsizes: 4 4 4\nencoding: raw", "unsupported type"),
        ("notype", "dimension: 3\nsizes: 4 4 4\nencoding: raw", "no 'type' field"),
        ("rle", "type: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: rle", "unknown encoding"),
        ("bzip2", "type: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: bzip2", "corrupt bzip2 data"),
        ("hex", "type: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: hex", "not supported"),
        ("noenc", "type: uint8\ndimension: 3\nsizes: 4 4 4", "no 'encoding' field"),
        ("zero", "type: uint8\ndimension: 3\nsizes: 4 0 4\nencoding: raw", "sizes must be positive"),
        ("negative", "type: uint8\ndimension: 3\nsizes: 4 -4 4\nencoding: raw", "sizes must be positive"),
        ("fraction", "type: uint8\ndimension: 3\nsizes: 4 4.5 4\nencoding: raw", "is not an integer"),
        ("word", "type: uint8\ndimension: 3\nsizes: 4 four 4\nencoding: raw", "is not an integer"),
        ("count", "type: uint8\ndimension: 3\nsizes: 4 4\nencoding: raw", "sizes has 2 entries"),
        ("count4", "type: uint8\ndimension: 3\nsizes: 4 4 4 1\nencoding: raw", "sizes has 4 entries"),
        ("nosizes", "type: uint8\ndimension: 3\nencoding: raw", "no 'sizes' field"),
        ("dim5", "type: uint8\ndimension: 5\nsizes: 1 1 4 4 4\nencoding: raw", "not supported"),
        ("dimword", "type: uint8\ndimension: three\nsizes: 4 4 4\nencoding: raw", "is not a number"),
        ("overflow", "type: uint8\ndimension: 3\nsizes: 4294967296 4294967296 4294967296\nencoding: raw", "overflows"),
        (
            "overflow-bytes",
            "type: double\ndimension: 3\nsizes: 4294967296 4294967296 1\nendian: little\nencoding: raw",
            "overflows",
        ),
        ("noendian", "type: int16\ndimension: 3\nsizes: 4 4 2\nencoding: raw", "no 'endian' field"),
        ("noendian-gz", "type: float\ndimension: 3\nsizes: 2 2 4\nencoding: gzip", "no 'endian' field"),
        ("badendian", "type: int16\ndimension: 3\nsizes: 4 4 2\nendian: middle\nencoding: raw", "unknown endian"),
        ("spacings", "type: uint8\ndimension: 3\nsizes: 4 4 4\nspacings: 1 1\nencoding: raw", "has 2 entries"),
        ("spacingword", "type: uint8\ndimension: 3\nsizes: 4 4 4\nspacings: 1 x 1\nencoding: raw", "is not a number"),
        (
            "directions",
            "type: uint8\ndimension: 3\nsizes: 4 4 4\nspace directions: (1,0,0) (0,1,0)\nencoding: raw",
            "has 2 entries",
        ),
        (
            "directions-junk",
            "type: uint8\ndimension: 3\nsizes: 4 4 4\nspace directions: (1,0,0) (0,x,0) (0,0,1)\nencoding: raw",
            "cannot parse space directions",
        ),
        (
            "notfield",
            "type: uint8\ndimension: 3\nsizes: 4 4 4\nthis is not a field\nencoding: raw",
            "is not a 'field: value' line",
        ),
        ("lineskip", "type: uint8\ndimension: 3\nsizes: 4 4 4\nline skip: -1\nencoding: raw", "line skip"),
        ("byteskip", "type: uint8\ndimension: 3\nsizes: 4 4 4\nbyte skip: -1\nencoding: gzip", "byte skip"),
        (
            "multifile",
            "type: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: a%03d.raw 0 3 1",
            "multi-file",
        ),
    ];
    for (name, fields, needle) in cases {
        let p = dir.write(&format!("{name}.nrrd"), &nrrd_file(fields, &body));
        expect_load_err(&p, needle);
    }
    // No empty line ending the header and no data file.
    let p = dir.write(
        "noend.nrrd",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\n",
    );
    expect_load_err(&p, "no empty line");
    // A header line that is not text.
    let p = dir.write("binary.nrrd", b"NRRD0004\ntype: \xff\xfe\ndimension: 3\n\n");
    expect_load_err(&p, "is not text");
    // Line skip past the end of the data.
    let p = dir.write(
        "skipend.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nline skip: 3\nencoding: raw",
            b"ab\ncd",
        ),
    );
    expect_load_err(&p, "line skip 3");
    // Byte skip past the end of the data.
    let p = dir.write(
        "byteend.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nbyte skip: 100\nencoding: raw",
            &[0; 8],
        ),
    );
    expect_load_err(&p, "past the end");
}

#[test]
fn truncated_and_oversized_raw_data() {
    let dir = TempDir::new("rawlen");
    let fields = "type: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw";
    let p = dir.write("short.nrrd", &nrrd_file(fields, &[1u8; 63]));
    let msg = expect_load_err(&p, "truncated");
    assert!(
        msg.contains("64") && msg.contains("63"),
        "should give both byte counts: {msg}"
    );
    let p = dir.write("long.nrrd", &nrrd_file(fields, &[1u8; 65]));
    let msg = expect_load_err(&p, "does not match the sizes");
    assert!(
        msg.contains("64") && msg.contains("65"),
        "should give both byte counts: {msg}"
    );
    // Detached data file too short: the error names the data file.
    let data = dir.write("short.raw", &[0u8; 10]);
    let h = dir.write(
        "short.nhdr",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: short.raw\n",
    );
    expect_err_with(&data, "truncated", || formats::load(&h));
    // byte skip -1: data at the end, too short.
    let p = dir.write(
        "tail.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 4 4 4\nbyte skip: -1\nencoding: raw",
            &[0; 10],
        ),
    );
    expect_load_err(&p, "truncated");
    // ... and long enough: the last 8 bytes.
    let mut data = vec![99u8; 5];
    data.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
    let p = dir.write(
        "tail2.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nbyte skip: -1\nencoding: raw",
            &data,
        ),
    );
    assert_eq!(
        load_ok(&p).data,
        VoxelData::U8(vec![1, 2, 3, 4, 5, 6, 7, 8].into())
    );
}

#[test]
fn truncated_corrupt_and_oversized_gzip() {
    let dir = TempDir::new("gzbad");
    let voxels = noise(4096, 7);
    let gz = gzip(&voxels);
    assert!(gz.len() > 4000, "noise should not compress");
    let fields = "type: uint8\ndimension: 3\nsizes: 16 16 16\nencoding: gzip";
    // The whole thing reads.
    let p = dir.write("ok.nrrd", &nrrd_file(fields, &gz));
    assert_eq!(load_ok(&p).data, VoxelData::U8(voxels.clone().into()));
    // Cut in the middle of the deflate data, and just before the trailer.
    for (name, cut) in [
        ("half.nrrd", gz.len() / 2),
        ("notrailer.nrrd", gz.len() - 8),
        ("headeronly.nrrd", 10),
        ("fewbytes.nrrd", 3),
    ] {
        let p = dir.write(name, &nrrd_file(fields, &gz[..cut]));
        let msg = expect_load_err(&p, "");
        assert!(
            msg.contains("gzip") || msg.contains("truncated"),
            "{name}: should say gzip data is corrupt or truncated: {msg}"
        );
    }
    // A valid gzip header followed by garbage.
    let mut bad = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff];
    bad.extend_from_slice(&[0xff; 200]);
    let p = dir.write("garbage.nrrd", &nrrd_file(fields, &bad));
    expect_load_err(&p, "corrupt gzip data");
    // Not gzip at all.
    let p = dir.write("notgz.nrrd", &nrrd_file(fields, &voxels));
    expect_load_err(&p, "gzip");
    // A valid stream with the wrong CRC.
    let mut crc = gz.clone();
    let n = crc.len();
    crc[n - 8] ^= 0x55;
    let p = dir.write("crc.nrrd", &nrrd_file(fields, &crc));
    expect_load_err(&p, "corrupt gzip data");
    // Too much data, too little data (complete streams).
    let p = dir.write("toomuch.nrrd", &nrrd_file(fields, &gzip(&noise(4097, 3))));
    expect_load_err(&p, "does not match the sizes");
    let p = dir.write("toolittle.nrrd", &nrrd_file(fields, &gzip(&noise(4095, 3))));
    expect_load_err(&p, "truncated");
    // Zeros compress ~1000:1; a stream of 1 MiB of zeros is about 1 kB and must still read.
    let zeros = vec![0u8; 1 << 20];
    let p = dir.write(
        "zeros.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 128 128 64\nencoding: gzip",
            &gzip(&zeros),
        ),
    );
    assert_eq!(load_ok(&p).voxel_count(), 1 << 20);
}

#[test]
fn huge_sizes_in_a_small_file_fail_fast() {
    let dir = TempDir::new("huge");
    let raw_fields = "type: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw";
    let gz_fields = "type: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: gzip";
    let ascii_fields = "type: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: ascii";
    let int_fields =
        "type: int32\ndimension: 3\nsizes: 100000 100000 100000\nendian: little\nencoding: raw";
    let cases = [
        ("raw.nrrd", nrrd_file(raw_fields, &[0u8; 1000]), "truncated"),
        ("int.nrrd", nrrd_file(int_fields, &[0u8; 1000]), "truncated"),
        (
            "gzip.nrrd",
            nrrd_file(gz_fields, &gzip(&noise(1000, 5))),
            "gzip",
        ),
        (
            "gzipzeros.nrrd",
            nrrd_file(gz_fields, &gzip(&[0u8; 100_000])),
            "gzip",
        ),
        (
            "ascii.nrrd",
            nrrd_file(ascii_fields, "1 2 3\n".repeat(150).as_bytes()),
            "truncated",
        ),
    ];
    for (name, bytes, needle) in cases {
        assert!(bytes.len() < 2000, "{name} should be a small file");
        let p = dir.write(name, &bytes);
        let t = Instant::now();
        expect_load_err(&p, needle);
        let took = t.elapsed();
        assert!(
            took < Duration::from_secs(1),
            "{name}: took {took:?} to reject"
        );
    }
    // The same with a detached header.
    dir.write("huge.raw", &[0u8; 1000]);
    let h = dir.write(
        "huge.nhdr",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\ndata file: huge.raw\n",
    );
    let t = Instant::now();
    expect_err_with(&dir.path("huge.raw"), "truncated", || formats::load(&h));
    assert!(t.elapsed() < Duration::from_secs(1));
}

#[test]
fn missing_data_file_for_nhdr() {
    let dir = TempDir::new("nodata");
    let h = dir.write(
        "lost.nhdr",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: lost.raw\n",
    );
    let msg = expect_err_with(&dir.path("lost.raw"), "no such file", || formats::load(&h));
    assert!(msg.contains("lost.raw"), "{msg}");
    // An empty 'data file' must name the header, not an empty path or the folder.
    let h = dir.write(
        "empty.nhdr",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: \n",
    );
    expect_load_err(&h, "'data file' is empty");
    let p = dir.write(
        "empty.nrrd",
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: \n\n\0\0\0\0\0\0\0\0",
    );
    expect_load_err(&p, "'data file' is empty");
}

#[test]
fn one_two_and_four_dimensional_headers() {
    let dir = TempDir::new("dims");
    let p = dir.write(
        "img.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 2\nsizes: 3 2\nspacings: 0.5 2\nencoding: raw",
            &[0, 1, 2, 3, 4, 5],
        ),
    );
    let v = load_ok(&p);
    assert_eq!(v.dims, [3, 2, 1]);
    assert_eq!(v.spacing, [0.5, 2.0, 1.0]);
    assert_eq!(v.value(2, 1, 0), 5.0);
    let p = dir.write(
        "line.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 1\nsizes: 5\nencoding: raw",
            &[9, 8, 7, 6, 5],
        ),
    );
    assert_eq!(load_ok(&p).dims, [5, 1, 1]);
    // NaN spacing means "unknown": 1 on an axis of one voxel, where it
    // changes nothing; an error on a longer axis, whose picture depends on it.
    let p = dir.write(
        "nan.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 1 1 2\nspacings: nan NaN 2\nencoding: raw",
            &[0, 0],
        ),
    );
    assert_eq!(load_ok(&p).spacing, [1.0, 1.0, 2.0]);
    let p = dir.write(
        "nan2.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 3\nsizes: 2 2 2\nspacings: 1 nan -3\nencoding: raw",
            &[0; 8],
        ),
    );
    expect_load_err(&p, "'nan' for an axis of 2 voxels");
    // Vector data (a leading axis longer than 1) is not a scalar volume.
    let p = dir.write(
        "vec.nrrd",
        &nrrd_file(
            "type: uint8\ndimension: 4\nsizes: 3 2 2 2\nencoding: raw",
            &[0; 24],
        ),
    );
    expect_load_err(&p, "--channel");
    let p = dir.write(
        "dim0.nrrd",
        &nrrd_file("type: uint8\ndimension: 0\nsizes: 1\nencoding: raw", &[0]),
    );
    expect_load_err(&p, "");
}

// --------------------------------------------------------------- raw reader

#[test]
fn raw_u16_big_endian_with_offset() {
    let dir = TempDir::new("rawok");
    let vals: Vec<u16> = vec![0, 1, 0x0102, 0xfffe, 40000, 7];
    let mut bytes = b"SKIPME!".to_vec();
    bytes.extend(vals.iter().flat_map(|v| v.to_be_bytes()));
    let p = dir.write("ct.raw", &bytes);
    let spec = RawSpec {
        dims: [3, 2, 1],
        scalar_type: ScalarType::U16,
        spacing: [0.5, 1.0, 2.5],
        big_endian: true,
        offset: 7,
    };
    let v = raw::read(&p, &spec).unwrap();
    assert_eq!(v.name, "ct");
    assert_eq!(v.dims, [3, 2, 1]);
    assert_eq!(v.spacing, [0.5, 1.0, 2.5]);
    assert_eq!(v.data, VoxelData::U16(vals.into()));
    assert_eq!(v.value_range(), (0.0, 65534.0));
    // Every type, both endians, via RawSpec::new.
    for ty in ScalarType::ALL {
        let (want, le, be) = typed_values(ty);
        for (big, bytes) in [(false, &le), (true, &be)] {
            let p = dir.write(&format!("{}_{big}.raw", ty.short_name()), bytes);
            let spec = RawSpec {
                big_endian: big,
                ..RawSpec::new([2, 2, 2], ty)
            };
            let v = raw::read(&p, &spec).unwrap();
            assert_same_voxels(&v.data, &want, &format!("raw {ty} big={big}"));
        }
    }
}

#[test]
fn raw_wrong_length() {
    let dir = TempDir::new("rawlen2");
    let spec = RawSpec {
        offset: 4,
        ..RawSpec::new([4, 3, 2], ScalarType::I16)
    };
    // Needs 4 + 4·3·2·2 = 52 bytes.
    let p = dir.write("short.raw", &[0u8; 51]);
    let msg = expect_err_with(&p, "too short", || raw::read(&p, &spec));
    assert!(
        msg.contains("52") && msg.contains("51"),
        "should give both byte counts: {msg}"
    );
    let p = dir.write("long.raw", &[0u8; 53]);
    let msg = expect_err_with(&p, "too long", || raw::read(&p, &spec));
    assert!(
        msg.contains("52") && msg.contains("53"),
        "should give both byte counts: {msg}"
    );
    let p = dir.write("exact.raw", &[0u8; 52]);
    assert_eq!(raw::read(&p, &spec).unwrap().voxel_count(), 24);
    // Huge dims, small file: an error, fast.
    let t = Instant::now();
    let big = RawSpec::new([100000, 100000, 100000], ScalarType::F32);
    let msg = expect_err_with(&p, "too short", || raw::read(&p, &big));
    assert!(msg.contains("4000000000000000"), "{msg}");
    assert!(t.elapsed() < Duration::from_secs(1));
    // Offset that overflows with the data size.
    let spec = RawSpec {
        offset: u64::MAX - 2,
        ..RawSpec::new([2, 2, 2], ScalarType::U8)
    };
    expect_err_with(&p, "too short", || raw::read(&p, &spec));
    // A missing file.
    let p = dir.path("nosuch.raw");
    expect_err_with(&p, "no such file", || {
        raw::read(&p, &RawSpec::new([2, 2, 2], ScalarType::U8))
    });
}

#[test]
fn raw_bad_dims_and_spacing() {
    let dir = TempDir::new("rawspec");
    let p = dir.write("v.raw", &[0u8; 8]);
    for dims in [[0, 2, 2], [2, 0, 2], [2, 2, 0]] {
        expect_err_with(&p, "sizes must be positive", || {
            raw::read(&p, &RawSpec::new(dims, ScalarType::U8))
        });
    }
    let spec = RawSpec::new([u64::MAX, 2, 2], ScalarType::U8);
    expect_err_with(&p, "overflows", || raw::read(&p, &spec));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let spec = RawSpec {
            spacing: [1.0, bad, 1.0],
            ..RawSpec::new([2, 2, 2], ScalarType::U8)
        };
        expect_err_with(&p, "spacing must be positive", || raw::read(&p, &spec));
    }
}

#[test]
fn gzip_members_and_a_trailing_newline() {
    let dir = TempDir::new("gz-members");
    let fields = "type: uint8\ndimension: 3\nsizes: 16 16 16\nencoding: gzip";
    let voxels = noise(4096, 9);
    // A stray newline after the stream, as some writers leave, is not data.
    let mut gz = gzip(&voxels);
    gz.push(b'\n');
    let v = formats::load(dir.write("nl.nrrd", &nrrd_file(fields, &gz))).unwrap();
    assert_eq!(v.data, VoxelData::U8(voxels.clone().into()));
    // Two concatenated members make one stream.
    let mut two = gzip(&voxels[..1000]);
    two.extend(gzip(&voxels[1000..]));
    let v = formats::load(dir.write("two.nrrd", &nrrd_file(fields, &two))).unwrap();
    assert_eq!(v.data, VoxelData::U8(voxels.into()));
}

#[test]
fn ascii_float_out_of_range_is_an_error() {
    let dir = TempDir::new("ascii-range");
    let p = dir.write(
        "big.nrrd",
        &nrrd_file(
            "type: float\ndimension: 3\nsizes: 2 1 1\nencoding: ascii",
            b"1 1e300\n",
        ),
    );
    let e = formats::load(&p).unwrap_err().to_string();
    assert!(e.contains("big.nrrd") && e.contains("does not fit"), "{e}");
}
