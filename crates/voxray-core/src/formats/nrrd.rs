//! NRRD (teem's "nearly raw raster data"): attached `.nrrd` and detached
//! `.nhdr` headers, raw, gzip and ascii encodings, the eight scalar types,
//! both endians, `spacings` and `space directions`.

use crate::error::{Error, Result};
use crate::volume::{ScalarType, Volume, VoxelData};
use std::io::{BufRead, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Deflate cannot expand its input by more than about 1032:1, so a gzip
/// stream of n bytes can never hold more than this many bytes.
const GZIP_MAX_RATIO: usize = 1032;
/// A header longer than this is not a header.
const MAX_HEADER_BYTES: usize = 1 << 20;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Ascii,
}

/// What the header says, before any data is read.
#[derive(Debug)]
pub struct Header {
    pub scalar_type: ScalarType,
    pub dims: [u64; 3],
    pub spacing: [f64; 3],
    encoding: Encoding,
    big_endian: bool,
    data_file: Option<PathBuf>,
    line_skip: usize,
    byte_skip: i64,
    /// Offset of the data in the header's own file (attached data).
    data_offset: usize,
    /// The volume's name: the header file's stem.
    name: String,
}

pub fn read(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    // Only the header is read here (at most 1 MiB): the data is read once its
    // size has been checked against the header.
    let mut head = Vec::new();
    (&mut file)
        .take(MAX_HEADER_BYTES as u64 + 2)
        .read_to_end(&mut head)
        .map_err(|e| Error::io(path, e))?;
    if !head.starts_with(b"NRRD") {
        return Err(Error::file(
            path,
            "not a NRRD file (it does not start with the NRRD000x magic)",
        ));
    }
    let header = parse_header_prefix(path, &head, head.len() as u64 == len)?;
    drop(head);
    match &header.data_file {
        None => {
            file.seek(SeekFrom::Start(header.data_offset as u64))
                .map_err(|e| Error::io(path, e))?;
            let remaining = len.saturating_sub(header.data_offset as u64);
            read_data(path, &header, file, remaining)
        }
        Some(p) => {
            let (data, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            read_data(p, &header, data, len)
        }
    }
}

/// Reads a NRRD whose header file's bytes are already in memory; `path`
/// names it in errors and locates a detached data file.
pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Volume> {
    let header = parse_header(path, &bytes)?;
    match &header.data_file {
        None => {
            let remaining = bytes.len().saturating_sub(header.data_offset) as u64;
            let mut cursor = std::io::Cursor::new(bytes);
            cursor.set_position(header.data_offset as u64);
            read_data(path, &header, cursor, remaining)
        }
        Some(p) => {
            drop(bytes);
            let (data, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            read_data(p, &header, data, len)
        }
    }
}

/// The data after the header: `len` bytes from `source`'s position, of which
/// only what the header declares is read (and for gzip, decompressed).
fn read_data<R: Read>(data_path: &Path, header: &Header, source: R, len: u64) -> Result<Volume> {
    let mut source = std::io::BufReader::new(source.take(len));
    let skipped = skip_lines(data_path, &mut source, header.line_skip)?;
    let voxels = decode(data_path, header, source, len - skipped)?;
    let [x, y, z] = header.dims.map(|d| d as usize);
    Volume::new(header.name.clone(), [x, y, z], header.spacing, voxels)
        .map_err(|e| Error::file(data_path, e.to_string()))
}

/// Parses the header at the start of `bytes` (the whole header file).
pub fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    parse_header_prefix(path, bytes, true)
}

/// Parses the header at the start of `bytes`, which hold the whole file when
/// `whole`, else only its first bytes (a detached header then must end within them).
fn parse_header_prefix(path: &Path, bytes: &[u8], whole: bool) -> Result<Header> {
    let err = |m: String| Error::file(path, m);
    // The header ends at the first empty line (attached data follows) or at
    // the end of a detached header file.
    let mut lines = Vec::new();
    let mut pos = 0usize;
    let mut data_offset = None;
    while pos < bytes.len() {
        if pos > MAX_HEADER_BYTES {
            return Err(err(
                "header is longer than 1 MiB without an empty line ending it".into(),
            ));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|i| pos + i)
            .unwrap_or(bytes.len());
        let line = &bytes[pos..end];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        pos = (end + 1).min(bytes.len());
        if line.is_empty() {
            data_offset = Some(pos);
            break;
        }
        let text = std::str::from_utf8(line)
            .map_err(|_| err(format!("header line {} is not text", lines.len() + 1)))?;
        lines.push(text.to_string());
    }
    let magic = lines.first().map(String::as_str).unwrap_or("");
    if !(magic.starts_with("NRRD000") && magic.len() == 8) {
        return Err(err(
            "not a NRRD file (it does not start with the NRRD000x magic)".into(),
        ));
    }

    let mut fields: Vec<(String, String)> = Vec::new();
    for line in &lines[1..] {
        if line.starts_with('#') || line.contains(":=") {
            continue; // comments and key/value pairs carry nothing voxray needs
        }
        let Some((key, value)) = line.split_once(": ") else {
            return Err(err(format!(
                "header line '{line}' is not a 'field: value' line"
            )));
        };
        fields.push((key.trim().to_ascii_lowercase(), value.trim().to_string()));
    }
    let field = |names: &[&str]| -> Option<&str> {
        fields
            .iter()
            .find(|(k, _)| names.contains(&k.as_str()))
            .map(|(_, v)| v.as_str())
    };
    let required =
        |name: &str| field(&[name]).ok_or_else(|| err(format!("header has no '{name}' field")));

    let type_name = required("type")?;
    let scalar_type = ScalarType::parse(type_name).ok_or_else(|| {
        err(format!(
            "unsupported type '{type_name}' (voxray reads int8, uint8, int16, uint16, int32, uint32, float, double)"
        ))
    })?;
    let dimension: usize = required("dimension")?.parse().map_err(|_| {
        err(format!(
            "dimension '{}' is not a number",
            field(&["dimension"]).unwrap_or("")
        ))
    })?;
    let sizes_text = required("sizes")?;
    let mut sizes = Vec::new();
    for tok in sizes_text.split_whitespace() {
        let v: i128 = tok
            .parse()
            .map_err(|_| err(format!("sizes '{sizes_text}': '{tok}' is not an integer")))?;
        if v <= 0 {
            return Err(err(format!("sizes must be positive, got '{sizes_text}'")));
        }
        sizes.push(u64::try_from(v).map_err(|_| err(format!("size {v} is too large")))?);
    }
    if sizes.len() != dimension {
        return Err(err(format!(
            "dimension is {dimension} but sizes has {} entries ('{sizes_text}')",
            sizes.len()
        )));
    }
    // Scalar volumes only; a leading axis of length 1 (a one-component
    // "vector") and 1-D or 2-D images are accepted and padded to 3-D.
    let mut spatial: Vec<usize> = (0..dimension).collect();
    if dimension == 4 && sizes[0] == 1 {
        spatial.remove(0);
    } else if dimension > 3 || dimension == 0 {
        return Err(err(format!(
            "dimension {dimension} is not supported: voxray reads scalar volumes (dimension 3)"
        )));
    }
    let mut dims = [1u64; 3];
    for (a, &s) in spatial.iter().enumerate() {
        dims[a] = sizes[s];
    }

    let mut spacing = [1.0f64; 3];
    if let Some(text) = field(&["spacings"]) {
        let vals: Vec<&str> = text.split_whitespace().collect();
        if vals.len() != dimension {
            return Err(err(format!(
                "spacings '{text}' has {} entries for dimension {dimension}",
                vals.len()
            )));
        }
        for (a, &s) in spatial.iter().enumerate() {
            let v: f64 = vals[s]
                .parse()
                .map_err(|_| err(format!("spacings '{text}': '{}' is not a number", vals[s])))?;
            // NaN means "unknown": harmless on an axis of one voxel, but the
            // picture of a longer axis depends on it.
            if v.is_nan() && dims[a] == 1 {
                continue;
            }
            // A negative spacing is legal NRRD (the axis runs the other way);
            // its length is the spacing.
            if !(v.is_finite() && v != 0.0) {
                return Err(err(format!(
                    "spacings '{text}': '{}' for an axis of {} voxels: spacing must be positive and finite (NRRD's nan means unknown; write the real spacing)",
                    vals[s], dims[a]
                )));
            }
            spacing[a] = v.abs();
        }
    } else if let Some(text) = field(&["space directions"]) {
        let dirs = parse_space_directions(text)
            .ok_or_else(|| err(format!("cannot parse space directions '{text}'")))?;
        if dirs.len() != dimension {
            return Err(err(format!(
                "space directions '{text}' has {} entries for dimension {dimension}",
                dirs.len()
            )));
        }
        for (a, &s) in spatial.iter().enumerate() {
            // Orientation is not kept: voxray renders in index order; the
            // length of each direction is the spacing.
            if let Some(v) = &dirs[s] {
                spacing[a] = v.iter().map(|c| c * c).sum::<f64>().sqrt();
            }
        }
    }
    if let Some(s) = spacing.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(err(format!("spacing must be positive and finite, got {s}")));
    }

    let enc_name = required("encoding")?.to_ascii_lowercase();
    let encoding = match enc_name.as_str() {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        "ascii" | "text" | "txt" => Encoding::Ascii,
        "bzip2" | "bz2" | "hex" | "zrl" => {
            return Err(err(format!(
                "encoding '{enc_name}' is not supported (voxray reads raw, gzip and ascii)"
            )))
        }
        _ => {
            return Err(err(format!(
                "unknown encoding '{enc_name}' (voxray reads raw, gzip and ascii)"
            )))
        }
    };
    let big_endian = match field(&["endian"]).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "little" => false,
        Some(e) if e == "big" => true,
        Some(e) => return Err(err(format!("unknown endian '{e}' (little or big)"))),
        None if scalar_type.size() > 1 && encoding != Encoding::Ascii => {
            return Err(err(format!(
                "header has no 'endian' field, which a {scalar_type} volume needs"
            )))
        }
        None => false,
    };
    let parse_skip = |names: &[&str]| -> Result<i64> {
        match field(names) {
            None => Ok(0),
            Some(t) => t
                .parse::<i64>()
                .map_err(|_| err(format!("{} '{t}' is not an integer", names[0]))),
        }
    };
    let line_skip = parse_skip(&["line skip", "lineskip"])?;
    let byte_skip = parse_skip(&["byte skip", "byteskip"])?;
    if line_skip < 0 {
        return Err(err(format!(
            "line skip must not be negative, got {line_skip}"
        )));
    }
    if byte_skip < -1 || (byte_skip == -1 && encoding != Encoding::Raw) {
        return Err(err(format!(
            "byte skip {byte_skip} is not allowed with {enc_name} encoding"
        )));
    }
    let data_file = match field(&["data file", "datafile"]) {
        None => None,
        Some(name) => {
            if name.is_empty() {
                return Err(err(
                    "header field 'data file' is empty: it names no data file".into(),
                ));
            }
            if name.starts_with("LIST") || name.split_whitespace().count() > 1 {
                return Err(err(format!(
                    "data file '{name}': multi-file data is not supported"
                )));
            }
            let p = Path::new(name);
            Some(if p.is_absolute() {
                p.to_path_buf()
            } else {
                path.parent().unwrap_or(Path::new(".")).join(p)
            })
        }
    };
    if !whole && data_offset.is_none() {
        return Err(err(
            "header is longer than 1 MiB without an empty line ending it".into(),
        ));
    }
    if data_file.is_none() && data_offset.is_none() {
        return Err(err(
            "header has no 'data file' and no empty line before attached data (file truncated?)"
                .into(),
        ));
    }
    super::checked_sizes(path, dims, scalar_type.size())?;
    Ok(Header {
        scalar_type,
        dims,
        spacing,
        encoding,
        big_endian,
        data_file,
        line_skip: line_skip as usize,
        byte_skip,
        data_offset: data_offset.unwrap_or(bytes.len()),
        name: super::volume_name(path),
    })
}

