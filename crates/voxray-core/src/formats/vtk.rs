//! VTK images: legacy `.vtk` STRUCTURED_POINTS (BINARY, big-endian, or
//! ASCII) and XML ImageData `.vti` (ascii, inline base64, appended raw or
//! base64; zlib-compressed blocks; UInt32 or UInt64 headers). The first
//! SCALARS of POINT_DATA (legacy), or the PointData array named by its
//! `Scalars` attribute, else its first array (`.vti`). VTK's world frame has
//! no anatomical meaning of its own: origin and directions are kept as LPS,
//! as ITK reads VTK images.

use super::common::{self, Compression};
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use std::io::Read;
use std::path::Path;

const MAX_HEADER: usize = 1 << 20;

fn legacy_type(path: &Path, name: &str) -> Result<ScalarType> {
    Ok(match name.to_ascii_lowercase().as_str() {
        "unsigned_char" | "vtktypeuint8" => ScalarType::U8,
        "char" | "signed_char" | "vtktypeint8" => ScalarType::I8,
        "unsigned_short" | "vtktypeuint16" => ScalarType::U16,
        "short" | "vtktypeint16" => ScalarType::I16,
        "unsigned_int" | "vtktypeuint32" => ScalarType::U32,
        "int" | "vtktypeint32" => ScalarType::I32,
        "float" | "vtktypefloat32" => ScalarType::F32,
        "double" | "vtktypefloat64" => ScalarType::F64,
        other => {
            return Err(Error::file(
                path,
                format!(
                    "SCALARS type '{other}' is not supported (voxray reads char, unsigned_char, short, unsigned_short, int, unsigned_int, float, double)"
                ),
            ))
        }
    })
}

/// A legacy file's header, up to its data.
#[derive(Debug, Clone)]
pub struct LegacyHeader {
    /// BINARY data (big-endian), rather than ASCII.
    pub binary: bool,
    /// Points along x, y and z (`DIMENSIONS`).
    pub dims: [u64; 3],
    /// Distance between points along x, y and z (`SPACING`, default 1).
    pub spacing: [f64; 3],
    /// Where the first point sits (`ORIGIN`, default 0).
    pub origin: [f64; 3],
    /// The type of the `SCALARS` or `COLOR_SCALARS`.
    pub ty: ScalarType,
    /// Values per point (1 to 4); one of them is read (`--channel`).
    pub components: u64,
    /// COLOR_SCALARS: unsigned char in binary files, floats in [0, 1] in
    /// ASCII ones (vtkDataWriter writes 8-bit scalars this way).
    pub color: bool,
    /// Byte offset of the data after the header.
    pub data_offset: usize,
}

