//! MetaImage (ITK's MetaIO): `.mha` with the voxels after the header, `.mhd`
//! with `ElementDataFile` naming one file, a `LIST` of slice files or a
//! `%d` pattern; zlib `CompressedData`; either byte order; binary or ASCII.
//! `Offset` and `TransformMatrix` place the volume in LPS (ITK's space).

use super::common::{self, Compression};
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

const MAX_HEADER_BYTES: u64 = 1 << 20;
/// A LIST or pattern of more slice files than this is not a volume.
const MAX_FILES: usize = 1 << 16;

#[derive(Debug, Clone, PartialEq)]
enum DataFile {
    Local,
    One(PathBuf),
    /// One file per slice (or per chunk of `per_file` bytes), in order.
    Many(Vec<PathBuf>),
}

/// What the header says.
#[derive(Debug, Clone)]
pub struct Header {
    ty: ScalarType,
    dims: [u64; 3],
    spacing: [f64; 3],
    big_endian: bool,
    compressed: bool,
    compressed_size: Option<u64>,
    binary: bool,
    header_size: i64,
    data: DataFile,
    /// Where the voxels start in the header's own file (`LOCAL`).
    data_offset: u64,
    orientation: Option<Orientation>,
    notes: Vec<(String, String)>,
}

/// Whether these first bytes look like a MetaImage header: a `Key = Value`
/// line whose key MetaIO defines.
pub fn looks_like_metaimage(first: &[u8]) -> bool {
    let end = first
        .iter()
        .position(|&c| c == b'\n')
        .unwrap_or(first.len());
    let Ok(line) = std::str::from_utf8(&first[..end]) else {
        return false;
    };
    let Some((k, _)) = line.split_once('=') else {
        return false;
    };
    const KEYS: [&str; 8] = [
        "ObjectType",
        "NDims",
        "DimSize",
        "ElementType",
        "Comment",
        "ObjectSubType",
        "BinaryData",
        "HeaderSize",
    ];
    KEYS.iter().any(|key| k.trim().eq_ignore_ascii_case(key))
}

fn parse_bool(path: &Path, key: &str, v: &str) -> Result<bool> {
    match v.trim().to_ascii_lowercase().as_str() {
        "true" | "1" | "yes" => Ok(true),
        "false" | "0" | "no" => Ok(false),
        _ => Err(Error::file(
            path,
            format!("{key} = {v}: expected True or False"),
        )),
    }
}

fn element_type(path: &Path, name: &str) -> Result<ScalarType> {
    let n = name.trim().to_ascii_uppercase();
    let base = n.strip_suffix("_ARRAY").unwrap_or(&n);
    Ok(match base {
        "MET_CHAR" => ScalarType::I8,
        "MET_UCHAR" => ScalarType::U8,
        "MET_SHORT" => ScalarType::I16,
        "MET_USHORT" => ScalarType::U16,
        "MET_INT" | "MET_LONG" => ScalarType::I32,
        "MET_UINT" | "MET_ULONG" => ScalarType::U32,
        "MET_FLOAT" => ScalarType::F32,
        "MET_DOUBLE" => ScalarType::F64,
        _ => {
            return Err(Error::file(
                path,
                format!(
                    "ElementType {name} is not supported (voxray reads MET_CHAR, MET_UCHAR, MET_SHORT, MET_USHORT, MET_INT, MET_UINT, MET_LONG, MET_ULONG, MET_FLOAT, MET_DOUBLE)"
                ),
            ))
        }
    })
}