/// `(1,0,0) (0,1,0) none` → one optional vector per axis.
fn parse_space_directions(text: &str) -> Option<Vec<Option<Vec<f64>>>> {
    let mut out = Vec::new();
    let mut rest = text.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if rest.starts_with('(') {
            let close = rest.find(')')?;
            let v: Option<Vec<f64>> = rest[1..close]
                .split(',')
                .map(|c| c.trim().parse().ok())
                .collect();
            out.push(Some(v?));
            rest = rest[close + 1..].trim_start();
        } else {
            return None;
        }
    }
    Some(out)
}

/// Skips `lines` lines of `data`; returns the bytes skipped.
fn skip_lines<R: BufRead>(path: &Path, data: &mut R, lines: usize) -> Result<u64> {
    let mut skipped = 0u64;
    let mut line = Vec::new();
    for n in 0..lines {
        line.clear();
        // A line longer than the header limit is not a line to skip.
        let got = data
            .take(MAX_HEADER_BYTES as u64)
            .read_until(b'\n', &mut line)
            .map_err(|e| Error::io(path, e))?;
        if got == 0 || line.last() != Some(&b'\n') {
            return Err(Error::file(
                path,
                format!("line skip {lines}: the data ends after {n} lines"),
            ));
        }
        skipped += got as u64;
    }
    Ok(skipped)
}

