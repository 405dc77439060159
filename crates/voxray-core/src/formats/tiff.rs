//! TIFF: multi-page stacks (classic and BigTIFF; 8, 16, 32-bit integers and
//! 32/64-bit floats; uncompressed, LZW, Deflate, PackBits; strips or tiles),
//! ImageJ hyperstacks, OME-TIFF, and a folder of single-page slices.
//!
//! * **ImageJ** (`ImageJ=` in the first page's ImageDescription): x/y spacing
//!   from XResolution/YResolution (pixels per unit), z from `spacing=`; pages
//!   are ordered t, z, c (c fastest) after `channels=`, `slices=`, `frames=`;
//!   `ReadOptions::channel` and `::time` pick one (default 0).
//! * **OME-TIFF** (`<OME` XML in the first page's ImageDescription): the first
//!   image's Pixels: SizeZ/SizeC/SizeT in its DimensionOrder, and
//!   PhysicalSizeX/Y/Z as the spacing (in the file's units, micrometres by
//!   default); channel and time picked as for ImageJ.
//! * **A folder** of TIFF files: each file one slice, in natural name order
//!   (`slice_2` before `slice_10`).
//!
//! Every page must match the first in size and type (the error names the
//! page). Before decoding, each page's strips or tiles must lie inside the
//! file, and the pixels they claim must be no more than their compression can
//! produce from their bytes (so a bomb fails before anything is allocated).
//! Colour and multi-sample images are refused: voxray reads scalar volumes.

use super::{common, Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{ScalarType, Volume, VoxelData};
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

/// A stack's layout: how many channels, slices and time points its pages
/// hold, and the stride of each in the page sequence.
#[derive(Clone, Copy, Debug)]
struct Layout {
    channels: usize,
    slices: usize,
    frames: usize,
    stride_c: usize,
    stride_z: usize,
    stride_t: usize,
}

impl Layout {
    fn plain(pages: usize) -> Layout {
        Layout {
            channels: 1,
            slices: pages,
            frames: 1,
            stride_c: 0,
            stride_z: 1,
            stride_t: 0,
        }
    }
}

/// The first page's description of the stack.
struct StackInfo {
    layout: Layout,
    spacing: [f64; 3],
    notes: Vec<(String, String)>,
}

/// What one page is: its size and sample type.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PageKind {
    width: u32,
    height: u32,
    bits: u8,
    /// 1 unsigned, 2 signed, 3 float.
    format: u16,
}

impl PageKind {
    fn describe(&self) -> String {
        let kind = match self.format {
            2 => "signed",
            3 => "float",
            _ => "unsigned",
        };
        format!("{}×{} {}-bit {kind}", self.width, self.height, self.bits)
    }
    fn bytes(&self) -> u64 {
        self.width as u64 * self.height as u64 * (self.bits as u64 / 8).max(1)
    }
}

fn tiff_err(path: &Path, what: &str, e: tiff::TiffError) -> Error {
    Error::file(path, format!("{what}: {e}"))
}

/// Reads a TIFF file, or a folder of single-page TIFF slices.
pub fn read(path: &Path, options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return read_folder(path, progress);
    }
    let (_, len) = super::open_regular(path)?;
    let open = || super::open_regular(path).map(|(f, _)| f);
    read_stack(path, &open, len, options, progress)
}

/// A read buffer that survives seeks into what it holds. The decoder seeks
/// before every tag value; `BufReader` drops its buffer on each seek, which
/// costs a system call per tag, so walking a stack's IFDs cost more than
/// reading its pixels. Reads as large as the buffer go straight through.
struct SeekBuf<R> {
    inner: R,
    buf: Box<[u8]>,
    /// The file position of `buf[0]`, and how much of `buf` is valid.
    start: u64,
    filled: usize,
    /// The logical position, and whether `inner` is there.
    pos: u64,
    inner_at: Option<u64>,
}

impl<R: Read + Seek> SeekBuf<R> {
    fn new(inner: R) -> Self {
        SeekBuf {
            inner,
            buf: vec![0; 4096].into_boxed_slice(),
            start: 0,
            filled: 0,
            pos: 0,
            inner_at: Some(0),
        }
    }
    fn place_inner(&mut self) -> std::io::Result<()> {
        if self.inner_at != Some(self.pos) {
            self.inner.seek(std::io::SeekFrom::Start(self.pos))?;
            self.inner_at = Some(self.pos);
        }
        Ok(())
    }
}