/// Parses a legacy header from the file's first bytes.
pub fn parse_legacy(path: &Path, b: &[u8]) -> Result<LegacyHeader> {
    let err = |m: String| Error::file(path, m);
    if !b.starts_with(b"# vtk DataFile") {
        return Err(err(
            "not a VTK legacy file (no '# vtk DataFile' line)".into()
        ));
    }
    let mut pos = 0usize;
    let next_line = |pos: &mut usize| -> Result<String> {
        if *pos >= b.len() || *pos > MAX_HEADER {
            return Err(err(
                "the VTK header is truncated (no LOOKUP_TABLE line before the data)".into(),
            ));
        }
        let end = b[*pos..]
            .iter()
            .position(|&c| c == b'\n')
            .map(|i| *pos + i)
            .unwrap_or(b.len());
        let line = &b[*pos..end];
        *pos = (end + 1).min(b.len() + 1);
        Ok(String::from_utf8_lossy(line.strip_suffix(b"\r").unwrap_or(line)).into_owned())
    };
    next_line(&mut pos)?; // version
    next_line(&mut pos)?; // title
    let kind = next_line(&mut pos)?;
    let binary = match kind.trim().to_ascii_uppercase().as_str() {
        "BINARY" => true,
        "ASCII" => false,
        other => {
            return Err(err(format!(
                "third line '{other}' is neither ASCII nor BINARY"
            )))
        }
    };
    let mut dataset = false;
    let mut dims = None;
    let mut spacing = [1.0; 3];
    let mut origin = [0.0; 3];
    let mut points = None;
    let mut scalars: Option<(ScalarType, u64)> = None;
    let mut color = false;
    loop {
        let line = next_line(&mut pos)?;
        let toks: Vec<&str> = line.split_whitespace().collect();
        let Some(key) = toks.first() else { continue };
        let key = key.to_ascii_uppercase();
        let three = |what: &str| -> Result<[f64; 3]> {
            let v: Vec<f64> = toks[1..]
                .iter()
                .map(|t| t.parse().ok())
                .collect::<Option<_>>()
                .filter(|v: &Vec<f64>| v.len() == 3)
                .ok_or_else(|| err(format!("{what} '{line}' is not three numbers")))?;
            Ok([v[0], v[1], v[2]])
        };
        match key.as_str() {
            "DATASET" => {
                let t = toks
                    .get(1)
                    .map(|t| t.to_ascii_uppercase())
                    .unwrap_or_default();
                if t != "STRUCTURED_POINTS" {
                    return Err(err(format!(
                        "DATASET {t}: voxray reads STRUCTURED_POINTS (image) data sets"
                    )));
                }
                dataset = true;
            }
            "DIMENSIONS" => {
                let v: Vec<u64> = toks[1..]
                    .iter()
                    .map(|t| t.parse().ok())
                    .collect::<Option<_>>()
                    .filter(|v: &Vec<u64>| v.len() == 3)
                    .ok_or_else(|| {
                        err(format!("DIMENSIONS '{line}' is not three whole numbers"))
                    })?;
                dims = Some([v[0], v[1], v[2]]);
            }
            "SPACING" | "ASPECT_RATIO" => {
                let s = three("SPACING")?;
                for (a, &v) in s.iter().enumerate() {
                    if !(v.is_finite() && v != 0.0) {
                        return Err(err(format!(
                            "{key} '{line}': spacing must be positive and finite"
                        )));
                    }
                    spacing[a] = v.abs();
                }
            }
            "ORIGIN" => {
                origin = three("ORIGIN")?;
                if !origin.iter().all(|v| v.is_finite()) {
                    return Err(err(format!("ORIGIN '{line}' is not finite")));
                }
            }
            "POINT_DATA" => {
                let n: u64 = toks
                    .get(1)
                    .and_then(|t| t.parse().ok())
                    .ok_or_else(|| err(format!("POINT_DATA '{line}': no point count")))?;
                points = Some(n);
            }
            "CELL_DATA" if points.is_none() => {
                return Err(err(
                    "the file has CELL_DATA before its POINT_DATA: voxray reads point scalars"
                        .into(),
                ));
            }
            "FIELD" if points.is_none() => {
                return Err(err(
                    "the file has FIELD data before its scalars: not supported".into(),
                ));
            }
            "SCALARS" => {
                if points.is_none() {
                    return Err(err("SCALARS before POINT_DATA".into()));
                }
                let ty = legacy_type(path, toks.get(2).copied().unwrap_or(""))?;
                let nc: u64 = match toks.get(3) {
                    Some(t) => t
                        .parse()
                        .map_err(|_| err(format!("SCALARS '{line}': bad component count")))?,
                    None => 1,
                };
                if !(1..=4).contains(&nc) {
                    return Err(err(format!("SCALARS '{line}': 1 to 4 components")));
                }
                scalars = Some((ty, nc));
            }
            // vtkDataWriter writes an unsigned char array as COLOR_SCALARS
            // NAME nValues, with no LOOKUP_TABLE line: the data follows.
            "COLOR_SCALARS" if points.is_some() && scalars.is_none() => {
                let nc: u64 = toks
                    .get(2)
                    .and_then(|t| t.parse().ok())
                    .ok_or_else(|| err(format!("COLOR_SCALARS '{line}': no component count")))?;
                if !(1..=4).contains(&nc) {
                    return Err(err(format!("COLOR_SCALARS '{line}': 1 to 4 components")));
                }
                scalars = Some((ScalarType::U8, nc));
                color = true;
                break;
            }
            "LOOKUP_TABLE" if scalars.is_some() => break,
            "VECTORS" | "NORMALS" | "TENSORS" | "TEXTURE_COORDINATES" | "FIELD" | "CELL_DATA"
                if points.is_some() =>
            {
                return Err(err(format!(
                    "the first point data is {key}, not SCALARS: voxray reads scalar images"
                )));
            }
            _ if key.starts_with('#') => {}
            _ => {
                return Err(err(format!(
                    "unexpected line '{}' in the VTK header",
                    line.chars().take(80).collect::<String>()
                )))
            }
        }
    }
    if !dataset {
        return Err(err("no DATASET STRUCTURED_POINTS line".into()));
    }
    let dims = dims.ok_or_else(|| err("no DIMENSIONS line".into()))?;
    let (ty, components) = scalars.ok_or_else(|| err("no SCALARS line".into()))?;
    let (count, _) = super::checked_sizes(path, dims, ty.size())?;
    if points != Some(count as u64) {
        return Err(err(format!(
            "POINT_DATA {} does not match DIMENSIONS {}×{}×{} ({count} points)",
            points.unwrap_or(0),
            dims[0],
            dims[1],
            dims[2]
        )));
    }
    super::checked_sizes(path, [dims[0] * components, dims[1], dims[2]], ty.size())?;
    Ok(LegacyHeader {
        binary,
        dims,
        spacing,
        origin,
        ty,
        components,
        color,
        data_offset: pos.min(b.len()),
    })
}

