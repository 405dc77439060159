//! NIfTI-1 and NIfTI-2: single `.nii` files, `.hdr`/`.img` pairs, each
//! optionally gzipped, either endian (told by `sizeof_hdr`). `scl_slope` and
//! `scl_inter` are applied; the orientation comes from the sform, else the
//! qform, turned from NIfTI's RAS+ into LPS as ITK and 3D Slicer do.

use super::common::{self, Compression};
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

const NIFTI1_SIZE: usize = 348;
const NIFTI2_SIZE: usize = 540;

/// What the header says.
#[derive(Debug, Clone)]
pub struct Header {
    /// 1 (NIfTI-1, 348-byte header) or 2 (NIfTI-2, 540 bytes).
    pub version: u8,
    /// Fields and voxels are big-endian (told by `sizeof_hdr`).
    pub big_endian: bool,
    /// The magic's pair form (`ni1`/`ni2`): the voxels are in a separate `.img`.
    pub pair: bool,
    /// NIfTI's datatype code (2 uint8, 4 int16, 16 float32, ...).
    pub datatype: i16,
    /// `dim[0]`: the number of dimensions (1 to 7); `dim[1..]`: their sizes.
    pub dim: [i64; 8],
    /// `pixdim[1..]`: the voxel size along each axis; the sign of `pixdim[0]`
    /// (qfac) flips the qform's third axis.
    pub pixdim: [f64; 8],
    /// Byte offset of the voxels in the `.nii` (or `.img`) file.
    pub vox_offset: f64,
    /// Stored values are read as `stored × scl_slope + scl_inter`; a slope of 0
    /// or not finite means no scaling.
    pub scl_slope: f64,
    /// Added after `scl_slope`.
    pub scl_inter: f64,
    /// Above 0: the qform (`quatern`, `qoffset`) places the volume.
    pub qform_code: i32,
    /// Above 0: the sform (`srow`) places the volume, ahead of the qform.
    pub sform_code: i32,
    /// The qform's rotation: quaternion components b, c, d (a follows from unit length).
    pub quatern: [f64; 3],
    /// The qform's translation: where voxel (0, 0, 0) sits, in RAS+.
    pub qoffset: [f64; 3],
    /// The sform: the rows x, y, z of the affine from voxel indices to RAS+
    /// (the last column is the translation).
    pub srow: [[f64; 4]; 3],
    /// The `descrip` text, kept as a note.
    pub descrip: String,
}

struct Fields<'a> {
    b: &'a [u8],
    big: bool,
}

impl Fields<'_> {
    fn i16(&self, at: usize) -> i16 {
        let a = [self.b[at], self.b[at + 1]];
        if self.big {
            i16::from_be_bytes(a)
        } else {
            i16::from_le_bytes(a)
        }
    }
    fn arr<const N: usize>(&self, at: usize) -> [u8; N] {
        self.b[at..at + N].try_into().unwrap()
    }
    fn i32(&self, at: usize) -> i32 {
        if self.big {
            i32::from_be_bytes(self.arr(at))
        } else {
            i32::from_le_bytes(self.arr(at))
        }
    }
    fn i64(&self, at: usize) -> i64 {
        if self.big {
            i64::from_be_bytes(self.arr(at))
        } else {
            i64::from_le_bytes(self.arr(at))
        }
    }
    fn f32(&self, at: usize) -> f64 {
        (if self.big {
            f32::from_be_bytes(self.arr(at))
        } else {
            f32::from_le_bytes(self.arr(at))
        }) as f64
    }
    fn f64(&self, at: usize) -> f64 {
        if self.big {
            f64::from_be_bytes(self.arr(at))
        } else {
            f64::from_le_bytes(self.arr(at))
        }
    }
    fn text(&self, at: usize, n: usize) -> String {
        let s = &self.b[at..at + n];
        let end = s.iter().position(|&c| c == 0).unwrap_or(n);
        String::from_utf8_lossy(&s[..end]).trim().to_string()
    }
}

/// The header's size from its first four bytes (`sizeof_hdr`), and whether it is big-endian.
fn header_size(first: &[u8]) -> Option<(usize, bool)> {
    let a: [u8; 4] = first.get(..4)?.try_into().ok()?;
    for (n, big) in [
        (i32::from_le_bytes(a), false),
        (i32::from_be_bytes(a), true),
    ] {
        if n == NIFTI1_SIZE as i32 {
            return Some((NIFTI1_SIZE, big));
        }
        if n == NIFTI2_SIZE as i32 {
            return Some((NIFTI2_SIZE, big));
        }
    }
    None
}

/// Whether these first bytes are a NIfTI header (for format detection).
pub fn is_nifti_header(first: &[u8]) -> bool {
    match header_size(first) {
        Some((NIFTI1_SIZE, _)) => {
            first.len() >= 348 && (&first[344..347] == b"n+1" || &first[344..347] == b"ni1")
        }
        Some(_) => first.len() >= 8 && (&first[4..7] == b"n+2" || &first[4..7] == b"ni2"),
        None => false,
    }
}