impl<R: Read + Seek> Read for SeekBuf<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        let end = self.start + self.filled as u64;
        if self.pos < self.start || self.pos >= end {
            if out.len() >= self.buf.len() {
                self.place_inner()?;
                let n = self.inner.read(out)?;
                self.pos += n as u64;
                self.inner_at = Some(self.pos);
                return Ok(n);
            }
            self.place_inner()?;
            self.filled = self.inner.read(&mut self.buf)?;
            self.start = self.pos;
            self.inner_at = Some(self.pos + self.filled as u64);
            if self.filled == 0 {
                return Ok(0);
            }
        }
        let at = (self.pos - self.start) as usize;
        let n = out.len().min(self.filled - at);
        out[..n].copy_from_slice(&self.buf[at..at + n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl<R: Read + Seek> Seek for SeekBuf<R> {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.pos = match to {
            std::io::SeekFrom::Start(p) => p,
            std::io::SeekFrom::Current(d) => self.pos.checked_add_signed(d).ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before the start")
            })?,
            std::io::SeekFrom::End(_) => {
                let p = self.inner.seek(to)?;
                self.inner_at = Some(p);
                p
            }
        };
        Ok(self.pos)
    }
}

/// Reads a TIFF held in memory (the fuzzer's entry point); `path` names it.
pub fn from_bytes(path: &Path, bytes: &[u8], options: &ReadOptions) -> Result<Volume> {
    let open = || Ok(std::io::Cursor::new(bytes));
    read_stack(path, &open, bytes.len() as u64, options, &|_, _| {})
}

/// The decoder's limits: tag values (which the crate also bounds by its
/// decoding buffer) no longer than the file, and a decoded page of at most
/// `page_bytes` (which `check_page_data` has bounded by the stored bytes).
fn limits(len: u64, page_bytes: u64) -> Limits {
    let mut l = Limits::default();
    let values = len.min(64 << 20) as usize;
    l.ifd_value_size = values;
    l.decoding_buffer_size = (page_bytes as usize).saturating_add(64).max(values);
    l
}

/// A decoder whose decoded pages may hold at most `page_bytes` bytes.
fn open_decoder<R: Read + Seek>(
    path: &Path,
    reader: R,
    len: u64,
    page_bytes: u64,
) -> Result<Decoder<R>> {
    Ok(Decoder::new(reader)
        .map_err(|e| tiff_err(path, "not a readable TIFF", e))?
        .with_limits(limits(len, page_bytes)))
}

/// The kind of the decoder's current page, refusing what voxray cannot show.
fn page_kind<R: Read + Seek>(path: &Path, d: &mut Decoder<R>, page: usize) -> Result<PageKind> {
    let err = |e| tiff_err(path, &format!("page {}", page + 1), e);
    let (width, height) = d.dimensions().map_err(err)?;
    let color = d.colortype().map_err(err)?;
    let bits = match color {
        tiff::ColorType::Gray(b) => b,
        other => {
            return Err(Error::file(
                path,
                format!(
                    "page {} is a {other:?} image: voxray reads grey-scale (one sample per pixel) volumes",
                    page + 1
                ),
            ))
        }
    };
    let format = d
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .map_err(err)?
        .and_then(|v| v.first().copied())
        .unwrap_or(1);
    let ok = match format {
        1 | 2 => matches!(bits, 8 | 16 | 32),
        3 => matches!(bits, 16 | 32 | 64),
        _ => false,
    };
    if !ok {
        return Err(Error::file(
            path,
            format!(
                "page {}: {bits}-bit samples of format {format} are not supported (8, 16, 32-bit integers, 16/32/64-bit floats)",
                page + 1
            ),
        ));
    }
    Ok(PageKind {
        width,
        height,
        bits,
        format,
    })
}

/// The most a compression can expand its bytes (and a little slack).
fn max_ratio(compression: u16) -> Option<u64> {
    Some(match compression {
        1 => 1,
        5 => 4096, // LZW: a 9-bit code can stand for up to 4096 bytes
        8 | 32946 => 1032,
        32773 => 64, // PackBits: 2 bytes for a run of 128
        _ => return None,
    })
}