/// Reads `n` bytes of `data` into a buffer the caller has checked the size of.
fn read_exact_vec<R: Read>(path: &Path, data: &mut R, n: usize) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; n];
    data.read_exact(&mut buf).map_err(|e| Error::io(path, e))?;
    Ok(buf)
}

/// Decodes the voxels from `data`, which holds `len` bytes.
fn decode<R: BufRead>(path: &Path, h: &Header, mut data: R, len: u64) -> Result<VoxelData> {
    let [x, y, z] = h.dims;
    let (count, bytes) = super::checked_sizes(path, h.dims, h.scalar_type.size())?;
    let declared = || format!("{x}×{y}×{z} {} voxels need {bytes} bytes", h.scalar_type);
    match h.encoding {
        Encoding::Raw => {
            let skip = if h.byte_skip == -1 {
                // Data sits at the end of the file, after whatever precedes it.
                if len < bytes as u64 {
                    return Err(Error::file(
                        path,
                        format!("file is truncated: {}, it holds {len}", declared()),
                    ));
                }
                len - bytes as u64
            } else {
                let skip = h.byte_skip as u64;
                if skip > len {
                    return Err(Error::file(
                        path,
                        format!("byte skip {skip} is past the end of the data"),
                    ));
                }
                skip
            };
            check_length(path, (len - skip) as usize, bytes, &declared())?;
            std::io::copy(&mut (&mut data).take(skip), &mut std::io::sink())
                .map_err(|e| Error::io(path, e))?;
            let buf = read_exact_vec(path, &mut data, bytes)?;
            Ok(VoxelData::from_bytes(h.scalar_type, &buf, h.big_endian))
        }
        Encoding::Gzip => {
            let skip = h.byte_skip as usize;
            let wanted = bytes
                .checked_add(skip)
                .ok_or_else(|| Error::file(path, "byte skip too large"))?;
            if wanted as u64
                > len
                    .saturating_mul(GZIP_MAX_RATIO as u64)
                    .saturating_add(1024)
            {
                return Err(Error::file(
                    path,
                    format!("{}, more than {len} bytes of gzip data can hold (file truncated or sizes wrong)", declared()),
                ));
            }
            let out = gunzip(path, data, wanted)?;
            let decoded = out.get(skip..).unwrap_or(&[]);
            check_length(path, decoded.len(), bytes, &declared())?;
            Ok(VoxelData::from_bytes(h.scalar_type, decoded, h.big_endian))
        }
        Encoding::Ascii => {
            // No number in a text file needs more than 64 characters with its
            // separator: a longer file is not these sizes' data.
            let limit = (count as u64).saturating_mul(64).saturating_add(4096);
            if len > limit {
                return Err(Error::file(
                    path,
                    format!("ascii data of {len} bytes is far longer than {count} values need"),
                ));
            }
            let text = read_exact_vec(path, &mut data, len as usize)?;
            decode_ascii(path, h.scalar_type, &text, count)
        }
    }
}

