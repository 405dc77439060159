//! NRRD (teem's "nearly raw raster data"): attached `.nrrd` and detached
//! `.nhdr` headers, raw, gzip, bzip2 and ascii encodings, the eight scalar
//! types, both endians, `spacings`, and `space` / `space directions` /
//! `space origin` (the orientation, turned into LPS). A 4-D file's extra axis
//! (the one `kinds` or a `none` direction marks) is dropped when it has one
//! sample, else one of its samples is read (`--channel`, or `--time` for a
//! `time` axis).

use super::common::{self, Compression};
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use std::io::{BufRead, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// A header longer than this is not a header.
const MAX_HEADER_BYTES: usize = 1 << 20;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Bzip2,
    Ascii,
}

/// A 4-D file's non-spatial axis and the sample of it that is read.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Extra {
    /// Its position among the axes (0 is the fastest).
    axis: usize,
    size: u64,
    /// The sample read.
    index: usize,
}

/// What the header says, before any data is read.
#[derive(Debug)]
pub struct Header {
    /// The stored type (`type:`).
    pub scalar_type: ScalarType,
    /// Voxels along x, y and z (`sizes:`, an extra channel or time axis left out).
    pub dims: [u64; 3],
    /// Voxel size along x, y and z (from `spacings:` or the space directions;
    /// 1 where the header gives none).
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
    /// A 4-D file's extra axis.
    extra: Option<Extra>,
    orientation: Option<Orientation>,
    notes: Vec<(String, String)>,
}

/// Reads a NRRD file with the default options.
pub fn read(path: impl AsRef<Path>) -> Result<Volume> {
    read_with(path, &ReadOptions::default(), &|_, _| {})
}

/// Reads a NRRD file with the given options (`--channel`, `--time` for 4-D files).
pub fn read_with(
    path: impl AsRef<Path>,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len, header) = open_header(path, options)?;
    match &header.data_file {
        None => {
            file.seek(SeekFrom::Start(header.data_offset as u64))
                .map_err(|e| Error::io(path, e))?;
            let remaining = len.saturating_sub(header.data_offset as u64);
            read_data(path, &header, file, remaining, progress)
        }
        Some(p) => {
            let (data, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            read_data(p, &header, data, len, progress)
        }
    }
}

/// The file opened and its header parsed: only the header is read (at most
/// 1 MiB), so the data can be read once its size has been checked against it.
fn open_header(path: &Path, options: &ReadOptions) -> Result<(std::fs::File, u64, Header)> {
    let (mut file, len) = super::open_regular(path)?;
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
    let header = parse_header_prefix(path, &head, head.len() as u64 == len, options)?;
    Ok((file, len, header))
}