/// Checks that the current page's strips or tiles lie in the file and can
/// hold the page; returns the page's decoded size in bytes.
fn check_page_data<R: Read + Seek>(
    path: &Path,
    d: &mut Decoder<R>,
    page: usize,
    kind: &PageKind,
    len: u64,
) -> Result<u64> {
    let err = |e| tiff_err(path, &format!("page {}", page + 1), e);
    let compression = d
        .find_tag_unsigned::<u16>(Tag::Compression)
        .map_err(err)?
        .unwrap_or(1);
    let Some(ratio) = max_ratio(compression) else {
        return Err(Error::file(
            path,
            format!(
                "page {}: compression {compression} is not supported (voxray reads uncompressed, LZW, Deflate and PackBits TIFF)",
                page + 1
            ),
        ));
    };
    let (offsets, counts) = match d.find_tag(Tag::TileOffsets).map_err(err)? {
        Some(_) => (Tag::TileOffsets, Tag::TileByteCounts),
        None => (Tag::StripOffsets, Tag::StripByteCounts),
    };
    let offs = d.get_tag_u64_vec(offsets).map_err(err)?;
    let cnts = d.get_tag_u64_vec(counts).map_err(err)?;
    if offs.len() != cnts.len() {
        return Err(Error::file(
            path,
            format!(
                "page {}: {} data offsets but {} byte counts",
                page + 1,
                offs.len(),
                cnts.len()
            ),
        ));
    }
    let mut stored = 0u64;
    for (&o, &c) in offs.iter().zip(cnts.iter()) {
        if o.checked_add(c).is_none_or(|end| end > len) {
            return Err(Error::file(
                path,
                format!(
                    "page {}: a strip or tile of {c} bytes at {o} lies past the end of the file ({len} bytes): truncated?",
                    page + 1
                ),
            ));
        }
        stored += c;
    }
    let need = kind.bytes();
    if need > stored.saturating_mul(ratio).saturating_add(4096) {
        return Err(Error::file(
            path,
            format!(
                "page {}: {} pixels need {need} bytes, more than its {stored} stored bytes can hold with compression {compression} (corrupt, or a compression bomb)",
                page + 1,
                kind.describe()
            ),
        ));
    }
    Ok(need)
}