/// Decompresses gzip members until `wanted` bytes are out, reading at most one
/// byte more (enough to tell "too much data"). Each member's CRC is checked;
/// bytes after the last member that are not another member (a stray newline
/// some writers add) are ignored.
fn gunzip<R: BufRead>(path: &Path, data: R, wanted: usize) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(wanted);
    let mut rest = data;
    loop {
        let mut member = flate2::bufread::GzDecoder::new(rest);
        let budget = (wanted + 1 - out.len()) as u64;
        (&mut member)
            .take(budget)
            .read_to_end(&mut out)
            .map_err(|e| {
                let what = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    "truncated"
                } else {
                    "corrupt"
                };
                Error::file(
                    path,
                    format!(
                        "{what} gzip data after {} of {wanted} bytes: {e}",
                        out.len()
                    ),
                )
            })?;
        rest = member.into_inner();
        if out.len() > wanted {
            return Ok(out);
        }
        let next = rest.fill_buf().map_err(|e| Error::io(path, e))?;
        if next.is_empty() || !next.starts_with(&[0x1f, 0x8b]) {
            return Ok(out);
        }
    }
}

fn check_length(path: &Path, have: usize, need: usize, declared: &str) -> Result<()> {
    if have < need {
        Err(Error::file(
            path,
            format!("data is truncated: {declared}, the data holds {have}"),
        ))
    } else if have > need {
        Err(Error::file(path, format!("data does not match the sizes: {declared}, the data holds {have} (sizes or type wrong?)")))
    } else {
        Ok(())
    }
}