/// Parses a NIfTI-1 or NIfTI-2 header from its bytes (at least `sizeof_hdr` of them).
pub fn parse_header(path: &Path, b: &[u8]) -> Result<Header> {
    let err = |m: String| Error::file(path, m);
    let (size, big) = header_size(b).ok_or_else(|| {
        err("not a NIfTI file (sizeof_hdr is neither 348 nor 540 in either byte order)".into())
    })?;
    if b.len() < size {
        return Err(err(format!(
            "the NIfTI header is truncated: {} of {size} bytes",
            b.len()
        )));
    }
    let f = Fields { b, big };
    let h = if size == NIFTI1_SIZE {
        let magic = &b[344..348];
        let pair = match magic {
            b"n+1\0" => false,
            b"ni1\0" => true,
            _ => {
                return Err(err(format!(
                    "no NIfTI-1 magic ('n+1' or 'ni1') at byte 344, found {:?}: an Analyze 7.5 header is not supported",
                    String::from_utf8_lossy(magic)
                )))
            }
        };
        let mut dim = [0i64; 8];
        let mut pixdim = [0f64; 8];
        for i in 0..8 {
            dim[i] = f.i16(40 + 2 * i) as i64;
            pixdim[i] = f.f32(76 + 4 * i);
        }
        let mut srow = [[0f64; 4]; 3];
        for (r, row) in srow.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = f.f32(280 + 16 * r + 4 * c);
            }
        }
        Header {
            version: 1,
            big_endian: big,
            pair,
            datatype: f.i16(70),
            dim,
            pixdim,
            vox_offset: f.f32(108),
            scl_slope: f.f32(112),
            scl_inter: f.f32(116),
            qform_code: f.i16(252) as i32,
            sform_code: f.i16(254) as i32,
            quatern: [f.f32(256), f.f32(260), f.f32(264)],
            qoffset: [f.f32(268), f.f32(272), f.f32(276)],
            srow,
            descrip: f.text(148, 80),
        }
    } else {
        let magic = &b[4..12];
        let pair = match &magic[..4] {
            b"n+2\0" => false,
            b"ni2\0" => true,
            _ => {
                return Err(err(format!(
                    "no NIfTI-2 magic ('n+2' or 'ni2') at byte 4, found {:?}",
                    String::from_utf8_lossy(&magic[..4])
                )))
            }
        };
        let mut dim = [0i64; 8];
        let mut pixdim = [0f64; 8];
        for i in 0..8 {
            dim[i] = f.i64(16 + 8 * i);
            pixdim[i] = f.f64(104 + 8 * i);
        }
        let mut srow = [[0f64; 4]; 3];
        for (r, row) in srow.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = f.f64(400 + 32 * r + 8 * c);
            }
        }
        let vox = f.i64(168);
        Header {
            version: 2,
            big_endian: big,
            pair,
            datatype: f.i16(12),
            dim,
            pixdim,
            vox_offset: vox as f64,
            scl_slope: f.f64(176),
            scl_inter: f.f64(184),
            qform_code: f.i32(344),
            sform_code: f.i32(348),
            quatern: [f.f64(352), f.f64(360), f.f64(368)],
            qoffset: [f.f64(376), f.f64(384), f.f64(392)],
            srow,
            descrip: f.text(240, 80),
        }
    };
    Ok(h)
}

fn scalar_type(path: &Path, datatype: i16) -> Result<ScalarType> {
    Ok(match datatype {
        2 => ScalarType::U8,
        4 => ScalarType::I16,
        8 => ScalarType::I32,
        16 => ScalarType::F32,
        64 => ScalarType::F64,
        256 => ScalarType::I8,
        512 => ScalarType::U16,
        768 => ScalarType::U32,
        other => {
            let name = match other {
                1 => "binary (1 bit)",
                32 => "complex64",
                128 => "RGB24",
                1024 => "int64",
                1280 => "uint64",
                1536 => "float128",
                1792 => "complex128",
                2048 => "complex256",
                2304 => "RGBA32",
                _ => "unknown",
            };
            return Err(Error::file(
                path,
                format!(
                    "NIfTI datatype {other} ({name}) is not supported (voxray reads int8, uint8, int16, uint16, int32, uint32, float32, float64)"
                ),
            ));
        }
    })
}

/// What the header means for reading: the grid, which volume, where it starts.
struct Layout {
    ty: ScalarType,
    dims: [u64; 3],
    /// Bytes of one 3-D volume.
    vol_bytes: usize,
    /// Bytes from the start of the data stream to the volume read.
    start: u64,
    /// Bytes from the start of the data stream to the end of the declared data.
    end: u64,
    notes: Vec<(String, String)>,
}

