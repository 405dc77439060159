//! NumPy `.npy` (format versions 1, 2 and 3): a 3-D array indexed
//! (z, y, x), x the last axis (as numpy and napari index volumes); 2-D
//! arrays are one slice. A Fortran-ordered array means the same axes and is
//! transposed on reading. A writer makes version 1.0 files numpy reads.

use super::common;
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{ScalarType, Volume, VoxelData};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

const MAGIC: &[u8] = b"\x93NUMPY";
const MAX_HEADER: usize = 1 << 20;

/// What the header says.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The `descr` dtype.
    pub ty: ScalarType,
    /// The dtype's byte order is big-endian (`>`).
    pub big_endian: bool,
    /// `fortran_order`: the first axis of `shape` varies fastest in the data.
    pub fortran: bool,
    /// The shape as numpy gives it.
    pub shape: Vec<u64>,
    /// Bytes before the data.
    pub data_offset: u64,
}

/// True when `first` (a file's first bytes) starts with the `.npy` magic.
pub fn is_npy(first: &[u8]) -> bool {
    first.starts_with(MAGIC)
}

/// Parses the header from the file's first bytes.
pub fn parse_header(path: &Path, b: &[u8]) -> Result<Header> {
    let err = |m: String| Error::file(path, m);
    if !b.starts_with(MAGIC) {
        return Err(err("not a NumPy .npy file (no \\x93NUMPY magic)".into()));
    }
    if b.len() < 10 {
        return Err(err("the .npy header is truncated".into()));
    }
    let (major, minor) = (b[6], b[7]);
    let (hlen, start) = match major {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 => {
            if b.len() < 12 {
                return Err(err("the .npy header is truncated".into()));
            }
            (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
        }
        _ => {
            return Err(err(format!(
                ".npy format version {major}.{minor} is not supported (1, 2 and 3 are)"
            )))
        }
    };
    if hlen > MAX_HEADER {
        return Err(err(format!(
            "the .npy header claims {hlen} bytes: too long"
        )));
    }
    let text = b.get(start..start + hlen).ok_or_else(|| {
        err(format!(
            "the .npy header is truncated: {hlen} bytes declared"
        ))
    })?;
    let text = std::str::from_utf8(text).map_err(|_| err("the .npy header is not text".into()))?;
    let dict = parse_dict(text).ok_or_else(|| {
        err(format!(
            "cannot read the .npy header '{}'",
            text.trim().chars().take(120).collect::<String>()
        ))
    })?;
    let get = |k: &str| dict.iter().find(|(n, _)| n == k).map(|(_, v)| v);
    let descr = match get("descr") {
        Some(Value::Str(s)) => s.clone(),
        Some(_) => {
            return Err(err(
                "the array has a structured dtype (fields): voxray reads plain numbers".into(),
            ))
        }
        None => return Err(err("the .npy header has no 'descr'".into())),
    };
    let fortran = match get("fortran_order") {
        Some(Value::Bool(b)) => *b,
        _ => return Err(err("the .npy header has no fortran_order True/False".into())),
    };
    let shape = match get("shape") {
        Some(Value::Tuple(t)) => t.clone(),
        _ => return Err(err("the .npy header has no shape tuple".into())),
    };
    let first = descr.chars().next().map_or(0, char::len_utf8);
    let (order, code) = descr.split_at(first);
    let big_endian = match order {
        "<" | "|" | "=" => false,
        ">" => true,
        _ => return Err(err(format!("dtype '{descr}': unknown byte order"))),
    };
    let ty = match code {
        "i1" | "b" => ScalarType::I8,
        "u1" | "B" => ScalarType::U8,
        "i2" => ScalarType::I16,
        "u2" => ScalarType::U16,
        "i4" => ScalarType::I32,
        "u4" => ScalarType::U32,
        "f4" => ScalarType::F32,
        "f8" => ScalarType::F64,
        _ => {
            return Err(err(format!(
                "dtype '{descr}' is not supported (voxray reads i1 u1 i2 u2 i4 u4 f4 f8)"
            )))
        }
    };
    Ok(Header {
        ty,
        big_endian,
        fortran,
        shape,
        data_offset: (start + hlen) as u64,
    })
}

#[derive(Debug, Clone, PartialEq)]
enum Value {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
    Other,
}

/// Parses the Python dict literal numpy writes: string keys; string, bool,
/// tuple-of-int or other simple values.
fn parse_dict(text: &str) -> Option<Vec<(String, Value)>> {
    let s = text.trim();
    let s = s.strip_prefix('{')?.trim_end().strip_suffix('}')?;
    let mut out = Vec::new();
    let mut rest = s.trim();
    while !rest.is_empty() {
        let (key, r) = parse_str(rest)?;
        let r = r.trim_start().strip_prefix(':')?.trim_start();
        let (value, r) = if r.starts_with('\'') || r.starts_with('"') {
            let (v, r) = parse_str(r)?;
            (Value::Str(v), r)
        } else if let Some(r) = r.strip_prefix("True") {
            (Value::Bool(true), r)
        } else if let Some(r) = r.strip_prefix("False") {
            (Value::Bool(false), r)
        } else if let Some(r) = r.strip_prefix('(') {
            let close = r.find(')')?;
            let inner = &r[..close];
            let mut dims = Vec::new();
            for t in inner.split(',').map(str::trim).filter(|t| !t.is_empty()) {
                dims.push(t.trim_end_matches('L').parse::<u64>().ok()?);
            }
            (Value::Tuple(dims), &r[close + 1..])
        } else if r.starts_with('[') {
            // A structured dtype's list of fields.
            (Value::Other, "")
        } else {
            return None;
        };
        out.push((key, value));
        if matches!(out.last(), Some((_, Value::Other))) {
            break;
        }
        rest = r.trim_start();
        if let Some(r) = rest.strip_prefix(',') {
            rest = r.trim_start();
        } else if !rest.is_empty() {
            return None;
        }
    }
    Some(out)
}

fn parse_str(s: &str) -> Option<(String, &str)> {
    let q = s.chars().next()?;
    if q != '\'' && q != '"' {
        return None;
    }
    let end = s[1..].find(q)? + 1;
    Some((s[1..end].to_string(), &s[end + 1..]))
}

/// (x, y, z) from a numpy shape (z, y, x); 2-D (y, x) and 1-D (x) are padded.
fn dims_of(path: &Path, shape: &[u64]) -> Result<[u64; 3]> {
    Ok(match *shape {
        [x] => [x, 1, 1],
        [y, x] => [x, y, 1],
        [z, y, x] => [x, y, z],
        _ => {
            // Axes of length one beyond the third are harmless.
            let big: Vec<u64> = shape.iter().copied().filter(|&d| d != 1).collect();
            if shape.len() > 3 && big.len() <= 3 {
                let mut d = [1u64; 3];
                for (a, &v) in big.iter().rev().enumerate() {
                    d[a] = v;
                }
                d
            } else {
                return Err(Error::file(
                    path,
                    format!(
                        "the array has shape {shape:?}: voxray reads 3-D arrays indexed (z, y, x)"
                    ),
                ));
            }
        }
    })
}

/// Reads the voxels once the header has been parsed; `source` is positioned
/// at the data and holds `avail` bytes from there.
fn read_data<R: Read>(
    path: &Path,
    h: &Header,
    mut source: R,
    avail: u64,
    progress: Progress,
) -> Result<Volume> {
    let dims = dims_of(path, &h.shape)?;
    if dims.contains(&0) {
        return Err(Error::file(
            path,
            format!("the array has shape {:?}: it is empty", h.shape),
        ));
    }
    let (_, bytes) = super::checked_sizes(path, dims, h.ty.size())?;
    let [x, y, z] = dims;
    if avail < bytes as u64 {
        return Err(Error::file(
            path,
            format!(
                "file is truncated: a {z}×{y}×{x} {} array needs {bytes} bytes of data, it holds {avail}",
                h.ty
            ),
        ));
    }
    if avail > bytes as u64 {
        return Err(Error::file(
            path,
            format!(
                "data does not match the shape: a {z}×{y}×{x} {} array needs {bytes} bytes, the file holds {avail}",
                h.ty
            ),
        ));
    }
    let mut buf = common::read_exact_progress(path, &mut source, bytes, progress)?;
    if h.fortran {
        // Stored z fastest: element (z, y, x) at z + Z·(y + Y·x).
        let n = h.ty.size();
        let [xd, yd, zd] = dims.map(|d| d as usize);
        let mut out = vec![0u8; bytes];
        for xi in 0..xd {
            for yi in 0..yd {
                for zi in 0..zd {
                    let src = (zi + zd * (yi + yd * xi)) * n;
                    let dst = (xi + xd * (yi + yd * zi)) * n;
                    out[dst..dst + n].copy_from_slice(&buf[src..src + n]);
                }
            }
        }
        buf = out;
    }
    let data = VoxelData::from_byte_vec(h.ty, buf, h.big_endian);
    let mut v = common::make_volume(
        path,
        common::stem_without(path, &[".npy"]),
        dims,
        [1.0; 3],
        data,
    )?;
    if h.fortran {
        v.notes
            .push(("order".into(), "Fortran (transposed on reading)".into()));
    }
    Ok(v)
}

/// Reads a `.npy` whose bytes are in memory.
pub fn from_bytes(path: &Path, bytes: &[u8], _options: &ReadOptions) -> Result<Volume> {
    let h = parse_header(path, bytes)?;
    let rest = &bytes[h.data_offset as usize..];
    read_data(path, &h, rest, rest.len() as u64, &|_, _| {})
}

/// Reads a `.npy` file.
pub fn read(path: impl AsRef<Path>, _options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    // The fixed part first, then exactly the header it declares (not a
    // megabyte of voxels that would be read again).
    let mut head = common::read_prefix(path, &mut file, 12)?;
    let declared = match (head.get(6), head.get(8..12)) {
        (Some(1), _) if head.len() >= 10 => 10 + u16::from_le_bytes([head[8], head[9]]) as u64,
        (Some(2 | 3), Some(l)) => 12 + u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as u64,
        _ => 12,
    };
    let more = declared
        .min(MAX_HEADER as u64 + 12)
        .saturating_sub(head.len() as u64);
    (&mut file)
        .take(more)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, e))?;
    let h = parse_header(path, &head)?;
    drop(head);
    file.seek(SeekFrom::Start(h.data_offset))
        .map_err(|e| Error::io(path, e))?;
    read_data(path, &h, file, len - h.data_offset, progress)
}

/// Writes a volume as a version 1.0 `.npy` (little-endian, C order, shape (z, y, x)).
/// NumPy files hold no spacing or orientation: those are not kept.
pub fn write(path: impl AsRef<Path>, volume: &Volume) -> Result<()> {
    let path = path.as_ref();
    let code = match volume.scalar_type() {
        ScalarType::I8 => "|i1",
        ScalarType::U8 => "|u1",
        ScalarType::I16 => "<i2",
        ScalarType::U16 => "<u2",
        ScalarType::I32 => "<i4",
        ScalarType::U32 => "<u4",
        ScalarType::F32 => "<f4",
        ScalarType::F64 => "<f8",
    };
    let [x, y, z] = volume.dims;
    let mut dict =
        format!("{{'descr': '{code}', 'fortran_order': False, 'shape': ({z}, {y}, {x}), }}");
    // Pad with spaces so the data starts on a multiple of 64 bytes, ending in '\n'.
    let total = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - total % 64) % 64));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    super::write_voxels(path, &out, &volume.data, None, false)
}