fn decode_ascii(path: &Path, ty: ScalarType, data: &[u8], count: usize) -> Result<VoxelData> {
    let text =
        std::str::from_utf8(data).map_err(|_| Error::file(path, "ascii data is not text"))?;
    // Every value takes at least two characters with its separator, so this
    // capacity is backed by the file's length.
    let mut vals: Vec<f64> = Vec::with_capacity(count.min(data.len() / 2 + 1));
    for tok in text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
    {
        if vals.len() == count {
            return Err(Error::file(
                path,
                format!("ascii data holds more than the {count} values the sizes declare"),
            ));
        }
        let v: f64 = tok
            .parse()
            .map_err(|_| Error::file(path, format!("ascii data: '{tok}' is not a number")))?;
        if !ty.is_float() && v.fract() != 0.0 {
            return Err(Error::file(
                path,
                format!("ascii data: '{tok}' is not an integer ({ty} data)"),
            ));
        }
        vals.push(v);
    }
    if vals.len() != count {
        return Err(Error::file(
            path,
            format!("ascii data is truncated: {} values of {count}", vals.len()),
        ));
    }
    macro_rules! ints {
        ($t:ty, $variant:ident) => {{
            let mut out = Vec::with_capacity(count);
            for v in vals {
                if v < <$t>::MIN as f64 || v > <$t>::MAX as f64 {
                    return Err(Error::file(
                        path,
                        format!("ascii data: {v} does not fit {ty}"),
                    ));
                }
                out.push(v as $t);
            }
            VoxelData::$variant(out)
        }};
    }
    Ok(match ty {
        ScalarType::I8 => ints!(i8, I8),
        ScalarType::U8 => ints!(u8, U8),
        ScalarType::I16 => ints!(i16, I16),
        ScalarType::U16 => ints!(u16, U16),
        ScalarType::I32 => ints!(i32, I32),
        ScalarType::U32 => ints!(u32, U32),
        ScalarType::F32 => {
            if let Some(v) = vals
                .iter()
                .find(|v| v.is_finite() && v.abs() > f32::MAX as f64)
            {
                return Err(Error::file(
                    path,
                    format!("ascii data: {v} does not fit float"),
                ));
            }
            VoxelData::F32(vals.into_iter().map(|v| v as f32).collect())
        }
        ScalarType::F64 => VoxelData::F64(vals),
    })
}

/// Writes a volume as an attached NRRD (gzip when `gzip`), for tests and for
/// users who want a portable copy of a raw file.
pub fn write(path: impl AsRef<Path>, volume: &Volume, gzip: bool) -> Result<()> {
    use std::io::Write;
    let path = path.as_ref();
    let [x, y, z] = volume.dims;
    let [sx, sy, sz] = volume.spacing;
    let header = format!(
        "NRRD0004\n# written by voxray\ntype: {}\ndimension: 3\nsizes: {x} {y} {z}\nspacings: {sx} {sy} {sz}\nkinds: domain domain domain\nendian: little\nencoding: {}\ncontent: {}\n\n",
        volume.scalar_type(),
        if gzip { "gzip" } else { "raw" },
        volume.name
    );
    let mut out = header.into_bytes();
    let voxels = volume.data.to_le_bytes();
    if gzip {
        let mut enc = flate2::write::GzEncoder::new(out, flate2::Compression::default());
        enc.write_all(&voxels).map_err(|e| Error::io(path, e))?;
        out = enc.finish().map_err(|e| Error::io(path, e))?;
    } else {
        out.extend_from_slice(&voxels);
    }
    std::fs::write(path, out).map_err(|e| Error::io(path, e))
}