fn layout(path: &Path, h: &Header, options: &ReadOptions) -> Result<Layout> {
    let err = |m: String| Error::file(path, m);
    let ty = scalar_type(path, h.datatype)?;
    let ndim = h.dim[0];
    if !(1..=7).contains(&ndim) {
        return Err(err(format!(
            "dim[0] = {ndim}: the number of dimensions must be 1 to 7"
        )));
    }
    let ndim = ndim as usize;
    let mut d = [1u64; 8];
    for (i, (di, &hi)) in d.iter_mut().zip(&h.dim).enumerate().take(ndim + 1).skip(1) {
        if hi < 1 {
            return Err(err(format!("dim[{i}] = {hi}: every size must be positive")));
        }
        *di = hi as u64;
    }
    if let Some(i) = (6..=7).find(|&i| d[i] > 1) {
        return Err(err(format!(
            "dim[{i}] = {}: NIfTI files with more than five dimensions are not supported",
            d[i]
        )));
    }
    let dims = [d[1], d[2], d[3]];
    let (_, vol_bytes) = super::checked_sizes(path, dims, ty.size())?;
    let mut notes = Vec::new();
    let t = common::pick_index(path, d[4], options.time, "--time", "time point")?;
    let c = common::pick_index(path, d[5], options.channel, "--channel", "component")?;
    if d[4] > 1 {
        notes.push(("time point".into(), format!("{t} of 0–{}", d[4] - 1)));
    }
    if d[5] > 1 {
        notes.push(("component".into(), format!("{c} of 0–{}", d[5] - 1)));
    }
    let vox = h.vox_offset;
    if !((0.0..9.0e15).contains(&vox)) {
        return Err(err(format!("vox_offset {vox} is not a valid byte offset")));
    }
    let vox = vox.floor() as u64;
    let header_len = if h.version == 1 {
        NIFTI1_SIZE
    } else {
        NIFTI2_SIZE
    } as u64;
    if !h.pair && vox < header_len {
        return Err(err(format!(
            "vox_offset {vox} points inside the {header_len}-byte header"
        )));
    }
    let overflow = || err("the declared data size overflows".to_string());
    // NIfTI-2 sizes are 64-bit: time points × components can overflow.
    let nvols = d[4].checked_mul(d[5]).ok_or_else(overflow)?;
    let total = (vol_bytes as u64).checked_mul(nvols).ok_or_else(overflow)?;
    let end = vox.checked_add(total).ok_or_else(overflow)?;
    let index = t as u64 + d[4] * c as u64;
    let start = vox + index * vol_bytes as u64;
    Ok(Layout {
        ty,
        dims,
        vol_bytes,
        start,
        end,
        notes,
    })
}

/// The spacing and orientation the header gives, with a note on where they came from.
fn geometry(
    path: &Path,
    h: &Header,
    dims: [u64; 3],
) -> Result<([f64; 3], Option<Orientation>, String)> {
    // pixdim[1..3], the spacing wherever the sform does not give it.
    let mut pix = [1.0f64; 3];
    let mut pix_problem = None;
    for a in 0..3 {
        let v = h.pixdim[a + 1].abs();
        if v.is_finite() && v > 0.0 {
            pix[a] = v;
        } else if dims[a] > 1 {
            pix_problem = Some(format!(
                "pixdim[{}] = {}: the spacing along an axis of {} voxels must be positive",
                a + 1,
                h.pixdim[a + 1],
                dims[a]
            ));
        }
    }
    if h.sform_code > 0 {
        let col = |c: usize| ras_col(h.srow[0][c], h.srow[1][c], h.srow[2][c]);
        let origin = ras_col(h.srow[0][3], h.srow[1][3], h.srow[2][3]);
        if let Some((spacing, o)) = common::from_axes(origin, [col(0), col(1), col(2)]) {
            return Ok((spacing, Some(o), format!("sform (code {})", h.sform_code)));
        }
    }
    if let Some(p) = pix_problem {
        return Err(Error::file(path, p));
    }
    if h.qform_code > 0 {
        let [b, c, d] = h.quatern;
        let sq = b * b + c * c + d * d;
        let (a, b, c, d) = if sq > 1.0 {
            // Rounding can push the sum past 1: a is then 0 and (b, c, d) a unit vector.
            let n = sq.sqrt();
            (0.0, b / n, c / n, d / n)
        } else {
            ((1.0 - sq).sqrt(), b, c, d)
        };
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let col = |k: usize| {
            let s = if k == 2 { qfac } else { 1.0 } * pix[k];
            ras_col(r[0][k] * s, r[1][k] * s, r[2][k] * s)
        };
        let origin = ras_col(h.qoffset[0], h.qoffset[1], h.qoffset[2]);
        if let Some((_, o)) = common::from_axes(origin, [col(0), col(1), col(2)]) {
            return Ok((pix, Some(o), format!("qform (code {})", h.qform_code)));
        }
    }
    Ok((pix, None, "none (pixdim only)".into()))
}

fn ras_col(x: f64, y: f64, z: f64) -> [f64; 3] {
    common::ras_to_lps([x, y, z])
}

/// Applies `scl_slope`/`scl_inter` where they change anything.
fn scale(h: &Header, data: VoxelData, notes: &mut Vec<(String, String)>) -> VoxelData {
    let (slope, inter) = (
        h.scl_slope,
        if h.scl_inter.is_finite() {
            h.scl_inter
        } else {
            0.0
        },
    );
    if !slope.is_finite() || slope == 0.0 || (slope == 1.0 && inter == 0.0) {
        return data;
    }
    notes.push((
        "scaling".into(),
        format!(
            "stored {} × {slope} + {inter} (scl_slope, scl_inter)",
            data.scalar_type()
        ),
    ));
    match data {
        VoxelData::F64(v) => VoxelData::F64(
            v.into_iter()
                .map(|x| x * slope + inter)
                .collect::<Vec<_>>()
                .into(),
        ),
        other => {
            let n = other.len();
            VoxelData::F32(
                (0..n)
                    .map(|i| (other.get_f64(i) * slope + inter) as f32)
                    .collect::<Vec<_>>()
                    .into(),
            )
        }
    }
}