fn read_stack<R: Read + Seek + Send>(
    path: &Path,
    open: &(dyn Fn() -> Result<R> + Sync),
    len: u64,
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let mut d = open_decoder(path, SeekBuf::new(open()?), len, 0)?;
    let first = page_kind(path, &mut d, 0)?;
    let description = d
        .get_tag_ascii_string(Tag::ImageDescription)
        .unwrap_or_default();
    // Count the pages (each IFD costs a few bytes of the file; the decoder
    // refuses cycles), at most one per 8 bytes of file, and check each one
    // while the decoder is at it (so the IFDs are walked once): its kind, that
    // its data lies in the file, and where its plain bytes are. Only the
    // pages the layout selects must pass.
    let check_here =
        |d: &mut Decoder<SeekBuf<R>>, p: usize| -> Result<(PageKind, Option<(u64, u64)>)> {
            let kind = page_kind(path, d, p)?;
            check_page_data(path, d, p, &kind, len)?;
            Ok((kind, plain_strips(d, &kind)))
        };
    let mut checks = vec![Some(check_here(&mut d, 0))];
    let mut pages = 1usize;
    while d.more_images() {
        d.next_image()
            .map_err(|e| tiff_err(path, &format!("page {}", pages + 1), e))?;
        checks.push(Some(check_here(&mut d, pages)));
        pages += 1;
        if pages as u64 > len / 8 {
            return Err(Error::file(path, "more pages than the file can hold"));
        }
    }
    let info = if description.starts_with("ImageJ=") {
        imagej_info(path, &mut d, &description, pages)?
    } else if description.contains("<OME") {
        ome_info(path, &description, pages)?
    } else {
        StackInfo {
            layout: Layout::plain(pages),
            spacing: [1.0; 3],
            notes: Vec::new(),
        }
    };
    let l = info.layout;
    let c = options.channel.unwrap_or(0);
    let t = options.time.unwrap_or(0);
    if c >= l.channels {
        return Err(Error::file(
            path,
            format!("has {} channel(s): channel {c} does not exist", l.channels),
        ));
    }
    if t >= l.frames {
        return Err(Error::file(
            path,
            format!("has {} time point(s): time {t} does not exist", l.frames),
        ));
    }
    let selected: Vec<usize> = (0..l.slices)
        .map(|z| c * l.stride_c + z * l.stride_z + t * l.stride_t)
        .collect();
    let (_, total_bytes) = super::checked_sizes(
        path,
        [first.width as u64, first.height as u64, l.slices as u64],
        (first.bits as usize / 8).max(1),
    )?;
    // Check every selected page before decoding any, and see whether the
    // selected pages' pixels are one run of plain bytes in the file.
    let mut run = Some((u64::MAX, u64::MAX));
    for &p in &selected {
        let (kind, plain) = checks.get_mut(p).and_then(Option::take).ok_or_else(|| {
            Error::file(
                path,
                format!("the layout names page {}, the file has {pages}", p + 1),
            )
        })??;
        if kind != first {
            return Err(Error::file(
                path,
                format!(
                    "page {} is {}, page 1 is {}: the pages of a stack must agree",
                    p + 1,
                    kind.describe(),
                    first.describe()
                ),
            ));
        }
        run = match (run, plain) {
            (Some((u64::MAX, _)), Some((a, b))) => Some((a, b)),
            (Some((start, end)), Some((a, b))) if a == end => Some((start, b)),
            _ => None,
        };
    }
    let big_endian = d.byte_order() == tiff::tags::ByteOrder::BigEndian;
    // Altogether no more than the whole file can expand to.
    if total_bytes as u64 > len.saturating_mul(4096).saturating_add(1 << 20) {
        return Err(Error::file(
            path,
            "the pages claim more pixels than the file can hold",
        ));
    }
    let n = selected.len() as u64;
    let data = match (run, scalar_type(&first)) {
        // Uncompressed pages stored back to back (as tifffile, ImageJ and
        // most microscopes write them): one read, no decoding.
        (Some((start, end)), Some(ty)) if end - start == total_bytes as u64 => {
            let mut r = open()?;
            r.seek(std::io::SeekFrom::Start(start))
                .map_err(|e| Error::io(path, e))?;
            let bytes = common::read_exact_progress(path, &mut r, total_bytes, progress)?;
            VoxelData::from_byte_vec(ty, bytes, big_endian)
        }
        _ => {
            progress(0, n);
            decode_pages(path, open, len, &first, &selected, progress)?
        }
    };
    // `cells.ome.tif` is named `cells`.
    let name = super::volume_name(path);
    let name = name
        .strip_suffix(".ome")
        .map(str::to_string)
        .unwrap_or(name);
    let mut v = Volume::new(
        name,
        [first.width as usize, first.height as usize, l.slices],
        info.spacing,
        data,
    )
    .map_err(|e| Error::file(path, e.to_string()))?;
    v.notes = info.notes;
    Ok(v)
}

/// The bytes `[start, end)` of the file that hold the current page's pixels,
/// when they are uncompressed strips, one after another, in pixel order, with
/// no predictor, one sample per pixel and nothing between them.
fn plain_strips<R: Read + Seek>(d: &mut Decoder<R>, kind: &PageKind) -> Option<(u64, u64)> {
    let tag = |d: &mut Decoder<R>, t| d.find_tag_unsigned::<u32>(t).ok().flatten();
    if tag(d, Tag::Compression).unwrap_or(1) != 1
        || tag(d, Tag::Predictor).unwrap_or(1) != 1
        || tag(d, Tag::SamplesPerPixel).unwrap_or(1) != 1
        || tag(d, Tag::FillOrder).unwrap_or(1) != 1
        || d.find_tag(Tag::TileOffsets).ok().flatten().is_some()
    {
        return None;
    }
    let offs = d.get_tag_u64_vec(Tag::StripOffsets).ok()?;
    let cnts = d.get_tag_u64_vec(Tag::StripByteCounts).ok()?;
    let start = *offs.first()?;
    let mut end = start;
    for (&o, &c) in offs.iter().zip(cnts.iter()) {
        if o != end {
            return None;
        }
        end = o.checked_add(c)?;
    }
    (offs.len() == cnts.len() && end - start == kind.bytes()).then_some((start, end))
}