fn legacy_volume(
    path: &Path,
    h: &LegacyHeader,
    mut data: Vec<u8>,
    options: &ReadOptions,
) -> Result<Volume> {
    let (count, _) = super::checked_sizes(path, h.dims, h.ty.size())?;
    let values = count * h.components as usize;
    let c = common::pick_index(
        path,
        h.components,
        options.channel,
        "--channel",
        "component",
    )?;
    let voxels = if h.binary {
        let need = values * h.ty.size();
        let [x, y, z] = h.dims;
        if data.len() < need {
            return Err(Error::file(
                path,
                format!(
                    "data is truncated: {x}×{y}×{z} {} voxels{} need {need} bytes, the file holds {}",
                    h.ty,
                    if h.components > 1 { format!(" of {} components", h.components) } else { String::new() },
                    data.len()
                ),
            ));
        }
        data.truncate(need);
        let bytes = if h.components == 1 {
            data
        } else {
            common::component(&data, h.ty.size(), h.components as usize, c)
        };
        VoxelData::from_byte_vec(h.ty, bytes, true)
    } else if h.color {
        // ASCII colour scalars are floats in [0, 1]: back to their bytes.
        let all = common::parse_ascii(path, ScalarType::F32, &data, values, true)?;
        let VoxelData::F32(f) = all else {
            unreachable!("parsed as f32")
        };
        let mut bytes = Vec::with_capacity(values);
        for &v in f.iter() {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::file(
                    path,
                    format!("COLOR_SCALARS value {v} is outside [0, 1]"),
                ));
            }
            bytes.push((v * 255.0).round() as u8);
        }
        let bytes = common::component(&bytes, 1, h.components as usize, c);
        VoxelData::from_byte_vec(ScalarType::U8, bytes, false)
    } else {
        let all = common::parse_ascii(path, h.ty, &data, values, true)?;
        if h.components > 1 {
            let bytes =
                common::component(&all.to_le_bytes(), h.ty.size(), h.components as usize, c);
            common::voxels(h.ty, &bytes, false)
        } else {
            all
        }
    };
    let v = common::make_volume(
        path,
        common::stem_without(path, &[".vtk"]),
        h.dims,
        h.spacing,
        voxels,
    )?;
    let o = Orientation {
        origin: h.origin,
        ..Orientation::default()
    };
    let mut v = common::orient(path, v, Some(o))?;
    v.notes.push((
        "format".into(),
        format!(
            "VTK legacy STRUCTURED_POINTS, {}",
            if h.binary { "binary" } else { "ASCII" }
        ),
    ));
    v.notes
        .push(("space".into(), "VTK world coordinates, taken as LPS".into()));
    if h.components > 1 {
        v.notes
            .push(("component".into(), format!("{c} of 0–{}", h.components - 1)));
    }
    Ok(v)
}

/// Reads a legacy `.vtk` whose bytes are in memory.
pub fn legacy_from_bytes(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Volume> {
    let h = parse_legacy(path, bytes)?;
    legacy_volume(path, &h, bytes[h.data_offset..].to_vec(), options)
}

/// Reads a legacy `.vtk` file.
pub fn read_legacy(
    path: impl AsRef<Path>,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    let head = common::read_prefix(path, &mut file, MAX_HEADER as u64)?;
    let h = parse_legacy(path, &head)?;
    let (count, bytes) = super::checked_sizes(path, h.dims, h.ty.size())?;
    let bytes = bytes as u64 * h.components;
    let avail = len - h.data_offset as u64;
    // Binary: the data and a few lines of METADATA after it; ASCII: no
    // value needs more than 64 characters.
    let limit = if h.binary {
        bytes + (1 << 20)
    } else {
        (count as u64 * h.components).saturating_mul(64) + (1 << 20)
    };
    if h.binary && avail < bytes {
        let [x, y, z] = h.dims;
        return Err(Error::file(
            path,
            format!("data is truncated: {x}×{y}×{z} {} voxels need {bytes} bytes, the file holds {avail}", h.ty),
        ));
    }
    let take = avail.min(limit);
    let mut rest = head;
    rest.drain(..h.data_offset);
    let more = take.saturating_sub(rest.len() as u64);
    // `take` is bounded by the file's length and the header's sizes.
    rest.reserve_exact(more as usize);
    (&mut file)
        .take(more)
        .read_to_end(&mut rest)
        .map_err(|e| Error::io(path, e))?;
    rest.truncate(take as usize);
    progress(take, take);
    legacy_volume(path, &h, rest, options)
}

// ------------------------------------------------------------------ .vti

/// Whether these first bytes look like a VTK XML ImageData file.
pub fn looks_like_vti(first: &[u8]) -> bool {
    let n = first.len().min(400);
    let text = String::from_utf8_lossy(&first[..n]);
    text.contains("<VTKFile") && text.contains("ImageData")
}

/// One start tag: its name and attributes.
#[derive(Debug, Clone, Default)]
struct Tag {
    name: String,
    attrs: Vec<(String, String)>,
}

impl Tag {
    fn get(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.as_str())
    }
}

enum Item {
    Start(Tag, bool),
    End(String),
}