/// Reads the voxels of `lay` from a data stream of `len` bytes (compressed
/// when `comp` says so) positioned at its start.
#[allow(clippy::too_many_arguments)]
fn read_voxels<R: Read>(
    path: &Path,
    h: &Header,
    lay: &Layout,
    mut s: R,
    already: u64,
    len: u64,
    comp: Option<Compression>,
    progress: Progress,
) -> Result<(Vec<u8>, Vec<u8>)> {
    let [x, y, z] = lay.dims;
    let declared = format!(
        "{x}×{y}×{z} {} voxels from byte {} need {} bytes",
        lay.ty, lay.start, lay.end
    );
    match comp {
        None => {
            if len < lay.end {
                return Err(Error::file(
                    path,
                    format!("file is truncated: {declared}, it holds {len}"),
                ));
            }
        }
        Some(kind) => common::check_ratio(path, kind, len, lay.end, &declared)?,
    }
    let _ = h;
    let skip = lay.start - already;
    // The extensions between the header and the voxels: kept (up to 64 kB)
    // for voxray's own exact geometry, the rest skipped.
    let mut extensions = Vec::new();
    let kept = (&mut s)
        .take(skip.min(64 << 10))
        .read_to_end(&mut extensions)
        .map_err(|e| {
            Error::file(
                path,
                format!("corrupt or truncated data before the voxels: {e}"),
            )
        })? as u64;
    let skipped = kept
        + std::io::copy(&mut (&mut s).take(skip - kept), &mut std::io::sink()).map_err(|e| {
            Error::file(
                path,
                format!("corrupt or truncated data before the voxels: {e}"),
            )
        })?;
    if skipped < skip {
        return Err(Error::file(
            path,
            format!(
                "data is truncated: {declared}, the data ends at byte {}",
                already + skipped
            ),
        ));
    }
    let mut buf = crate::mem::byte_buffer(lay.vol_bytes.min(64 << 20));
    let mut chunk = vec![0u8; (1 << 20).min(lay.vol_bytes.max(1))];
    while buf.len() < lay.vol_bytes {
        let want = (lay.vol_bytes - buf.len()).min(chunk.len());
        match s.read(&mut chunk[..want]) {
            Ok(0) => {
                return Err(Error::file(
                    path,
                    format!(
                        "data is truncated: {declared}, the data ends at byte {}",
                        lay.start + buf.len() as u64
                    ),
                ))
            }
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                let what = comp.map(|c| c.name()).unwrap_or("file");
                return Err(Error::file(
                    path,
                    format!(
                        "corrupt or truncated {what} data after {} voxel bytes: {e}",
                        buf.len()
                    ),
                ));
            }
        }
        progress(buf.len() as u64, lay.vol_bytes as u64);
    }
    Ok((buf, extensions))
}

fn is_gzip(first: &[u8]) -> bool {
    first.starts_with(&[0x1f, 0x8b])
}

/// Reads the header from a stream (the first bytes of the file or of its gzip stream).
fn header_from<R: Read>(path: &Path, s: &mut R) -> Result<Header> {
    let mut first = Vec::new();
    s.by_ref()
        .take(4)
        .read_to_end(&mut first)
        .map_err(|e| Error::file(path, format!("cannot read the NIfTI header: {e}")))?;
    let (size, _) = header_size(&first).ok_or_else(|| {
        Error::file(
            path,
            "not a NIfTI file (sizeof_hdr is neither 348 nor 540 in either byte order)",
        )
    })?;
    s.by_ref()
        .take(size as u64 - 4)
        .read_to_end(&mut first)
        .map_err(|e| Error::file(path, format!("cannot read the NIfTI header: {e}")))?;
    parse_header(path, &first)
}

fn finish(
    path: &Path,
    h: &Header,
    mut lay: Layout,
    bytes: Vec<u8>,
    extensions: &[u8],
    how: String,
) -> Result<Volume> {
    let ((spacing, orientation), from) = placement(path, h, lay.dims, extensions)?;
    let data = VoxelData::from_byte_vec(lay.ty, bytes, h.big_endian);
    let mut notes = vec![(
        "format".to_string(),
        format!(
            "NIfTI-{}, {}-endian{how}",
            h.version,
            if h.big_endian { "big" } else { "little" }
        ),
    )];
    let data = scale(h, data, &mut notes);
    notes.append(&mut lay.notes);
    notes.push(("orientation from".into(), from));
    if !h.descrip.is_empty() {
        notes.push(("description".into(), h.descrip.clone()));
    }
    let name = common::stem_without(
        path,
        &[".nii.gz", ".nii", ".hdr.gz", ".img.gz", ".hdr", ".img"],
    );
    let v = common::make_volume(path, name, lay.dims, spacing, data)?;
    let mut v = common::orient(path, v, orientation)?;
    v.notes = notes;
    Ok(v)
}