/// Parses the header at the start of `bytes` (its file's first bytes; `whole`
/// when they are the whole file).
pub fn parse_header(path: &Path, bytes: &[u8], whole: bool) -> Result<Header> {
    let err = |m: String| Error::file(path, m);
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut pos = 0usize;
    let mut data_line: Option<String> = None;
    let mut list_start = 0usize;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|i| pos + i);
        let Some(end) = end else {
            if !whole {
                return Err(err(
                    "header is longer than 1 MiB, or has no ElementDataFile line".into(),
                ));
            }
            // The last line of a header file without a final newline.
            let line = &bytes[pos..];
            push_line(path, line, &mut fields, &mut data_line)?;
            break;
        };
        let line = &bytes[pos..end];
        pos = end + 1;
        push_line(path, line, &mut fields, &mut data_line)?;
        if data_line.is_some() {
            list_start = pos;
            break;
        }
    }
    let field = |names: &[&str]| -> Option<&str> {
        fields
            .iter()
            .find(|(k, _)| names.iter().any(|n| k.eq_ignore_ascii_case(n)))
            .map(|(_, v)| v.as_str())
    };
    let data_value = data_line.ok_or_else(|| err("header has no ElementDataFile line".into()))?;
    if fields.is_empty() {
        return Err(err("not a MetaImage header (no 'Key = Value' lines)".into()));
    }
    if let Some(t) = field(&["ObjectType"]) {
        if !t.eq_ignore_ascii_case("image") {
            return Err(err(format!("ObjectType = {t}: only images are volumes")));
        }
    }
    let ndims: usize = field(&["NDims"])
        .ok_or_else(|| err("header has no NDims".into()))?
        .trim()
        .parse()
        .map_err(|_| {
            err(format!(
                "NDims = {}: not a number",
                field(&["NDims"]).unwrap_or("")
            ))
        })?;
    if !(1..=4).contains(&ndims) {
        return Err(err(format!(
            "NDims = {ndims}: voxray reads 1-D to 3-D images"
        )));
    }
    let size_text = field(&["DimSize"]).ok_or_else(|| err("header has no DimSize".into()))?;
    let sizes: Vec<u64> = common::numbers(size_text)
        .ok_or_else(|| err(format!("DimSize = {size_text}: not whole numbers")))?;
    if sizes.len() != ndims {
        return Err(err(format!(
            "DimSize = {size_text} has {} entries for NDims = {ndims}",
            sizes.len()
        )));
    }
    if sizes.contains(&0) {
        return Err(err(format!(
            "DimSize = {size_text}: sizes must be positive"
        )));
    }
    if ndims == 4 && sizes[3] != 1 {
        return Err(err(format!(
            "DimSize = {size_text}: a 4-D image (a time series) is not supported"
        )));
    }
    let nd = ndims.min(3);
    let mut dims = [1u64; 3];
    dims[..nd].copy_from_slice(&sizes[..nd]);

    let mut spacing = [1.0; 3];
    // ElementSpacing is the spacing; ElementSize (a voxel's extent) stands in without it.
    if let Some(text) = field(&["ElementSpacing"]).or_else(|| field(&["ElementSize"])) {
        let v: Vec<f64> = common::numbers(text)
            .ok_or_else(|| err(format!("ElementSpacing = {text}: not numbers")))?;
        if v.len() < nd {
            return Err(err(format!(
                "ElementSpacing = {text} has {} entries for NDims = {ndims}",
                v.len()
            )));
        }
        for a in 0..nd {
            let s = v[a].abs();
            if !(s.is_finite() && s > 0.0) {
                return Err(err(format!(
                    "ElementSpacing = {text}: spacing must be positive and finite"
                )));
            }
            spacing[a] = s;
        }
    }
    let ty = element_type(
        path,
        field(&["ElementType"]).ok_or_else(|| err("header has no ElementType".into()))?,
    )?;
    if let Some(c) = field(&["ElementNumberOfChannels"]) {
        let n: u64 = c
            .trim()
            .parse()
            .map_err(|_| err(format!("ElementNumberOfChannels = {c}: not a number")))?;
        if n != 1 {
            return Err(err(format!(
                "ElementNumberOfChannels = {n}: voxray reads scalar images (one channel per voxel)"
            )));
        }
    }
    let mut big_endian = false;
    for key in ["BinaryDataByteOrderMSB", "ElementByteOrderMSB"] {
        if let Some(v) = field(&[key]) {
            big_endian = parse_bool(path, key, v)?;
        }
    }
    let compressed = match field(&["CompressedData"]) {
        Some(v) => parse_bool(path, "CompressedData", v)?,
        None => false,
    };
    let binary = match field(&["BinaryData"]) {
        Some(v) => parse_bool(path, "BinaryData", v)?,
        None => true,
    };
    let compressed_size = match field(&["CompressedDataSize"]) {
        Some(v) => Some(
            v.trim()
                .parse::<u64>()
                .map_err(|_| err(format!("CompressedDataSize = {v}: not a number")))?,
        ),
        None => None,
    };
    let header_size = match field(&["HeaderSize"]) {
        Some(v) => {
            let n: i64 = v
                .trim()
                .parse()
                .map_err(|_| err(format!("HeaderSize = {v}: not a number")))?;
            if n < -1 {
                return Err(err(format!("HeaderSize = {n}: must be -1 or more")));
            }
            n
        }
        None => 0,
    };

    // Placement: Offset (origin) and TransformMatrix (direction of each axis).
    let mut notes = Vec::new();
    let offset = match field(&["Offset", "Position", "Origin"]) {
        Some(t) => {
            let v: Vec<f64> =
                common::numbers(t).ok_or_else(|| err(format!("Offset = {t}: not numbers")))?;
            if v.len() < nd {
                return Err(err(format!(
                    "Offset = {t} has {} entries for NDims = {ndims}",
                    v.len()
                )));
            }
            let mut o = [0.0; 3];
            o[..nd].copy_from_slice(&v[..nd]);
            Some(o)
        }
        None => None,
    };
    let matrix = match field(&["TransformMatrix", "Rotation", "Orientation"]) {
        Some(t) => {
            let v: Vec<f64> = common::numbers(t)
                .ok_or_else(|| err(format!("TransformMatrix = {t}: not numbers")))?;
            if v.len() != ndims * ndims {
                return Err(err(format!(
                    "TransformMatrix = {t} has {} entries for NDims = {ndims}",
                    v.len()
                )));
            }
            let mut axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            for (a, axis) in axes.iter_mut().enumerate().take(nd) {
                let mut d = [0.0; 3];
                d[..nd].copy_from_slice(&v[a * ndims..a * ndims + nd]);
                *axis = d;
            }
            Some(axes)
        }
        None => None,
    };
    let orientation = if offset.is_some() || matrix.is_some() {
        let axes = matrix.unwrap_or([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let (_, o) = common::from_axes(offset.unwrap_or([0.0; 3]), axes).ok_or_else(|| {
            err(
                "TransformMatrix has a zero or non-finite axis, or Offset is not finite"
                    .to_string(),
            )
        })?;
        Some(o)
    } else {
        None
    };
    if let Some(a) = field(&["AnatomicalOrientation"]) {
        notes.push(("anatomical orientation".into(), a.to_string()));
    }

    let dir = path.parent().unwrap_or(Path::new("."));
    let resolve = |name: &str| -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            dir.join(p)
        }
    };
    let value = data_value.trim();
    let data = if value.eq_ignore_ascii_case("LOCAL") {
        DataFile::Local
    } else if value
        .get(..4)
        .is_some_and(|p| p.eq_ignore_ascii_case("LIST"))
    {
        // LIST [nD]: file names follow, one per line (or several per line).
        let per = value.get(4..).unwrap_or("").trim();
        let file_dims = if per.is_empty() {
            nd.saturating_sub(1).max(1)
        } else {
            per.trim_end_matches(['D', 'd'])
                .trim()
                .parse::<usize>()
                .ok()
                .filter(|&d| (1..=nd).contains(&d))
                .ok_or_else(|| {
                    err(format!(
                        "ElementDataFile = {value}: cannot read the LIST's dimension"
                    ))
                })?
        };
        let files_needed: u64 = dims[file_dims..].iter().product();
        let text = std::str::from_utf8(&bytes[list_start..])
            .map_err(|_| err("the LIST of data files is not text".into()))?;
        let names: Vec<&str> = text.split_whitespace().collect();
        if names.len() as u64 != files_needed {
            return Err(err(format!(
                "ElementDataFile LIST names {} files, the sizes need {files_needed}",
                names.len()
            )));
        }
        if names.len() > MAX_FILES {
            return Err(err(format!(
                "ElementDataFile LIST names {} files: too many",
                names.len()
            )));
        }
        if !whole {
            return Err(err("header is longer than 1 MiB".into()));
        }
        DataFile::Many(names.into_iter().map(resolve).collect())
    } else if value.contains('%') {
        // A printf pattern: "slice%03d.raw first last [step]".
        let parts: Vec<&str> = value.split_whitespace().collect();
        if parts.len() < 3 || parts.len() > 4 {
            return Err(err(format!(
                "ElementDataFile = {value}: a pattern needs 'pattern first last [step]'"
            )));
        }
        let nums: Option<Vec<i64>> = parts[1..].iter().map(|t| t.parse().ok()).collect();
        let nums = nums.ok_or_else(|| err(format!("ElementDataFile = {value}: bad numbers")))?;
        let (first, last, step) = (nums[0], nums[1], nums.get(2).copied().unwrap_or(1));
        if step == 0 || (last - first).signum() * step.signum() < 0 {
            return Err(err(format!(
                "ElementDataFile = {value}: the range is empty or endless"
            )));
        }
        let count = ((last - first) / step + 1) as u64;
        if count != dims[nd - 1] || count as usize > MAX_FILES {
            return Err(err(format!(
                "ElementDataFile = {value} names {count} files, the sizes need {}",
                dims[nd - 1]
            )));
        }
        let mut files = Vec::with_capacity(count as usize);
        let mut i = first;
        for _ in 0..count {
            files.push(resolve(&printf_int(path, parts[0], i)?));
            i += step;
        }
        DataFile::Many(files)
    } else if value.is_empty() {
        return Err(err("ElementDataFile is empty: it names no data file".into()));
    } else {
        DataFile::One(resolve(value))
    };
    if matches!(data, DataFile::Many(_)) && compressed {
        return Err(err(
            "compressed data split over several files is not supported".into(),
        ));
    }
    super::checked_sizes(path, dims, ty.size())?;
    Ok(Header {
        ty,
        dims,
        spacing,
        big_endian,
        compressed,
        compressed_size,
        binary,
        header_size,
        data,
        data_offset: list_start as u64,
        orientation,
        notes,
    })
}