/// Reads the next tag at or after `*pos`; returns it and the text before it.
fn next_tag(b: &[u8], pos: &mut usize) -> Option<(Item, std::ops::Range<usize>)> {
    loop {
        let lt = b[*pos..].iter().position(|&c| c == b'<')? + *pos;
        let text = *pos..lt;
        let rest = &b[lt..];
        if rest.starts_with(b"<!--") {
            let end = find(rest, b"-->")?;
            *pos = lt + end + 3;
            continue;
        }
        if rest.starts_with(b"<?") || rest.starts_with(b"<!") {
            let end = rest.iter().position(|&c| c == b'>')?;
            *pos = lt + end + 1;
            continue;
        }
        let gt = rest.iter().position(|&c| c == b'>')?;
        let inner = std::str::from_utf8(&rest[1..gt]).ok()?;
        *pos = lt + gt + 1;
        if let Some(name) = inner.strip_prefix('/') {
            return Some((Item::End(name.trim().to_string()), text));
        }
        let (inner, empty) = match inner.strip_suffix('/') {
            Some(i) => (i, true),
            None => (inner, false),
        };
        let inner = inner.trim();
        let name_end = inner
            .find(|c: char| c.is_whitespace())
            .unwrap_or(inner.len());
        let mut tag = Tag {
            name: inner[..name_end].to_string(),
            attrs: Vec::new(),
        };
        let mut a = inner[name_end..].trim_start();
        while !a.is_empty() {
            let eq = a.find('=')?;
            let key = a[..eq].trim().to_string();
            let v = a[eq + 1..].trim_start();
            let q = v.chars().next()?;
            if q != '"' && q != '\'' {
                return None;
            }
            let close = v[1..].find(q)? + 1;
            tag.attrs.push((key, v[1..close].to_string()));
            a = v[close + 1..].trim_start();
        }
        return Some((Item::Start(tag, empty), text));
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn vti_type(path: &Path, name: &str) -> Result<ScalarType> {
    Ok(match name {
        "Int8" | "Char" => ScalarType::I8,
        "UInt8" | "UChar" => ScalarType::U8,
        "Int16" | "Short" => ScalarType::I16,
        "UInt16" | "UShort" => ScalarType::U16,
        "Int32" | "Int" => ScalarType::I32,
        "UInt32" | "UInt" => ScalarType::U32,
        "Float32" | "Float" => ScalarType::F32,
        "Float64" | "Double" => ScalarType::F64,
        other => {
            return Err(Error::file(
                path,
                format!("DataArray type '{other}' is not supported (voxray reads Int8 to UInt32, Float32, Float64)"),
            ))
        }
    })
}

/// Decodes base64 from `text` (whitespace skipped; '=' may end any group, so
/// separately encoded blocks read as one) until `max` bytes are out or the text ends.
fn base64(path: &Path, text: &[u8], max: usize) -> Result<(Vec<u8>, usize)> {
    fn val(c: u8) -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    }
    // Each character's 6 bits, or 0xff for anything else.
    const SEXTET: [u8; 256] = {
        let mut t = [0xffu8; 256];
        let mut c = 0;
        while c < 256 {
            let b = c as u8;
            t[c] = match b {
                b'A'..=b'Z' => b - b'A',
                b'a'..=b'z' => b - b'a' + 26,
                b'0'..=b'9' => b - b'0' + 52,
                b'+' => 62,
                b'/' => 63,
                _ => 0xff,
            };
            c += 1;
        }
        t
    };
    let mut out = Vec::with_capacity(max.min(text.len() / 4 * 3 + 3));
    let mut group = [0u32; 4];
    let mut n = 0;
    let mut pad = 0;
    let mut i = 0;
    while i < text.len() && out.len() < max {
        // Fast path: whole groups of four plain characters (nearly all of a
        // VTK file's data); anything else goes through the checks below.
        if n == 0 {
            while let Some(q) = text.get(i..i + 4) {
                if out.len() + 3 > max {
                    break;
                }
                let [a, b, c, d] = [q[0], q[1], q[2], q[3]].map(|x| SEXTET[x as usize]);
                if (a | b | c | d) & 0x80 != 0 {
                    break;
                }
                let v = (a as u32) << 18 | (b as u32) << 12 | (c as u32) << 6 | d as u32;
                out.extend_from_slice(&[(v >> 16) as u8, (v >> 8) as u8, v as u8]);
                i += 4;
            }
            if i >= text.len() || out.len() >= max {
                break;
            }
        }
        let c = text[i];
        i += 1;
        if c.is_ascii_whitespace() {
            continue;
        }
        if c == b'<' {
            i -= 1;
            break;
        }
        if c == b'=' {
            pad += 1;
            group[n] = 0;
            n += 1;
        } else {
            if pad > 0 {
                return Err(Error::file(
                    path,
                    "corrupt base64 data: a character after '=' padding",
                ));
            }
            group[n] = val(c).ok_or_else(|| {
                Error::file(
                    path,
                    format!("corrupt base64 data: character {:?}", c as char),
                )
            })?;
            n += 1;
        }
        if n == 4 {
            let v = (group[0] << 18) | (group[1] << 12) | (group[2] << 6) | group[3];
            let bytes = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
            if pad > 2 {
                return Err(Error::file(path, "corrupt base64 data: too much padding"));
            }
            out.extend_from_slice(&bytes[..3 - pad]);
            n = 0;
            pad = 0;
        }
    }
    if n != 0 && out.len() < max {
        return Err(Error::file(
            path,
            "base64 data is truncated (a partial group at its end)",
        ));
    }
    out.truncate(max.min(out.len()));
    Ok((out, i))
}

/// What a `.vti` says about the array to read.
struct Vti {
    dims: [u64; 3],
    extent0: [i64; 3],
    spacing: [f64; 3],
    origin: [f64; 3],
    direction: [[f64; 3]; 3],
    big_endian: bool,
    header64: bool,
    zlib: bool,
    array: Tag,
    /// The array's inline text (ascii or binary).
    inline: std::ops::Range<usize>,
    /// Where the appended data starts (after its '_'), and its encoding.
    appended: Option<(usize, bool)>,
}

fn parse_vti(path: &Path, b: &[u8]) -> Result<Vti> {
    let err = |m: String| Error::file(path, m);
    let mut pos = 0usize;
    let mut file_tag: Option<Tag> = None;
    let mut image: Option<Tag> = None;
    let mut pieces = 0;
    let mut piece_extent: Option<String> = None;
    let mut in_points = false;
    let mut scalars_name: Option<String> = None;
    let mut array: Option<(Tag, std::ops::Range<usize>)> = None;
    let mut open_array: Option<(Tag, usize)> = None;
    let mut appended = None;
    while let Some((item, text)) = next_tag(b, &mut pos) {
        match item {
            Item::Start(tag, empty) => match tag.name.as_str() {
                "VTKFile" => file_tag = Some(tag),
                "ImageData" => image = Some(tag),
                "Piece" => {
                    pieces += 1;
                    piece_extent = tag.get("Extent").map(String::from);
                }
                "PointData" => {
                    in_points = !empty;
                    scalars_name = tag.get("Scalars").map(String::from);
                }
                "DataArray" if in_points && array.is_none() => {
                    let wanted = match (&scalars_name, tag.get("Name")) {
                        (Some(s), Some(n)) => s == n,
                        (Some(_), None) => false,
                        (None, _) => true,
                    };
                    if wanted {
                        if empty {
                            array = Some((tag, pos..pos));
                        } else {
                            open_array = Some((tag, pos));
                        }
                    }
                }
                "AppendedData" => {
                    let raw = tag.get("encoding").unwrap_or("raw") == "raw";
                    let us = b[pos..]
                        .iter()
                        .position(|&c| c == b'_')
                        .ok_or_else(|| err("AppendedData has no '_' before its data".into()))?;
                    appended = Some((pos + us + 1, raw));
                    break;
                }
                _ => {}
            },
            Item::End(name) => match name.as_str() {
                "PointData" => in_points = false,
                "DataArray" => {
                    if let Some((tag, start)) = open_array.take() {
                        array = Some((tag, start..text.end));
                    }
                }
                _ => {}
            },
        }
        if pos > b.len() {
            break;
        }
    }
    let file_tag = file_tag.ok_or_else(|| err("not a VTK XML file (no VTKFile element)".into()))?;
    if file_tag.get("type") != Some("ImageData") {
        return Err(err(format!(
            "VTKFile type '{}': voxray reads ImageData (.vti)",
            file_tag.get("type").unwrap_or("")
        )));
    }
    let image = image.ok_or_else(|| err("no ImageData element".into()))?;
    if pieces > 1 {
        return Err(err(format!(
            "the image has {pieces} pieces: voxray reads single-piece .vti files"
        )));
    }
    let whole = image
        .get("WholeExtent")
        .ok_or_else(|| err("ImageData has no WholeExtent".into()))?;
    let ext: Vec<i64> = common::numbers(whole)
        .filter(|v: &Vec<i64>| v.len() == 6)
        .ok_or_else(|| err(format!("WholeExtent '{whole}' is not six integers")))?;
    if let Some(pe) = &piece_extent {
        let p: Option<Vec<i64>> = common::numbers(pe);
        if p.as_ref() != Some(&ext) {
            return Err(err(format!(
                "the Piece's Extent '{pe}' differs from WholeExtent '{whole}'"
            )));
        }
    }
    let mut dims = [1u64; 3];
    for a in 0..3 {
        let (lo, hi) = (ext[2 * a], ext[2 * a + 1]);
        if hi < lo || hi.checked_sub(lo).is_none() {
            return Err(err(format!(
                "WholeExtent '{whole}' is empty along {}",
                ["x", "y", "z"][a]
            )));
        }
        dims[a] = (hi - lo) as u64 + 1;
    }
    let three = |key: &str, default: [f64; 3]| -> Result<[f64; 3]> {
        match image.get(key) {
            None => Ok(default),
            Some(t) => {
                let v: Vec<f64> = common::numbers(t)
                    .filter(|v: &Vec<f64>| v.len() == 3 && v.iter().all(|x| x.is_finite()))
                    .ok_or_else(|| err(format!("{key} '{t}' is not three finite numbers")))?;
                Ok([v[0], v[1], v[2]])
            }
        }
    };
    let spacing = three("Spacing", [1.0; 3])?;
    let origin = three("Origin", [0.0; 3])?;
    let mut direction = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if let Some(t) = image.get("Direction") {
        let v: Vec<f64> = common::numbers(t)
            .filter(|v: &Vec<f64>| v.len() == 9)
            .ok_or_else(|| err(format!("Direction '{t}' is not nine numbers")))?;
        // Row-major; column a is index axis a's direction.
        for (a, d) in direction.iter_mut().enumerate() {
            *d = [v[a], v[3 + a], v[6 + a]];
        }
    }
    let big_endian = match file_tag.get("byte_order") {
        Some("BigEndian") => true,
        Some("LittleEndian") | None => false,
        Some(o) => {
            return Err(err(format!(
                "byte_order '{o}' is neither LittleEndian nor BigEndian"
            )))
        }
    };
    let header64 = match file_tag.get("header_type") {
        Some("UInt64") => true,
        Some("UInt32") | None => false,
        Some(t) => {
            return Err(err(format!(
                "header_type '{t}' is neither UInt32 nor UInt64"
            )))
        }
    };
    let zlib = match file_tag.get("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(c) => {
            return Err(err(format!(
                "compressor '{c}' is not supported (voxray reads vtkZLibDataCompressor)"
            )))
        }
    };
    if let Some((t, _)) = open_array {
        return Err(err(format!(
            "DataArray '{}' is not closed (file truncated?)",
            t.get("Name").unwrap_or("")
        )));
    }
    let (array, inline) = array.ok_or_else(|| match &scalars_name {
        Some(s) => err(format!(
            "PointData has no DataArray named '{s}' (its Scalars)"
        )),
        None => err("PointData has no DataArray".into()),
    })?;
    Ok(Vti {
        dims,
        extent0: [ext[0], ext[2], ext[4]],
        spacing,
        origin,
        direction,
        big_endian,
        header64,
        zlib,
        array,
        inline,
        appended,
    })
}