/// Reads a single-file NIfTI whose bytes are in memory (`.nii` or `.nii.gz`).
pub fn from_bytes(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Volume> {
    let len = bytes.len() as u64;
    if is_gzip(bytes) {
        let mut s = flate2::bufread::MultiGzDecoder::new(bytes);
        read_single(
            path,
            &mut s,
            len,
            Some(Compression::Gzip),
            options,
            &|_, _| {},
        )
    } else {
        let mut s = bytes;
        read_single(path, &mut s, len, None, options, &|_, _| {})
    }
}

fn read_single<R: Read>(
    path: &Path,
    s: &mut R,
    len: u64,
    comp: Option<Compression>,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let h = header_from(path, s)?;
    if h.pair {
        return Err(Error::file(
            path,
            "is the header of a .hdr/.img pair (magic 'ni1'/'ni2'): its voxels are in the .img file beside it",
        ));
    }
    let lay = layout(path, &h, options)?;
    let size = if h.version == 1 {
        NIFTI1_SIZE
    } else {
        NIFTI2_SIZE
    } as u64;
    let (bytes, ext) = read_voxels(path, &h, &lay, s, size, len, comp, progress)?;
    let how = if comp.is_some() { ", gzip" } else { "" };
    finish(path, &h, lay, bytes, &ext, how.to_string())
}

/// Opens a file as a stream of its content: gunzipped when it is gzip.
/// Returns the stream, the file's length, and the compression.
fn open_stream(path: &Path) -> Result<(Box<dyn Read>, u64, Option<Compression>)> {
    let (mut file, len) = super::open_regular(path)?;
    let mut magic = [0u8; 2];
    let n = common::read_prefix(path, &mut file, 2)?;
    magic[..n.len()].copy_from_slice(&n);
    use std::io::Seek;
    file.seek(std::io::SeekFrom::Start(0))
        .map_err(|e| Error::io(path, e))?;
    let reader = BufReader::with_capacity(1 << 16, file);
    if is_gzip(&magic[..n.len()]) {
        Ok((
            Box::new(flate2::bufread::MultiGzDecoder::new(reader)),
            len,
            Some(Compression::Gzip),
        ))
    } else {
        Ok((Box::new(reader), len, None))
    }
}

/// The other file of a `.hdr`/`.img` pair: `name` with `from` swapped for
/// `to` (keeping the case), with or without `.gz`, whichever exists.
fn partner(path: &Path, to: &str) -> Option<PathBuf> {
    let name = path.file_name()?.to_str()?;
    let base = if name.to_ascii_lowercase().ends_with(".gz") {
        name.get(..name.len() - 3)?
    } else {
        name
    };
    let stem = base.get(..base.len().checked_sub(4)?)?;
    let up = to.to_ascii_uppercase();
    [
        format!("{stem}{to}"),
        format!("{stem}{to}.gz"),
        format!("{stem}{up}"),
        format!("{stem}{up}.gz"),
        format!("{stem}{up}.GZ"),
    ]
    .iter()
    .map(|c| path.with_file_name(c))
    .find(|p| p.is_file())
}

fn pair_kind(path: &Path) -> Option<&'static str> {
    let lower = path.file_name()?.to_str()?.to_ascii_lowercase();
    let base = lower.strip_suffix(".gz").unwrap_or(&lower);
    if base.ends_with(".hdr") {
        Some(".hdr")
    } else if base.ends_with(".img") {
        Some(".img")
    } else {
        None
    }
}

/// The raw layout of a NIfTI file (`formats::raw_layout`): an uncompressed
/// `.nii` or `.hdr`/`.img` pair whose values are not scaled; None otherwise.
pub fn raw_layout(path: &Path, options: &ReadOptions) -> Result<Option<super::RawLayout>> {
    let (hdr_path, img_path) = match pair_kind(path) {
        Some(".img") => match partner(path, ".hdr") {
            Some(hdr) => (hdr, Some(path.to_path_buf())),
            None => return Ok(None),
        },
        _ => (path.to_path_buf(), None),
    };
    let (mut s, len, comp) = open_stream(&hdr_path)?;
    if comp.is_some() {
        return Ok(None);
    }
    let h = header_from(&hdr_path, &mut s)?;
    drop(s);
    let slope = h.scl_slope;
    let inter = if h.scl_inter.is_finite() {
        h.scl_inter
    } else {
        0.0
    };
    if slope.is_finite() && slope != 0.0 && !(slope == 1.0 && inter == 0.0) {
        return Ok(None);
    }
    let lay = layout(&hdr_path, &h, options)?;
    let (data, extensions) = if !h.pair && img_path.is_none() {
        if len < lay.end {
            return Err(Error::file(
                &hdr_path,
                format!(
                    "file is truncated: the voxels end at byte {}, it holds {len}",
                    lay.end
                ),
            ));
        }
        // The extensions between the header and the voxels, as the reader keeps them.
        let size = if h.version == 1 {
            NIFTI1_SIZE
        } else {
            NIFTI2_SIZE
        } as u64;
        let mut ext = Vec::new();
        let (mut f, _) = super::open_regular(&hdr_path)?;
        use std::io::{Seek, SeekFrom};
        f.seek(SeekFrom::Start(size))
            .map_err(|e| Error::io(&hdr_path, e))?;
        f.take(lay.start.saturating_sub(size).min(64 << 10))
            .read_to_end(&mut ext)
            .map_err(|e| Error::io(&hdr_path, e))?;
        (hdr_path.clone(), ext)
    } else {
        let img = match img_path {
            Some(p) => p,
            None => match partner(&hdr_path, ".img") {
                Some(p) => p,
                None => return Ok(None),
            },
        };
        let (_, _, comp) = open_stream(&img)?;
        if comp.is_some() {
            return Ok(None);
        }
        (img, Vec::new())
    };
    let (spacing, orientation) = placement(&hdr_path, &h, lay.dims, &extensions)?.0;
    Ok(Some(super::RawLayout {
        data,
        offset: lay.start,
        scalar_type: lay.ty,
        big_endian: h.big_endian,
        dims: common::dims_usize(lay.dims),
        spacing,
        orientation,
        name: common::stem_without(
            &hdr_path,
            &[".nii.gz", ".nii", ".hdr.gz", ".img.gz", ".hdr", ".img"],
        ),
    }))
}