/// The raw layout of a NRRD file (`formats::raw_layout`): raw encoding,
/// no line skip, a 3-D volume; None otherwise.
pub fn raw_layout(path: &Path, options: &ReadOptions) -> Result<Option<super::RawLayout>> {
    let (_, len, h) = open_header(path, options)?;
    if h.encoding != Encoding::Raw || h.extra.is_some() || h.line_skip > 0 {
        return Ok(None);
    }
    let (data, start, len) = match &h.data_file {
        None => (
            path.to_path_buf(),
            h.data_offset as u64,
            len.saturating_sub(h.data_offset as u64),
        ),
        Some(p) => {
            let (_, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            (p.clone(), 0, len)
        }
    };
    let (_, bytes) = super::checked_sizes(path, h.dims, h.scalar_type.size())?;
    let skip = if h.byte_skip == -1 {
        len.saturating_sub(bytes as u64)
    } else {
        h.byte_skip as u64
    };
    if len.saturating_sub(skip) < bytes as u64 {
        let [x, y, z] = h.dims;
        return Err(Error::file(
            &data,
            format!(
                "file is truncated: {x}×{y}×{z} {} voxels need {bytes} bytes, it holds {}",
                h.scalar_type,
                len.saturating_sub(skip)
            ),
        ));
    }
    Ok(Some(super::RawLayout {
        data,
        offset: start + skip,
        scalar_type: h.scalar_type,
        big_endian: h.big_endian,
        dims: common::dims_usize(h.dims),
        spacing: h.spacing,
        orientation: h.orientation,
        name: h.name,
    }))
}

/// Reads a NRRD whose header file's bytes are already in memory; `path`
/// names it in errors and locates a detached data file.
pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Volume> {
    from_bytes_with(path, bytes, &ReadOptions::default())
}

/// `from_bytes` with read options.
pub fn from_bytes_with(path: &Path, bytes: Vec<u8>, options: &ReadOptions) -> Result<Volume> {
    let header = parse_header_prefix(path, &bytes, true, options)?;
    match &header.data_file {
        None => {
            let remaining = bytes.len().saturating_sub(header.data_offset) as u64;
            let mut cursor = std::io::Cursor::new(bytes);
            cursor.set_position(header.data_offset as u64);
            read_data(path, &header, cursor, remaining, &|_, _| {})
        }
        Some(p) => {
            drop(bytes);
            let (data, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            read_data(p, &header, data, len, &|_, _| {})
        }
    }
}

/// The data after the header: `len` bytes from `source`'s position, of which
/// only what the header declares is read (and for gzip, decompressed).
fn read_data<R: Read>(
    data_path: &Path,
    header: &Header,
    source: R,
    len: u64,
    progress: Progress,
) -> Result<Volume> {
    let mut source = std::io::BufReader::new(source.take(len));
    let skipped = skip_lines(data_path, &mut source, header.line_skip)?;
    let mut voxels = decode(data_path, header, source, len - skipped, progress)?;
    if let Some(e) = header.extra {
        voxels = select(&voxels, header.dims, e);
    }
    let [x, y, z] = header.dims.map(|d| d as usize);
    let v = Volume::new(header.name.clone(), [x, y, z], header.spacing, voxels)
        .map_err(|e| Error::file(data_path, e.to_string()))?;
    let mut v = common::orient(data_path, v, header.orientation)?;
    v.notes = header.notes.clone();
    Ok(v)
}

/// Sample `e.index` of the extra axis `e.axis` of 4-D data whose spatial sizes are `dims`.
fn select(data: &VoxelData, dims: [u64; 3], e: Extra) -> VoxelData {
    let inner: usize = dims[..e.axis].iter().product::<u64>() as usize;
    let n = e.size as usize;
    fn pick<T: Copy>(v: &[T], inner: usize, n: usize, c: usize) -> Vec<T> {
        let mut out = Vec::with_capacity(v.len() / n);
        for block in v.chunks_exact(inner * n) {
            out.extend_from_slice(&block[c * inner..(c + 1) * inner]);
        }
        out
    }
    macro_rules! each {
        ($($variant:ident),*) => {
            match data {
                $(VoxelData::$variant(v) => VoxelData::$variant(pick(v, inner, n, e.index).into()),)*
            }
        };
    }
    each!(I8, U8, I16, U16, I32, U32, F32, F64)
}

/// Parses the header at the start of `bytes` (the whole header file).
pub fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    parse_header_prefix(path, bytes, true, &ReadOptions::default())
}

/// Parses the header at the start of `bytes`, which hold the whole file when
/// `whole`, else only its first bytes (a detached header then must end within them).
fn parse_header_prefix(
    path: &Path,
    bytes: &[u8],
    whole: bool,
    options: &ReadOptions,
) -> Result<Header> {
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
    if dimension > 4 || dimension == 0 {
        return Err(err(format!(
            "dimension {dimension} is not supported: voxray reads volumes (dimension 1 to 3, or 4 with a channel axis)"
        )));
    }
    let kinds: Option<Vec<String>> = field(&["kinds"])
        .map(|t| {
            t.split_whitespace()
                .map(|k| k.to_ascii_lowercase())
                .collect()
        })
        .filter(|k: &Vec<String>| k.len() == dimension);
    let directions_text = field(&["space directions"]);
    // 1-D to 3-D images are padded to 3-D; a 4-D file has one extra axis.
    let mut spatial: Vec<usize> = (0..dimension).collect();
    let mut extra = None;
    let mut notes = Vec::new();
    if dimension == 4 {
        let spatial_kind = |k: &str| matches!(k, "domain" | "space");
        let by_kind = kinds
            .as_ref()
            .and_then(|k| (0..4).find(|&a| !spatial_kind(&k[a])));
        let by_direction = directions_text
            .and_then(parse_space_directions)
            .filter(|d| d.len() == 4)
            .and_then(|d| (0..4).find(|&a| d[a].is_none()));
        let axis = by_kind
            .or(by_direction)
            .or_else(|| (0..4).find(|&a| sizes[a] == 1))
            .unwrap_or(0);
        spatial.remove(axis);
        let kind = kinds.as_ref().map(|k| k[axis].clone()).unwrap_or_default();
        let (flag, chosen, what) = if kind == "time" {
            ("--time", options.time, "time point")
        } else {
            ("--channel", options.channel, "channel")
        };
        let index = common::pick_index(path, sizes[axis], chosen, flag, what).map_err(|e| {
            err(format!(
                "a 4-D file (axis {axis} of sizes '{sizes_text}' is {}): {}",
                if kind.is_empty() {
                    "not spatial".to_string()
                } else {
                    format!("'{kind}'")
                },
                match e {
                    Error::File { message, .. } => message,
                    other => other.to_string(),
                }
            ))
        })?;
        if sizes[axis] > 1 {
            notes.push((
                what.to_string(),
                format!("{index} of 0–{} (axis {axis})", sizes[axis] - 1),
            ));
            extra = Some(Extra {
                axis,
                size: sizes[axis],
                index,
            });
        }
    }
    let mut dims = [1u64; 3];
    for (a, &s) in spatial.iter().enumerate() {
        dims[a] = sizes[s];
    }
    if let Some(e) = &mut extra {
        // Its position counted among the spatial axes, fastest first.
        e.axis = spatial.iter().filter(|&&s| s < e.axis).count();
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
    }
    let mut orientation = None;
    let space = field(&["space"]).map(|s| s.to_ascii_lowercase());
    if let Some(text) = directions_text {
        let dirs = parse_space_directions(text)
            .ok_or_else(|| err(format!("cannot parse space directions '{text}'")))?;
        if dirs.len() != dimension {
            return Err(err(format!(
                "space directions '{text}' has {} entries for dimension {dimension}",
                dirs.len()
            )));
        }
        let mut axes: Vec<[f64; 3]> = Vec::new();
        for (a, &s) in spatial.iter().enumerate() {
            // The length of each direction is the spacing (unless `spacings` gave it).
            if let Some(v) = &dirs[s] {
                if field(&["spacings"]).is_none() {
                    spacing[a] = v.iter().map(|c| c * c).sum::<f64>().sqrt();
                }
                if v.len() >= 3 {
                    axes.push([v[0], v[1], v[2]]);
                }
            }
        }
        // Where the volume sits: only in a patient space voxray can name in LPS.
        let flip: Option<[f64; 3]> = match space.as_deref() {
            Some("left-posterior-superior" | "lps" | "left-posterior-superior-time" | "lpst") => {
                Some([1.0, 1.0, 1.0])
            }
            Some("right-anterior-superior" | "ras" | "right-anterior-superior-time" | "rast") => {
                Some([-1.0, -1.0, 1.0])
            }
            Some("left-anterior-superior" | "las" | "left-anterior-superior-time" | "last") => {
                Some([1.0, -1.0, 1.0])
            }
            _ => None,
        };
        if let Some(f) = flip {
            let conv = |v: [f64; 3]| [v[0] * f[0], v[1] * f[1], v[2] * f[2]];
            let origin = match field(&["space origin"]) {
                Some(t) => {
                    let v = parse_space_directions(t)
                        .and_then(|d| d.into_iter().next().flatten())
                        .filter(|v| v.len() >= 3)
                        .ok_or_else(|| err(format!("cannot parse space origin '{t}'")))?;
                    [v[0], v[1], v[2]]
                }
                None => [0.0; 3],
            };
            let mut axes: Vec<[f64; 3]> = axes.into_iter().map(conv).collect();
            // A 2-D image in 3-D space: its third axis is the normal of the first two.
            if axes.len() == 2 {
                let (a, b) = (axes[0], axes[1]);
                let n = [
                    a[1] * b[2] - a[2] * b[1],
                    a[2] * b[0] - a[0] * b[2],
                    a[0] * b[1] - a[1] * b[0],
                ];
                axes.push(n);
            }
            if axes.len() == 3 {
                let (_, o) = common::from_axes(conv(origin), [axes[0], axes[1], axes[2]])
                    .ok_or_else(|| {
                        err(format!(
                            "space directions '{text}' or space origin: a zero or non-finite vector"
                        ))
                    })?;
                orientation = Some(o);
            }
        }
    }
    if let Some(sp) = &space {
        notes.push(("space".into(), sp.clone()));
    }
    if let Some(s) = spacing.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(err(format!("spacing must be positive and finite, got {s}")));
    }

    let enc_name = required("encoding")?.to_ascii_lowercase();
    let encoding = match enc_name.as_str() {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        "bzip2" | "bz2" => Encoding::Bzip2,
        "ascii" | "text" | "txt" => Encoding::Ascii,
        "hex" | "zrl" => {
            return Err(err(format!(
                "encoding '{enc_name}' is not supported (voxray reads raw, gzip, bzip2 and ascii)"
            )))
        }
        _ => {
            return Err(err(format!(
                "unknown encoding '{enc_name}' (voxray reads raw, gzip, bzip2 and ascii)"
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
    if byte_skip < -1 || (byte_skip == -1 && encoding == Encoding::Ascii) {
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
    let mut all = dims;
    if let Some(e) = &extra {
        all[0] = all[0].saturating_mul(e.size);
        super::checked_sizes(path, all, scalar_type.size())?;
    }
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
        extra,
        orientation,
        notes,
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
fn decode<R: BufRead>(
    path: &Path,
    h: &Header,
    mut data: R,
    len: u64,
    progress: Progress,
) -> Result<VoxelData> {
    // All the samples, a 4-D file's extra axis included.
    let mut all = h.dims;
    let mut per = String::new();
    if let Some(e) = h.extra {
        all[0] *= e.size;
        per = format!(" of {}", e.size);
    }
    let [x, y, z] = h.dims;
    let (count, bytes) = super::checked_sizes(path, all, h.scalar_type.size())?;
    let declared = || {
        format!(
            "{x}×{y}×{z}{per} {} voxels need {bytes} bytes",
            h.scalar_type
        )
    };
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
            let have = len - skip;
            // A final newline (or a few bytes of whitespace) after the data is
            // tolerated, as pynrrd's samples have one.
            let extra = have.saturating_sub(bytes as u64);
            if !(1..=MAX_TRAILING).contains(&extra) {
                check_length(
                    path,
                    have.min(usize::MAX as u64) as usize,
                    bytes,
                    &declared(),
                )?;
            }
            std::io::copy(&mut (&mut data).take(skip), &mut std::io::sink())
                .map_err(|e| Error::io(path, e))?;
            let buf = common::read_exact_progress(path, &mut data, bytes, progress)?;
            if extra > 0 {
                let mut tail = Vec::new();
                (&mut data)
                    .take(MAX_TRAILING)
                    .read_to_end(&mut tail)
                    .map_err(|e| Error::io(path, e))?;
                if !tail.iter().all(|b| b.is_ascii_whitespace()) {
                    check_length(path, have as usize, bytes, &declared())?;
                }
            }
            Ok(VoxelData::from_byte_vec(h.scalar_type, buf, h.big_endian))
        }
        Encoding::Gzip | Encoding::Bzip2 => {
            let kind = if h.encoding == Encoding::Gzip {
                Compression::Gzip
            } else {
                Compression::Bzip2
            };
            if h.byte_skip == -1 {
                // The voxels are the stream's last bytes: decompress it all,
                // keeping only the tail. What comes before is a header of
                // another format, so no more than the voxels again (or 16 MiB).
                let limit = kind
                    .max_output(len)
                    .min((bytes as u64).saturating_mul(2).saturating_add(16 << 20));
                common::check_ratio(path, kind, len, bytes as u64, &declared())?;
                let out = common::decompress_tail(path, kind, data, bytes, limit).map_err(|e| {
                    let m = message(e);
                    if m.starts_with("byte skip") {
                        Error::file(path, m)
                    } else {
                        Error::file(path, format!("byte skip -1: {m}"))
                    }
                })?;
                if out.len() < bytes {
                    return Err(Error::file(
                        path,
                        format!(
                            "data is truncated: {}, the {} stream holds {}",
                            declared(),
                            kind.name(),
                            out.len()
                        ),
                    ));
                }
                progress(bytes as u64, bytes as u64);
                return Ok(VoxelData::from_bytes(
                    h.scalar_type,
                    &out,
                    h.big_endian.into(),
                ));
            }
            let skip = h.byte_skip as usize;
            let wanted = bytes
                .checked_add(skip)
                .ok_or_else(|| Error::file(path, "byte skip too large"))?;
            common::check_ratio(path, kind, len, wanted as u64, &declared())?;
            let out = if kind == Compression::Gzip && common::fits_in_memory(len, wanted) {
                // The compressed bytes (no more than the data holds) in
                // memory, one libdeflate pass; the streaming decoder, over
                // the same bytes, handles several members and names problems.
                let packed = common::read_exact_progress(path, &mut data, len as usize, progress)?;
                match common::inflate_exact(kind, &packed, wanted) {
                    Some(out) => out,
                    None => members(path, kind, &packed[..], wanted)?,
                }
            } else {
                members(path, kind, data, wanted)?
            };
            let decoded = out.get(skip..).unwrap_or(&[]);
            check_length(path, decoded.len(), bytes, &declared())?;
            progress(bytes as u64, bytes as u64);
            Ok(VoxelData::from_bytes(
                h.scalar_type,
                decoded,
                h.big_endian.into(),
            ))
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

/// Whitespace after raw data that is tolerated.
const MAX_TRAILING: u64 = 16;

fn message(e: Error) -> String {
    match e {
        Error::File { message, .. } => message,
        other => other.to_string(),
    }
}

/// Decompresses gzip or bzip2 members (streams one after another) until
/// `wanted` bytes are out, reading at most one byte more (enough to tell "too
/// much data"). Each member's checksum is checked; bytes after the last member
/// that are not another member (a stray newline some writers add) are ignored.
fn members<R: BufRead>(path: &Path, kind: Compression, data: R, wanted: usize) -> Result<Vec<u8>> {
    match kind {
        Compression::Bzip2 => bunzip(path, data, wanted),
        _ => gunzip(path, data, wanted),
    }
}

fn bunzip<R: BufRead>(path: &Path, data: R, wanted: usize) -> Result<Vec<u8>> {
    // Grows with what the stream gives: a header claiming more costs nothing.
    let mut out = crate::mem::byte_buffer(wanted.saturating_add(1).min(64 << 20));
    let mut rest = data;
    loop {
        let mut member = bzip2::bufread::BzDecoder::new(rest);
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
                        "{what} bzip2 data after {} of {wanted} bytes: {e}",
                        out.len()
                    ),
                )
            })?;
        rest = member.into_inner();
        if out.len() > wanted {
            return Ok(out);
        }
        let next = rest.fill_buf().map_err(|e| Error::io(path, e))?;
        if next.is_empty() || !next.starts_with(b"BZh") {
            return Ok(out);
        }
    }
}

/// Decompresses gzip members until `wanted` bytes are out, reading at most one
/// byte more (enough to tell "too much data"). Each member's CRC is checked;
/// bytes after the last member that are not another member (a stray newline
/// some writers add) are ignored.
fn gunzip<R: BufRead>(path: &Path, data: R, wanted: usize) -> Result<Vec<u8>> {
    let mut out = crate::mem::byte_buffer(wanted.saturating_add(1).min(64 << 20));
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
            VoxelData::$variant(out.into())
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
            VoxelData::F32(
                vals.into_iter()
                    .map(|v| v as f32)
                    .collect::<Vec<_>>()
                    .into(),
            )
        }
        ScalarType::F64 => VoxelData::F64(vals.into()),
    })
}

/// Writes a volume as an attached NRRD (gzip when `gzip`), for tests and for
/// users who want a portable copy of a raw file.
pub fn write(path: impl AsRef<Path>, volume: &Volume, gzip: bool) -> Result<()> {
    let path = path.as_ref();
    let [x, y, z] = volume.dims;
    let [sx, sy, sz] = volume.spacing;
    // With an orientation: LPS space directions (each axis's unit vector times
    // its spacing) and origin; without one, plain spacings.
    let geometry = match &volume.orientation {
        Some(o) => {
            let v = |a: usize| {
                let d = o.directions[a];
                let s = volume.spacing[a];
                format!("({},{},{})", d[0] * s, d[1] * s, d[2] * s)
            };
            let [ox, oy, oz] = o.origin;
            format!(
                "space: left-posterior-superior\nspace directions: {} {} {}\nspace origin: ({ox},{oy},{oz})\n",
                v(0),
                v(1),
                v(2)
            )
        }
        None => format!("spacings: {sx} {sy} {sz}\n"),
    };
    let header = format!(
        "NRRD0004\n# written by voxray\ntype: {}\ndimension: 3\nsizes: {x} {y} {z}\n{geometry}kinds: domain domain domain\nendian: little\nencoding: {}\ncontent: {}\n\n",
        volume.scalar_type(),
        if gzip { "gzip" } else { "raw" },
        volume.name
    );
    super::write_voxels(
        path,
        header.as_bytes(),
        &volume.data,
        gzip.then(flate2::Compression::default),
        false,
    )
}