fn push_line(
    path: &Path,
    line: &[u8],
    fields: &mut Vec<(String, String)>,
    data_line: &mut Option<String>,
) -> Result<()> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let text = std::str::from_utf8(line).map_err(|_| {
        Error::file(
            path,
            format!(
                "header line {} is not text (not a MetaImage header?)",
                fields.len() + 1
            ),
        )
    })?;
    if text.trim().is_empty() || text.trim_start().starts_with('#') {
        return Ok(());
    }
    let Some((k, v)) = text.split_once('=') else {
        return Err(Error::file(
            path,
            format!(
                "header line '{}' is not 'Key = Value'",
                text.chars().take(80).collect::<String>()
            ),
        ));
    };
    let (k, v) = (k.trim(), v.trim());
    if k.eq_ignore_ascii_case("ElementDataFile") {
        *data_line = Some(v.to_string());
    } else {
        fields.push((k.to_string(), v.to_string()));
    }
    Ok(())
}

/// Formats one integer into a printf pattern with a single `%d`-style
/// conversion (`%d`, `%03d`, `%i`, `%5d`); `%%` stands for `%`.
fn printf_int(path: &Path, pattern: &str, v: i64) -> Result<String> {
    let bad = || {
        Error::file(
            path,
            format!("ElementDataFile pattern '{pattern}' is not a %d pattern"),
        )
    };
    let mut out = String::new();
    let mut chars = pattern.chars().peekable();
    let mut used = false;
    while let Some(c) = chars.next() {
        if c != '%' {
            out.push(c);
            continue;
        }
        if chars.peek() == Some(&'%') {
            chars.next();
            out.push('%');
            continue;
        }
        let mut spec = String::new();
        while let Some(&d) = chars.peek() {
            if d.is_ascii_digit() {
                spec.push(d);
                chars.next();
            } else {
                break;
            }
        }
        match chars.next() {
            Some('d') | Some('i') | Some('u') if !used => {}
            _ => return Err(bad()),
        }
        used = true;
        let zero = spec.starts_with('0');
        let width: usize = if spec.is_empty() {
            0
        } else {
            spec.parse().map_err(|_| bad())?
        };
        if width > 32 {
            return Err(bad());
        }
        if zero {
            out.push_str(&format!("{v:0width$}"));
        } else {
            out.push_str(&format!("{v:width$}"));
        }
    }
    if !used {
        return Err(bad());
    }
    Ok(out)
}