/// The voxel type of a page kind; None for 16-bit floats (decoded apart, to f32).
fn scalar_type(kind: &PageKind) -> Option<ScalarType> {
    Some(match (kind.bits, kind.format) {
        (8, 2) => ScalarType::I8,
        (8, _) => ScalarType::U8,
        (16, 2) => ScalarType::I16,
        (16, 3) => return None,
        (16, _) => ScalarType::U16,
        (32, 2) => ScalarType::I32,
        (32, 3) => ScalarType::F32,
        (32, _) => ScalarType::U32,
        (64, 3) => ScalarType::F64,
        _ => return None,
    })
}

/// Decodes the selected pages (all of `kind`, checked) straight into one
/// typed buffer, runs of pages in parallel, each run with a decoder of its own.
fn decode_pages<R: Read + Seek + Send>(
    path: &Path,
    open: &(dyn Fn() -> Result<R> + Sync),
    len: u64,
    kind: &PageKind,
    selected: &[usize],
    progress: Progress,
) -> Result<VoxelData> {
    let Some(ty) = scalar_type(kind) else {
        // 16-bit floats: page by page through the crate's own buffers.
        let mut pieces = Vec::with_capacity(selected.len());
        let mut d = open_decoder(path, SeekBuf::new(open()?), len, kind.bytes())?;
        for (z, &p) in selected.iter().enumerate() {
            d.seek_to_image(p)
                .map_err(|e| tiff_err(path, &format!("page {}", p + 1), e))?;
            pieces.push(decode_page(path, &mut d, p)?);
            progress(z as u64 + 1, selected.len() as u64);
        }
        return concat(path, pieces);
    };
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU64, Ordering};
    let page = kind.bytes() as usize;
    let n = selected.len();
    // A few runs per thread, so that uneven pages still balance.
    let runs = (rayon::current_num_threads() * 4).clamp(1, n.max(1));
    let per = n.div_ceil(runs);
    let done = AtomicU64::new(0);
    let fill = |bytes: &mut [u8]| -> Result<()> {
        bytes
            .par_chunks_mut(page * per)
            .zip(selected.par_chunks(per))
            .try_for_each(|(out, pages)| {
                let mut d = open_decoder(path, SeekBuf::new(open()?), len, kind.bytes())?;
                for (k, &p) in pages.iter().enumerate() {
                    let err = |e| tiff_err(path, &format!("page {}", p + 1), e);
                    d.seek_to_image(p).map_err(err)?;
                    d.read_image_bytes(&mut out[k * page..(k + 1) * page])
                        .map_err(err)?;
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, n as u64);
                }
                Ok(())
            })
    };
    fn typed<T: bytemuck::Pod>(
        count: usize,
        fill: impl FnOnce(&mut [u8]) -> Result<()>,
    ) -> Result<Vec<T>> {
        let mut v = crate::mem::zeroed_vec(count);
        fill(bytemuck::cast_slice_mut(&mut v))?;
        Ok(v)
    }
    let count = page / ty.size() * n;
    Ok(match ty {
        ScalarType::I8 => VoxelData::I8(typed(count, fill)?.into()),
        ScalarType::U8 => VoxelData::U8(typed(count, fill)?.into()),
        ScalarType::I16 => VoxelData::I16(typed(count, fill)?.into()),
        ScalarType::U16 => VoxelData::U16(typed(count, fill)?.into()),
        ScalarType::I32 => VoxelData::I32(typed(count, fill)?.into()),
        ScalarType::U32 => VoxelData::U32(typed(count, fill)?.into()),
        ScalarType::F32 => VoxelData::F32(typed(count, fill)?.into()),
        ScalarType::F64 => VoxelData::F64(typed(count, fill)?.into()),
    })
}

fn decode_page<R: Read + Seek>(
    path: &Path,
    d: &mut Decoder<R>,
    page: usize,
) -> Result<DecodingResult> {
    d.read_image()
        .map_err(|e| tiff_err(path, &format!("page {}", page + 1), e))
}