/// The spacing and orientation a volume gets (the header's, or voxray's
/// exact extension's), and where they came from.
#[allow(clippy::type_complexity)]
fn placement(
    path: &Path,
    h: &Header,
    dims: [u64; 3],
    extensions: &[u8],
) -> Result<(([f64; 3], Option<Orientation>), String)> {
    let (mut spacing, mut orientation, mut from) = geometry(path, h, dims)?;
    if let Some((s, o)) = exact_geometry(extensions, h.version, spacing, orientation) {
        (spacing, orientation) = (s, o);
        from += ", exact values from voxray's extension";
    }
    Ok(((spacing, orientation), from))
}

/// Reads a NIfTI file (`.nii`, `.nii.gz`, or either file of a `.hdr`/`.img` pair).
pub fn read(path: impl AsRef<Path>, options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let path = path.as_ref();
    let (hdr_path, img_path) = match pair_kind(path) {
        Some(".img") => {
            let hdr = partner(path, ".hdr").ok_or_else(|| {
                Error::file(
                    path,
                    "is the data of a .hdr/.img pair, but no .hdr file lies beside it",
                )
            })?;
            (hdr, Some(path.to_path_buf()))
        }
        _ => (path.to_path_buf(), None),
    };
    let (mut s, len, comp) = open_stream(&hdr_path)?;
    let h = header_from(&hdr_path, &mut s)?;
    if !h.pair && img_path.is_none() {
        // A single file: the voxels follow the header.
        let lay = layout(&hdr_path, &h, options)?;
        let size = if h.version == 1 {
            NIFTI1_SIZE
        } else {
            NIFTI2_SIZE
        } as u64;
        let (bytes, ext) = read_voxels(&hdr_path, &h, &lay, s, size, len, comp, progress)?;
        let how = if comp.is_some() { ", gzip" } else { "" };
        return finish(&hdr_path, &h, lay, bytes, &ext, how.to_string());
    }
    drop(s);
    let img = match img_path {
        Some(p) => p,
        None => partner(&hdr_path, ".img").ok_or_else(|| {
            Error::file(
                &hdr_path,
                "is the header of a .hdr/.img pair, but no .img file lies beside it",
            )
        })?,
    };
    let lay = layout(&hdr_path, &h, options)?;
    let (s, len, comp) =
        open_stream(&img).map_err(|e| Error::file(&hdr_path, format!("its data file: {e}")))?;
    let (bytes, _) = read_voxels(&img, &h, &lay, s, 0, len, comp, progress)?;
    let how = format!(
        ", .hdr/.img pair{}",
        if comp.is_some() { ", gzip" } else { "" }
    );
    finish(&hdr_path, &h, lay, bytes, &[], how)
}

/// The NIfTI-1 datatype code of a scalar type.
fn datatype_of(ty: ScalarType) -> i16 {
    match ty {
        ScalarType::U8 => 2,
        ScalarType::I16 => 4,
        ScalarType::I32 => 8,
        ScalarType::F32 => 16,
        ScalarType::F64 => 64,
        ScalarType::I8 => 256,
        ScalarType::U16 => 512,
        ScalarType::U32 => 768,
    }
}

/// The qform of a rotation (columns: the axes' directions in RAS) as
/// nifti1_io's `nifti_mat44_to_quatern` finds it: (b, c, d) and qfac, where
/// qfac −1 stands for a reflection (the third column negated).
fn quaternion(mut r: [[f64; 3]; 3]) -> ([f64; 3], f64) {
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    let qfac = if det < 0.0 { -1.0 } else { 1.0 };
    if qfac < 0.0 {
        for row in r.iter_mut() {
            row[2] = -row[2];
        }
    }
    let a = r[0][0] + r[1][1] + r[2][2] + 1.0;
    let (a, b, c, d) = if a > 0.5 {
        let a = 0.5 * a.sqrt();
        (
            a,
            0.25 * (r[2][1] - r[1][2]) / a,
            0.25 * (r[0][2] - r[2][0]) / a,
            0.25 * (r[1][0] - r[0][1]) / a,
        )
    } else {
        let (xd, yd, zd) = (
            1.0 + r[0][0] - (r[1][1] + r[2][2]),
            1.0 + r[1][1] - (r[0][0] + r[2][2]),
            1.0 + r[2][2] - (r[0][0] + r[1][1]),
        );
        if xd > 1.0 {
            let b = 0.5 * xd.sqrt();
            (
                0.25 * (r[2][1] - r[1][2]) / b,
                b,
                0.25 * (r[0][1] + r[1][0]) / b,
                0.25 * (r[0][2] + r[2][0]) / b,
            )
        } else if yd > 1.0 {
            let c = 0.5 * yd.sqrt();
            (
                0.25 * (r[0][2] - r[2][0]) / c,
                0.25 * (r[0][1] + r[1][0]) / c,
                c,
                0.25 * (r[1][2] + r[2][1]) / c,
            )
        } else {
            let d = 0.5 * zd.sqrt();
            (
                0.25 * (r[1][0] - r[0][1]) / d,
                0.25 * (r[0][2] + r[2][0]) / d,
                0.25 * (r[1][2] + r[2][1]) / d,
                d,
            )
        }
    };
    // The quaternion with a ≥ 0 (a is not stored).
    let s = if a < 0.0 { -1.0 } else { 1.0 };
    ([b * s, c * s, d * s], qfac)
}