/// Reads one binary block: `[header][data]` as VTK writes them, from a byte
/// source `get(n)` that returns the first `n` bytes of the block (fewer at its end).
fn binary_block(
    path: &Path,
    v: &Vti,
    need: usize,
    get: &dyn Fn(usize) -> Result<Vec<u8>>,
    progress: Progress,
) -> Result<Vec<u8>> {
    let ws = if v.header64 { 8 } else { 4 };
    let word = |b: &[u8], i: usize| -> u64 {
        let s = &b[i * ws..(i + 1) * ws];
        let mut a = [0u8; 8];
        if v.big_endian {
            a[8 - ws..].copy_from_slice(s);
            u64::from_be_bytes(a)
        } else {
            a[..ws].copy_from_slice(s);
            u64::from_le_bytes(a)
        }
    };
    let short = |what: &str| Error::file(path, format!("the data array is truncated: {what}"));
    if !v.zlib {
        let head = get(ws)?;
        if head.len() < ws {
            return Err(short("no size header"));
        }
        let n = word(&head, 0);
        if n != need as u64 {
            return Err(Error::file(
                path,
                format!("the data array holds {n} bytes, the extent and type need {need}"),
            ));
        }
        let all = get(ws + need)?;
        if all.len() < ws + need {
            return Err(short(&format!(
                "{need} bytes declared, {} present",
                all.len() - ws
            )));
        }
        progress(need as u64, need as u64);
        return Ok(all[ws..].to_vec());
    }
    let head = get(3 * ws)?;
    if head.len() < 3 * ws {
        return Err(short("no compression header"));
    }
    let (nblocks, bsize, last) = (word(&head, 0), word(&head, 1), word(&head, 2));
    if nblocks > (need as u64 / bsize.max(1)) + 2 || nblocks > 1 << 24 {
        return Err(Error::file(
            path,
            format!(
                "the compression header claims {nblocks} blocks of {bsize} bytes for {need} bytes"
            ),
        ));
    }
    let total = if nblocks == 0 {
        0
    } else {
        (nblocks - 1)
            .checked_mul(bsize)
            .and_then(|t| t.checked_add(if last == 0 { bsize } else { last }))
            .ok_or_else(|| Error::file(path, "the compression header's sizes overflow"))?
    };
    if total != need as u64 || (last > bsize) {
        return Err(Error::file(
            path,
            format!("the compressed blocks hold {total} bytes, the extent and type need {need}"),
        ));
    }
    let hlen = (3 + nblocks as usize) * ws;
    let head = get(hlen)?;
    if head.len() < hlen {
        return Err(short("the compression header is cut"));
    }
    let sizes: Vec<u64> = (0..nblocks as usize).map(|i| word(&head, 3 + i)).collect();
    let csum = sizes
        .iter()
        .try_fold(0u64, |a, &s| a.checked_add(s))
        .unwrap_or(u64::MAX);
    if csum > (isize::MAX as u64) {
        return Err(Error::file(path, "the compressed block sizes overflow"));
    }
    let all = get(hlen + csum as usize)?;
    if all.len() < hlen + csum as usize {
        return Err(short(&format!(
            "{csum} compressed bytes declared, {} present",
            all.len() - hlen
        )));
    }
    // Blocks are independent zlib streams: inflate them in parallel.
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU64, Ordering};
    let mut starts = Vec::with_capacity(sizes.len());
    let mut at = hlen;
    for &cs in &sizes {
        starts.push(at);
        at += cs as usize;
    }
    let done = AtomicU64::new(0);
    let raw_of = |i: usize| {
        if i + 1 == sizes.len() && last != 0 {
            last
        } else {
            bsize
        }
    };
    for (i, &cs) in sizes.iter().enumerate() {
        common::check_ratio(
            path,
            Compression::Zlib,
            cs,
            raw_of(i),
            &format!("block {i} of {} bytes", raw_of(i)),
        )?;
    }
    let mut out = crate::mem::zeroed_vec::<u8>(need);
    let mut pieces: Vec<&mut [u8]> = Vec::with_capacity(sizes.len());
    let mut rest: &mut [u8] = &mut out;
    for i in 0..sizes.len() {
        let (a, b) = rest.split_at_mut(raw_of(i) as usize);
        pieces.push(a);
        rest = b;
    }
    pieces
        .into_par_iter()
        .enumerate()
        .try_for_each(|(i, dst)| -> Result<()> {
            let raw = dst.len();
            let block = &all[starts[i]..starts[i] + sizes[i] as usize];
            if common::inflate_zlib_into(block, dst) {
                let d = done.fetch_add(raw as u64, Ordering::Relaxed) + raw as u64;
                progress(d, need as u64);
                return Ok(());
            }
            let got = common::decompress(path, Compression::Zlib, block, raw, &|_, _| {})?;
            if got.len() != raw {
                return Err(Error::file(
                    path,
                    format!(
                        "compressed block {i} holds {} bytes, its header says {raw}",
                        got.len()
                    ),
                ));
            }
            dst.copy_from_slice(&got);
            let d = done.fetch_add(raw as u64, Ordering::Relaxed) + raw as u64;
            progress(d, need as u64);
            Ok(())
        })?;
    Ok(out)
}