/// Joins decoded pages into one typed voxel array.
fn concat(path: &Path, pieces: Vec<DecodingResult>) -> Result<VoxelData> {
    // Every page holds the same number of samples: reserve once.
    let per_page = pieces.first().map_or(0, |p| match p {
        DecodingResult::U8(v) => v.len(),
        DecodingResult::I8(v) => v.len(),
        DecodingResult::U16(v) => v.len(),
        DecodingResult::I16(v) => v.len(),
        DecodingResult::U32(v) => v.len(),
        DecodingResult::I32(v) => v.len(),
        DecodingResult::F16(v) => v.len(),
        DecodingResult::F32(v) => v.len(),
        DecodingResult::F64(v) => v.len(),
        _ => 0,
    });
    let total = per_page * pieces.len();
    macro_rules! join {
        ($variant:ident, $out:ident) => {{
            let mut all = Vec::with_capacity(total);
            for p in pieces {
                match p {
                    DecodingResult::$variant(v) => all.extend(v),
                    _ => return Err(Error::file(path, "pages decode to different types")),
                }
            }
            VoxelData::$out(all.into())
        }};
    }
    Ok(match pieces.first() {
        Some(DecodingResult::U8(_)) => join!(U8, U8),
        Some(DecodingResult::I8(_)) => join!(I8, I8),
        Some(DecodingResult::U16(_)) => join!(U16, U16),
        Some(DecodingResult::I16(_)) => join!(I16, I16),
        Some(DecodingResult::U32(_)) => join!(U32, U32),
        Some(DecodingResult::I32(_)) => join!(I32, I32),
        Some(DecodingResult::F32(_)) => join!(F32, F32),
        Some(DecodingResult::F64(_)) => join!(F64, F64),
        Some(DecodingResult::F16(_)) => {
            let mut all = Vec::with_capacity(total);
            for p in pieces {
                match p {
                    DecodingResult::F16(v) => all.extend(v.into_iter().map(f32::from)),
                    _ => return Err(Error::file(path, "pages decode to different types")),
                }
            }
            VoxelData::F32(all.into())
        }
        _ => {
            return Err(Error::file(
                path,
                "64-bit integer samples are not supported",
            ))
        }
    })
}

/// `key=value` lines of an ImageJ description.
fn imagej_info<R: Read + Seek>(
    path: &Path,
    d: &mut Decoder<R>,
    description: &str,
    pages: usize,
) -> Result<StackInfo> {
    let get = |key: &str| {
        description.lines().find_map(|l| {
            let (k, v) = l.split_once('=')?;
            (k.trim() == key).then(|| v.trim().to_string())
        })
    };
    let count = |key: &str| -> Result<usize> {
        match get(key) {
            None => Ok(1),
            Some(v) => v
                .parse::<usize>()
                .ok()
                .filter(|&n| n >= 1)
                .ok_or_else(|| Error::file(path, format!("ImageJ {key}={v} is not a count"))),
        }
    };
    let channels = count("channels")?;
    let frames = count("frames")?;
    let slices = match get("slices") {
        Some(_) => count("slices")?,
        None => pages / (channels * frames).max(1),
    };
    let needed = channels
        .checked_mul(slices)
        .and_then(|n| n.checked_mul(frames))
        .unwrap_or(usize::MAX);
    if needed > pages {
        return Err(Error::file(
            path,
            format!(
                "ImageJ says {channels} channel(s) × {slices} slice(s) × {frames} frame(s) = {needed} pages, the file holds {pages} (ImageJ's contiguous >4 GB layout is not supported)"
            ),
        ));
    }
    d.seek_to_image(0)
        .map_err(|e| tiff_err(path, "page 1", e))?;
    let resolution = |d: &mut Decoder<R>, tag: Tag| -> Option<f64> {
        match d.find_tag(tag).ok()?? {
            tiff::decoder::ifd::Value::Rational(n, dd) if n > 0 && dd > 0 => {
                Some(dd as f64 / n as f64)
            }
            v => v.into_f64().ok().filter(|x| *x > 0.0).map(|x| 1.0 / x),
        }
    };
    let sx = resolution(d, Tag::XResolution).unwrap_or(1.0);
    let sy = resolution(d, Tag::YResolution).unwrap_or(sx);
    let sz = get("spacing")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(1.0);
    let mut notes = vec![(
        "ImageJ hyperstack".to_string(),
        format!("{channels} channel(s), {slices} slice(s), {frames} frame(s)"),
    )];
    if let Some(unit) = get("unit") {
        notes.push(("unit".into(), unit));
    }
    Ok(StackInfo {
        layout: Layout {
            channels,
            slices,
            frames,
            stride_c: 1,
            stride_z: channels,
            stride_t: channels * slices,
        },
        spacing: [sx, sy, sz],
        notes,
    })
}