/// Bytes after the voxels that are only whitespace (a final newline) are tolerated.
fn trailing_ok(extra: &[u8]) -> bool {
    extra.len() <= 16 && extra.iter().all(|b| b.is_ascii_whitespace())
}

/// Reads the voxels from `source`, positioned at the start of the data file's
/// content (`len` bytes from there; for LOCAL, what follows the header).
fn read_one<R: Read + Seek>(
    path: &Path,
    h: &Header,
    mut source: R,
    len: u64,
    progress: Progress,
) -> Result<Vec<u8>> {
    let (count, bytes) = super::checked_sizes(path, h.dims, h.ty.size())?;
    let [x, y, z] = h.dims;
    let declared = format!("{x}×{y}×{z} {} voxels need {bytes} bytes", h.ty);
    let base = source.stream_position().map_err(|e| Error::io(path, e))?;
    if !h.binary {
        let limit = (count as u64).saturating_mul(64).saturating_add(4096);
        if len > limit {
            return Err(Error::file(
                path,
                format!("ascii data of {len} bytes is far longer than {count} values need"),
            ));
        }
        let text = common::read_exact_progress(path, &mut source, len as usize, progress)?;
        return Ok(common::parse_ascii(path, h.ty, &text, count, false)?.to_le_bytes_for(h));
    }
    if h.compressed {
        let avail = len.saturating_sub(h.header_size.max(0) as u64);
        let clen = match h.compressed_size {
            Some(n) if n > avail => {
                return Err(Error::file(
                    path,
                    format!(
                        "CompressedDataSize = {n}, but the file holds only {avail} bytes of data"
                    ),
                ))
            }
            Some(n) => n,
            None => avail,
        };
        common::check_ratio(path, Compression::Zlib, clen, bytes as u64, &declared)?;
        source
            .seek(SeekFrom::Start(base + h.header_size.max(0) as u64))
            .map_err(|e| Error::io(path, e))?;
        // The compressed bytes (no more than the file holds) in memory, then
        // one libdeflate pass; the streaming decoder names any problem.
        let out = if common::fits_in_memory(clen, bytes) {
            let packed =
                common::read_exact_progress(path, &mut source.take(clen), clen as usize, progress)?;
            match common::inflate_exact(Compression::Zlib, &packed, bytes) {
                Some(out) => out,
                None => {
                    common::decompress(path, Compression::Zlib, &packed[..], bytes, &|_, _| {})?
                }
            }
        } else {
            let reader = std::io::BufReader::new(source.take(clen));
            common::decompress(path, Compression::Zlib, reader, bytes, progress)?
        };
        check_length(path, out.len(), bytes, &declared)?;
        return Ok(out);
    }
    let skip = if h.header_size == -1 {
        if len < bytes as u64 {
            return Err(Error::file(
                path,
                format!("data is truncated: {declared}, the file holds {len}"),
            ));
        }
        len - bytes as u64
    } else {
        h.header_size as u64
    };
    let avail = len.saturating_sub(skip);
    if avail < bytes as u64 || (avail > bytes as u64 && h.header_size != -1) {
        let extra = avail.saturating_sub(bytes as u64);
        let tolerated = extra > 0 && extra <= 16 && {
            source
                .seek(SeekFrom::Start(base + skip + bytes as u64))
                .map_err(|e| Error::io(path, e))?;
            let tail = common::read_prefix(path, &mut source, 16)?;
            trailing_ok(&tail)
        };
        if !tolerated {
            check_length(
                path,
                avail.min(usize::MAX as u64) as usize,
                bytes,
                &declared,
            )?;
        }
    }
    source
        .seek(SeekFrom::Start(base + skip))
        .map_err(|e| Error::io(path, e))?;
    common::read_exact_progress(path, &mut source, bytes, progress)
}