/// Writes a NIfTI file (`.nii`, or gzip-compressed `.nii.gz`), little
/// endian, voxels in their stored type: NIfTI-1, or NIfTI-2 where an axis
/// is longer than NIfTI-1's sizes hold. A volume with an orientation gets an
/// sform and a matching qform (code 1, scanner; LPS turned into NIfTI's
/// RAS); one without gets pixdim only, so it reads back without an
/// orientation. The exact f64 spacing and orientation also go into a
/// comment extension that voxray reads back, so a round trip keeps them to
/// the bit although NIfTI-1's fields are f32.
pub fn write(path: impl AsRef<Path>, volume: &Volume) -> Result<()> {
    let path = path.as_ref();
    let gz = path
        .file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.to_ascii_lowercase().ends_with(".gz"));
    let [x, y, z] = volume.dims;
    let sp = volume.spacing;
    // RAS columns of the axes (LPS with x and y negated), the sform's rows.
    let ras = |v: [f64; 3]| [-v[0], -v[1], v[2]];
    let oriented = volume.orientation.map(|o| {
        let cols = o.directions.map(ras);
        let r = [0, 1, 2].map(|row| [0, 1, 2].map(|c| cols[c][row]));
        let (quat, qfac) = quaternion(r);
        // + 0.0: no negative zeros in the file.
        let srow = [0, 1, 2].map(|row| {
            let o = ras(o.origin);
            [
                r[row][0] * sp[0] + 0.0,
                r[row][1] * sp[1] + 0.0,
                r[row][2] * sp[2] + 0.0,
                o[row] + 0.0,
            ]
        });
        (quat, qfac, ras(o.origin), srow)
    });
    // NIfTI-1 (which ITK, SimpleITK and 3D Slicer read; NIfTI-2 they do
    // not), unless an axis is too long for its i16 sizes.
    let v2 = volume.dims.iter().any(|&d| d > i16::MAX as usize);
    // (offsets of the fields that differ between the versions)
    struct L {
        size: usize,
        datatype: usize,
        dim: usize,
        pixdim: usize,
        vox_offset: usize,
        slope: usize,
        descrip: usize,
        qform: usize,
        quatern: usize,
        srow: usize,
        units: usize,
    }
    let l = if v2 {
        L {
            size: 540,
            datatype: 12,
            dim: 16,
            pixdim: 104,
            vox_offset: 168,
            slope: 176,
            descrip: 240,
            qform: 344,
            quatern: 352,
            srow: 400,
            units: 500,
        }
    } else {
        L {
            size: 348,
            datatype: 70,
            dim: 40,
            pixdim: 76,
            vox_offset: 108,
            slope: 112,
            descrip: 148,
            qform: 252,
            quatern: 256,
            srow: 280,
            units: 123,
        }
    };
    // voxray's exact geometry as a comment extension (code 6), which other
    // readers pass over: the f32 fields keep what they can, the extension the rest.
    let mut ext = geometry_text(volume).into_bytes();
    ext.resize((ext.len() + 8).div_ceil(16) * 16 - 8, 0);
    let offset = l.size + 4 + 8 + ext.len();
    let mut h = vec![0u8; offset];
    h[l.size] = 1; // extensions follow
    h[l.size + 4..l.size + 8].copy_from_slice(&((ext.len() + 8) as i32).to_le_bytes());
    h[l.size + 8..l.size + 12].copy_from_slice(&6i32.to_le_bytes());
    h[l.size + 12..offset].copy_from_slice(&ext);
    let int = |h: &mut Vec<u8>, at: usize, v: i64, wide: bool| {
        if wide {
            h[at..at + 8].copy_from_slice(&v.to_le_bytes())
        } else {
            h[at..at + 2].copy_from_slice(&(v as i16).to_le_bytes())
        }
    };
    let real = |h: &mut Vec<u8>, at: usize, v: f64| {
        if v2 {
            h[at..at + 8].copy_from_slice(&v.to_le_bytes())
        } else {
            h[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes())
        }
    };
    let w = if v2 { 8 } else { 4 };
    h[0..4].copy_from_slice(&(l.size as i32).to_le_bytes());
    let ty = volume.scalar_type();
    h[l.datatype..l.datatype + 2].copy_from_slice(&datatype_of(ty).to_le_bytes());
    h[l.datatype + 2..l.datatype + 4].copy_from_slice(&((ty.size() * 8) as i16).to_le_bytes());
    for (i, d) in [3usize, x, y, z, 1, 1, 1, 1].iter().enumerate() {
        int(&mut h, l.dim + i * if v2 { 8 } else { 2 }, *d as i64, v2);
    }
    let qfac = oriented.map_or(1.0, |(_, q, _, _)| q);
    for (i, v) in [qfac, sp[0], sp[1], sp[2], 1.0, 1.0, 1.0, 1.0]
        .iter()
        .enumerate()
    {
        real(&mut h, l.pixdim + w * i, *v);
    }
    if v2 {
        h[l.vox_offset..l.vox_offset + 8].copy_from_slice(&(offset as i64).to_le_bytes());
    } else {
        real(&mut h, l.vox_offset, offset as f64);
    }
    real(&mut h, l.slope, 1.0);
    if let Some((quat, _, origin, srow)) = oriented {
        h[l.qform..l.qform + 2].copy_from_slice(&1i16.to_le_bytes());
        let sform = l.qform + if v2 { 4 } else { 2 };
        h[sform..sform + 2].copy_from_slice(&1i16.to_le_bytes());
        for (i, v) in quat.into_iter().chain(origin).enumerate() {
            real(&mut h, l.quatern + w * i, v);
        }
        for (i, v) in srow.into_iter().flatten().enumerate() {
            real(&mut h, l.srow + w * i, v);
        }
    }
    h[l.units] = 2; // millimetres
    let descrip = b"written by voxray";
    h[l.descrip..l.descrip + descrip.len()].copy_from_slice(descrip);
    if v2 {
        h[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    } else {
        h[344..348].copy_from_slice(b"n+1\0");
    }
    super::write_voxels(
        path,
        &h,
        &volume.data,
        gz.then(flate2::Compression::fast),
        true,
    )
}