fn vti_volume(path: &Path, b: &[u8], options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let err = |m: String| Error::file(path, m);
    let v = parse_vti(path, b)?;
    let a = &v.array;
    let ty = vti_type(path, a.get("type").unwrap_or(""))?;
    let nc: u64 = match a.get("NumberOfComponents") {
        Some(t) => t
            .trim()
            .parse()
            .map_err(|_| err(format!("NumberOfComponents '{t}' is not a number")))?,
        None => 1,
    };
    if !(1..=64).contains(&nc) {
        return Err(err(format!("NumberOfComponents {nc}: 1 to 64")));
    }
    let (count, _) = super::checked_sizes(path, v.dims, ty.size())?;
    let (_, need) = super::checked_sizes(path, [v.dims[0] * nc, v.dims[1], v.dims[2]], ty.size())?;
    let c = common::pick_index(path, nc, options.channel, "--channel", "component")?;
    let format = a.get("format").unwrap_or("");
    let bytes = match format {
        "ascii" => {
            let text = &b[v.inline.clone()];
            common::parse_ascii(path, ty, text, count * nc as usize, false)?.to_le_bytes()
        }
        "binary" => {
            let text = &b[v.inline.clone()];
            let get = |n: usize| -> Result<Vec<u8>> { Ok(base64(path, text, n)?.0) };
            let raw = binary_block(path, &v, need, &get, progress)?;
            swap_to_le(raw, ty, v.big_endian)
        }
        "appended" => {
            let (start, raw) = v.appended.ok_or_else(|| {
                err("the DataArray is appended, but the file has no AppendedData".into())
            })?;
            let off: usize = a
                .get("offset")
                .and_then(|t| t.trim().parse().ok())
                .ok_or_else(|| err("the appended DataArray has no offset".into()))?;
            let from = start
                .checked_add(off)
                .filter(|&f| f <= b.len())
                .ok_or_else(|| {
                    err(format!(
                        "the DataArray's offset {off} is past the end of the file"
                    ))
                })?;
            let data = &b[from..];
            let raw_bytes = if raw {
                let get = |n: usize| -> Result<Vec<u8>> { Ok(data[..n.min(data.len())].to_vec()) };
                binary_block(path, &v, need, &get, progress)?
            } else {
                let get = |n: usize| -> Result<Vec<u8>> { Ok(base64(path, data, n)?.0) };
                binary_block(path, &v, need, &get, progress)?
            };
            swap_to_le(raw_bytes, ty, v.big_endian)
        }
        other => {
            return Err(err(format!(
                "DataArray format '{other}' is neither ascii, binary nor appended"
            )))
        }
    };
    let bytes = if nc == 1 {
        bytes
    } else {
        common::component(&bytes, ty.size(), nc as usize, c)
    };
    let data = VoxelData::from_byte_vec(ty, bytes, false);
    let spacing = v.spacing.map(f64::abs);
    if let Some(p) = crate::volume::spacing_problem(spacing) {
        return Err(err(p));
    }
    // Voxel (i, j, k) is at Origin + D·((e0 + i)·sx, ...): the first voxel's place is the origin.
    let mut origin = v.origin;
    for ax in 0..3 {
        for (r, o) in origin.iter_mut().enumerate() {
            *o += v.direction[ax][r] * v.extent0[ax] as f64 * v.spacing[ax];
        }
    }
    // A negative spacing turns its axis around.
    let mut axes = v.direction;
    for (axis, s) in axes.iter_mut().zip(v.spacing) {
        if s < 0.0 {
            *axis = axis.map(|c| -c);
        }
    }
    let (_, o) = common::from_axes(origin, axes)
        .ok_or_else(|| err("Direction has a zero or non-finite axis".into()))?;
    let vol = common::make_volume(
        path,
        common::stem_without(path, &[".vti"]),
        v.dims,
        spacing,
        data,
    )?;
    let mut vol = common::orient(path, vol, Some(o))?;
    vol.notes.push((
        "format".into(),
        format!(
            "VTK ImageData, {format}{}",
            if v.zlib { ", zlib" } else { "" }
        ),
    ));
    if let Some(n) = a.get("Name") {
        vol.notes.push(("array".into(), n.to_string()));
    }
    vol.notes
        .push(("space".into(), "VTK world coordinates, taken as LPS".into()));
    if nc > 1 {
        vol.notes
            .push(("component".into(), format!("{c} of 0–{}", nc - 1)));
    }
    Ok(vol)
}