trait ToBytesFor {
    fn to_le_bytes_for(&self, h: &Header) -> Vec<u8>;
}
impl ToBytesFor for crate::volume::VoxelData {
    /// ASCII values as bytes in the header's byte order, so they decode as binary ones do.
    fn to_le_bytes_for(&self, h: &Header) -> Vec<u8> {
        let mut b = self.to_le_bytes();
        if h.big_endian {
            let n = h.ty.size();
            b.chunks_exact_mut(n).for_each(|c| c.reverse());
        }
        b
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

fn finish(path: &Path, h: &Header, bytes: Vec<u8>) -> Result<Volume> {
    let data = VoxelData::from_byte_vec(h.ty, bytes, h.big_endian);
    let name = common::stem_without(path, &[".mha", ".mhd"]);
    let v = common::make_volume(path, name, h.dims, h.spacing, data)?;
    let mut v = common::orient(path, v, h.orientation)?;
    let how = match (&h.data, h.compressed, h.binary) {
        (DataFile::Local, ..) => "voxels in the header's file",
        (DataFile::One(_), ..) => "one data file",
        (DataFile::Many(_), ..) => "one data file per slice",
    };
    let enc = if !h.binary {
        ", ASCII"
    } else if h.compressed {
        ", zlib"
    } else {
        ""
    };
    let order = if h.big_endian && h.ty.size() > 1 {
        ", big-endian"
    } else {
        ""
    };
    v.notes
        .push(("format".into(), format!("MetaImage, {how}{enc}{order}")));
    v.notes.extend(h.notes.iter().cloned());
    Ok(v)
}

/// Reads a MetaImage whose header file's bytes are in memory; `path` names it
/// and locates data files.
pub fn from_bytes(path: &Path, bytes: &[u8], _options: &ReadOptions) -> Result<Volume> {
    let h = parse_header(path, bytes, true)?;
    read_with(
        path,
        &h,
        std::io::Cursor::new(bytes),
        bytes.len() as u64,
        &|_, _| {},
    )
}

fn read_with<R: Read + Seek>(
    path: &Path,
    h: &Header,
    mut own: R,
    own_len: u64,
    progress: Progress,
) -> Result<Volume> {
    let bytes = match &h.data {
        DataFile::Local => {
            own.seek(SeekFrom::Start(h.data_offset))
                .map_err(|e| Error::io(path, e))?;
            read_one(path, h, own, own_len - h.data_offset.min(own_len), progress)?
        }
        DataFile::One(p) => {
            drop(own);
            let (file, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            read_one(p, h, file, len, progress)?
        }
        DataFile::Many(files) => {
            drop(own);
            let (_, bytes) = super::checked_sizes(path, h.dims, h.ty.size())?;
            let per = bytes / files.len();
            let sub = Header {
                dims: [per as u64 / h.ty.size() as u64, 1, 1],
                ..h.clone()
            };
            let mut out = Vec::with_capacity(bytes);
            for (i, p) in files.iter().enumerate() {
                let (file, len) = super::open_regular(p).map_err(|e| {
                    Error::file(
                        path,
                        format!("its data file {} of {}: {e}", i + 1, files.len()),
                    )
                })?;
                let part = read_one(p, &sub, file, len, &|_, _| {})?;
                out.extend_from_slice(&part);
                progress((i + 1) as u64, files.len() as u64);
            }
            out
        }
    };
    finish(path, h, bytes)
}

/// The raw layout of a MetaImage (`formats::raw_layout`): binary,
/// uncompressed voxels in the header's file or one data file; None otherwise.
pub fn raw_layout(path: &Path) -> Result<Option<super::RawLayout>> {
    let (mut file, len) = super::open_regular(path)?;
    let head = common::read_prefix(path, &mut file, MAX_HEADER_BYTES)?;
    let h = parse_header(path, &head, head.len() as u64 == len)?;
    drop(head);
    if !h.binary || h.compressed {
        return Ok(None);
    }
    let (data, base, len) = match &h.data {
        DataFile::Local => (
            path.to_path_buf(),
            h.data_offset,
            len.saturating_sub(h.data_offset),
        ),
        DataFile::One(p) => {
            let (_, len) = super::open_regular(p)
                .map_err(|e| Error::file(path, format!("its data file: {e}")))?;
            (p.clone(), 0, len)
        }
        DataFile::Many(_) => return Ok(None),
    };
    let (_, bytes) = super::checked_sizes(path, h.dims, h.ty.size())?;
    let skip = if h.header_size == -1 {
        len.saturating_sub(bytes as u64)
    } else {
        h.header_size.max(0) as u64
    };
    if len.saturating_sub(skip) < bytes as u64 {
        let [x, y, z] = h.dims;
        return Err(Error::file(
            &data,
            format!(
                "data is truncated: {x}×{y}×{z} {} voxels need {bytes} bytes, the file holds {}",
                h.ty,
                len.saturating_sub(skip)
            ),
        ));
    }
    Ok(Some(super::RawLayout {
        data,
        offset: base + skip,
        scalar_type: h.ty,
        big_endian: h.big_endian,
        dims: common::dims_usize(h.dims),
        spacing: h.spacing,
        orientation: h.orientation,
        name: common::stem_without(path, &[".mha", ".mhd"]),
    }))
}

/// Reads a `.mha` or `.mhd` file.
pub fn read(path: impl AsRef<Path>, _options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    let head = common::read_prefix(path, &mut file, MAX_HEADER_BYTES)?;
    let h = parse_header(path, &head, head.len() as u64 == len)?;
    drop(head);
    read_with(path, &h, file, len, progress)
}