const GEOMETRY_TAG: &str = "voxray-geometry";

/// `voxray-geometry spacing=… origin=… directions=…` (shortest exact decimals).
fn geometry_text(volume: &Volume) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut t = format!("{GEOMETRY_TAG} spacing={}", list(&volume.spacing));
    if let Some(o) = &volume.orientation {
        t += &format!(
            " origin={} directions={}",
            list(&o.origin),
            list(&o.directions.concat())
        );
    }
    t
}

/// voxray's exact geometry from the extensions, when one holds it and it
/// agrees with what the header's own fields say (to their f32 precision): a
/// header edited by another tool since keeps its own values.
fn exact_geometry(
    ext: &[u8],
    version: u8,
    spacing: [f64; 3],
    orientation: Option<Orientation>,
) -> Option<([f64; 3], Option<Orientation>)> {
    // The 4-byte extension flag comes first; its first byte says whether any follow.
    if ext.first().copied().unwrap_or(0) == 0 {
        return None;
    }
    let mut at = 4usize;
    while at + 8 <= ext.len() {
        let size = i32::from_le_bytes(ext[at..at + 4].try_into().ok()?);
        let code = i32::from_le_bytes(ext[at + 4..at + 8].try_into().ok()?);
        let end = at.checked_add(usize::try_from(size).ok()?)?;
        if size < 8 || end > ext.len() {
            return None;
        }
        if code == 6 {
            let text = std::str::from_utf8(&ext[at + 8..end]).ok()?;
            let text = text.trim_end_matches('\0');
            if let Some(rest) = text.strip_prefix(GEOMETRY_TAG) {
                return parse_geometry(rest, version, spacing, orientation);
            }
        }
        at = end;
    }
    None
}

fn parse_geometry(
    text: &str,
    version: u8,
    spacing: [f64; 3],
    orientation: Option<Orientation>,
) -> Option<([f64; 3], Option<Orientation>)> {
    let field = |name: &str| -> Option<Vec<f64>> {
        let v = text.split_whitespace().find_map(|w| w.strip_prefix(name))?;
        v.split(',').map(|x| x.parse().ok()).collect()
    };
    // The header's values are the exact ones rounded to f32 (NIfTI-2: equal).
    let close = |a: f64, b: f64| {
        let tol = if version == 1 {
            1e-6 * a.abs().max(1.0)
        } else {
            1e-12 * a.abs().max(1.0)
        };
        (a - b).abs() <= tol
    };
    let s: [f64; 3] = field("spacing=")?.try_into().ok()?;
    if !(0..3).all(|a| close(s[a], spacing[a])) {
        return None;
    }
    let o = match (field("origin="), field("directions="), orientation) {
        (Some(origin), Some(d), Some(header)) if origin.len() == 3 && d.len() == 9 => {
            let origin: [f64; 3] = origin.try_into().ok()?;
            let directions = [[d[0], d[1], d[2]], [d[3], d[4], d[5]], [d[6], d[7], d[8]]];
            let agrees = (0..3).all(|a| close(origin[a], header.origin[a]))
                && (0..3).all(|a| {
                    (0..3).all(|c| (directions[a][c] - header.directions[a][c]).abs() < 1e-5)
                });
            if !agrees {
                return None;
            }
            Some(Orientation { origin, directions })
        }
        (None, None, None) => None,
        _ => return None,
    };
    Some((s, o))
}