fn swap_to_le(mut b: Vec<u8>, ty: ScalarType, big: bool) -> Vec<u8> {
    if big {
        b.chunks_exact_mut(ty.size()).for_each(|c| c.reverse());
    }
    b
}

/// Reads a `.vti` whose bytes are in memory.
pub fn vti_from_bytes(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Volume> {
    vti_volume(path, bytes, options, &|_, _| {})
}

/// Reads a `.vti` file.
pub fn read_vti(
    path: impl AsRef<Path>,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    let head = common::read_prefix(path, &mut file, MAX_HEADER as u64)?;
    // The extent comes early: it bounds how long a real file can be.
    let mut pos = 0;
    let mut limit = None;
    while let Some((item, _)) = next_tag(&head, &mut pos) {
        if let Item::Start(tag, _) = item {
            if tag.name == "ImageData" {
                if let Some(ext) = tag.get("WholeExtent").and_then(common::numbers::<i64>) {
                    if ext.len() == 6 {
                        let n = (0..3).fold(1u64, |acc, a| {
                            acc.saturating_mul(
                                (ext[2 * a + 1].saturating_sub(ext[2 * a]).max(0) as u64)
                                    .saturating_add(1),
                            )
                        });
                        // Several arrays of up to 8-byte values and 4 components in
                        // ascii (64 characters a value) still fit.
                        limit = Some(n.saturating_mul(8 * 4 * 64).saturating_add(4 << 20));
                    }
                }
                break;
            }
        }
    }
    let limit = limit.ok_or_else(|| {
        Error::file(
            path,
            "no ImageData element with a WholeExtent in the first 1 MiB: not a .vti image",
        )
    })?;
    if len > limit {
        return Err(Error::file(
            path,
            format!("file is {len} bytes, far more than its WholeExtent can need"),
        ));
    }
    let mut all = head;
    file.read_to_end(&mut all).map_err(|e| Error::io(path, e))?;
    vti_volume(path, &all, options, progress)
}

#[cfg(test)]
mod tests {
    use super::base64;
    use std::path::Path;

    /// The reference: every byte string of a few lengths, encoded the
    /// standard way, with padding, whitespace and separately encoded blocks.
    fn encode(data: &[u8]) -> String {
        const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut s = String::new();
        for c in data.chunks(3) {
            let v = (c[0] as u32) << 16
                | (*c.get(1).unwrap_or(&0) as u32) << 8
                | *c.get(2).unwrap_or(&0) as u32;
            for k in 0..4 {
                if k <= c.len() {
                    s.push(A[(v >> (18 - 6 * k) & 63) as usize] as char);
                } else {
                    s.push('=');
                }
            }
        }
        s
    }

    #[test]
    fn base64_fast_and_careful_paths_agree() {
        let p = Path::new("t.vti");
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 7919 % 251) as u8).collect();
        for len in [0, 1, 2, 3, 4, 5, 63, 64, 65, 1000] {
            let d = &data[..len];
            let e = encode(d);
            assert_eq!(base64(p, e.as_bytes(), usize::MAX).unwrap().0, d, "{len}");
            // Whitespace anywhere, and a limit inside the data.
            let spaced: String = e
                .chars()
                .enumerate()
                .flat_map(|(i, c)| {
                    if i % 7 == 3 {
                        vec!['\n', ' ', c]
                    } else {
                        vec![c]
                    }
                })
                .collect();
            assert_eq!(
                base64(p, spaced.as_bytes(), usize::MAX).unwrap().0,
                d,
                "{len}"
            );
            let cut = len / 2;
            assert_eq!(base64(p, e.as_bytes(), cut).unwrap().0, &d[..cut], "{len}");
        }
        // Two blocks encoded apart read as one; the text stops at '<'.
        let two = format!("{}{}<rest", encode(b"ab"), encode(b"cdef"));
        let (out, end) = base64(p, two.as_bytes(), usize::MAX).unwrap();
        assert_eq!(out, b"abcdef");
        assert_eq!(&two.as_bytes()[end..], b"<rest");
        // Bad characters and padding are still refused.
        assert!(base64(p, b"QUJD!UJD", usize::MAX).is_err());
        assert!(base64(p, b"QUJDQQ=A", usize::MAX).is_err());
        assert!(base64(p, b"QUJ", usize::MAX).is_err());
    }
}