/// The value of attribute `name` in the XML start tag `tag` (`<Pixels ...>`).
fn xml_attr(tag: &str, name: &str) -> Option<String> {
    let mut rest = tag;
    loop {
        let at = rest.find(name)?;
        let before = rest[..at].chars().last();
        let after = &rest[at + name.len()..];
        let after_t = after.trim_start();
        if before.is_some_and(|c| c.is_whitespace()) && after_t.starts_with('=') {
            let v = after_t[1..].trim_start();
            let quote = v.chars().next()?;
            if quote != '"' && quote != '\'' {
                return None;
            }
            let end = v[1..].find(quote)?;
            return Some(v[1..1 + end].to_string());
        }
        rest = after;
    }
}

/// The first image's Pixels element of an OME-XML description.
fn ome_info(path: &Path, xml: &str, pages: usize) -> Result<StackInfo> {
    let start = xml
        .find("<Pixels ")
        .or_else(|| xml.find(":Pixels "))
        .ok_or_else(|| Error::file(path, "the OME-XML has no Pixels element"))?;
    let end = xml[start..]
        .find('>')
        .map(|e| start + e)
        .ok_or_else(|| Error::file(path, "the OME-XML's Pixels element is not closed"))?;
    let tag = &xml[start..end];
    let size =
        |n: &str| -> Result<usize> {
            match xml_attr(tag, n) {
                None => Ok(1),
                Some(v) => v.parse::<usize>().ok().filter(|&x| x >= 1).ok_or_else(|| {
                    Error::file(path, format!("OME-XML {n}=\"{v}\" is not a count"))
                }),
            }
        };
    let (zs, cs, ts) = (size("SizeZ")?, size("SizeC")?, size("SizeT")?);
    // Interleaved RGB channels are samples of one page, not pages.
    let samples = xml[end..]
        .find("SamplesPerPixel=\"")
        .and_then(|i| {
            let v = &xml[end + i + 17..];
            v[..v.find('"')?].parse::<usize>().ok()
        })
        .unwrap_or(1);
    let cs_pages = if samples > 1 { cs / samples } else { cs }.max(1);
    let order = xml_attr(tag, "DimensionOrder").unwrap_or_else(|| "XYZCT".into());
    if order.len() != 5 || !order.starts_with("XY") {
        return Err(Error::file(
            path,
            format!("OME-XML DimensionOrder '{order}' is not one of XY followed by Z, C, T"),
        ));
    }
    let mut stride = 1usize;
    let (mut sz, mut sc, mut st) = (0, 0, 0);
    for ch in order[2..].chars() {
        match ch {
            'Z' => {
                sz = stride;
                stride = stride.saturating_mul(zs);
            }
            'C' => {
                sc = stride;
                stride = stride.saturating_mul(cs_pages);
            }
            'T' => {
                st = stride;
                stride = stride.saturating_mul(ts);
            }
            _ => {
                return Err(Error::file(
                    path,
                    format!("OME-XML DimensionOrder '{order}' is not XY followed by Z, C, T"),
                ))
            }
        }
    }
    if stride > pages {
        return Err(Error::file(
            path,
            format!(
                "OME-XML says SizeZ={zs} SizeC={cs} SizeT={ts} ({stride} pages), the file holds {pages}"
            ),
        ));
    }
    let phys = |n: &str| {
        xml_attr(tag, n)
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    let sx = phys("PhysicalSizeX").unwrap_or(1.0);
    let sy = phys("PhysicalSizeY").unwrap_or(sx);
    let szp = phys("PhysicalSizeZ").unwrap_or(1.0);
    let mut notes = vec![(
        "OME-TIFF".to_string(),
        format!("SizeZ {zs}, SizeC {cs}, SizeT {ts}, DimensionOrder {order}"),
    )];
    if let Some(u) = xml_attr(tag, "PhysicalSizeXUnit") {
        notes.push(("unit".into(), u));
    } else if phys("PhysicalSizeX").is_some() {
        notes.push(("unit".into(), "µm".into()));
    }
    Ok(StackInfo {
        layout: Layout {
            channels: cs_pages,
            slices: zs,
            frames: ts,
            stride_c: sc,
            stride_z: sz,
            stride_t: st,
        },
        spacing: [sx, sy, szp],
        notes,
    })
}

/// Compares names with their digit runs as numbers: `slice_2` < `slice_10`.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, _) => return Ordering::Less,
            (_, None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let da = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let db = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (&a[..da], &b[..db]);
                let ta: &[u8] = &na[na.iter().take_while(|&&c| c == b'0').count()..];
                let tb: &[u8] = &nb[nb.iter().take_while(|&&c| c == b'0').count()..];
                let o = ta.len().cmp(&tb.len()).then(ta.cmp(tb)).then(da.cmp(&db));
                if o != Ordering::Equal {
                    return o;
                }
                a = &a[da..];
                b = &b[db..];
            }
            (Some(x), Some(y)) => {
                let o = x
                    .to_ascii_lowercase()
                    .cmp(&y.to_ascii_lowercase())
                    .then(x.cmp(y));
                if o != Ordering::Equal {
                    return o;
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

/// A folder of TIFF slices: every file that starts like TIFF, in natural
/// name order, one slice each (its first page).
fn read_folder(folder: &Path, progress: Progress) -> Result<Volume> {
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(folder).map_err(|e| Error::io(folder, e))? {
        let entry = entry.map_err(|e| Error::io(folder, e))?;
        let p = entry.path();
        if !p.is_file() {
            continue;
        }
        let mut magic = [0u8; 4];
        let ok = std::fs::File::open(&p)
            .and_then(|mut f| f.read_exact(&mut magic))
            .is_ok();
        if ok && super::is_tiff_magic(&magic) {
            files.push((entry.file_name().to_string_lossy().into_owned(), p));
        }
    }
    if files.is_empty() {
        return Err(Error::file(folder, "holds no TIFF files"));
    }
    files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    let n = files.len() as u64;
    progress(0, n);
    let mut first: Option<(PageKind, PathBuf, [f64; 3])> = None;
    let mut pieces = Vec::with_capacity(files.len());
    for (z, (_, p)) in files.iter().enumerate() {
        let (file, len) = super::open_regular(p)?;
        let mut d = open_decoder(p, std::io::BufReader::new(file), len, 0)?;
        let kind = page_kind(p, &mut d, 0)?;
        match &first {
            None => {
                let description = d
                    .get_tag_ascii_string(Tag::ImageDescription)
                    .unwrap_or_default();
                let spacing = if description.starts_with("ImageJ=") {
                    imagej_info(p, &mut d, &description, usize::MAX)
                        .map(|i| i.spacing)
                        .unwrap_or([1.0; 3])
                } else {
                    [1.0; 3]
                };
                super::checked_sizes(
                    folder,
                    [kind.width as u64, kind.height as u64, n],
                    (kind.bits as usize / 8).max(1),
                )?;
                first = Some((kind, p.clone(), spacing));
            }
            Some((k0, p0, _)) if *k0 != kind => {
                return Err(Error::file(
                    p,
                    format!(
                        "is {}, the first slice ({}) is {}: the slices must agree",
                        kind.describe(),
                        p0.display(),
                        k0.describe()
                    ),
                ));
            }
            _ => {}
        }
        check_page_data(p, &mut d, 0, &kind, len)?;
        let (file, _) = super::open_regular(p)?;
        let mut d = open_decoder(p, std::io::BufReader::new(file), len, kind.bytes())?;
        pieces.push(decode_page(p, &mut d, 0)?);
        progress(z as u64 + 1, n);
    }
    let (kind, _, spacing) = first.expect("at least one file");
    let data = concat(folder, pieces)?;
    let mut v = Volume::new(
        super::volume_name(folder),
        [kind.width as usize, kind.height as usize, files.len()],
        spacing,
        data,
    )
    .map_err(|e| Error::file(folder, e.to_string()))?;
    v.notes.push((
        "slices".into(),
        format!(
            "{} TIFF files, first {}, last {}",
            files.len(),
            files[0].0,
            files[files.len() - 1].0
        ),
    ));
    Ok(v)
}
