//! DICOM: a series of single-frame files in a folder (or named by one of its
//! files), or an enhanced multi-frame file.
//!
//! voxray parses DICOM itself (a small, bounded parser: every element's length
//! is checked against the bytes that hold it before anything is read or
//! allocated, sequences nest at most [`MAX_DEPTH`] deep) and decodes pixels
//! with its own RLE and deflate code and `jpeg-decoder` (pure Rust) for JPEG
//! baseline and lossless.
//!
//! * **Series.** Files are grouped by SeriesInstanceUID. With several series
//!   the one with the most slices opens (`ReadOptions::series` picks another)
//!   and `Volume::notes` lists them all.
//! * **Order.** Slices are sorted by ImagePositionPatient projected on the
//!   normal of ImageOrientationPatient (row × column cosines), never by file
//!   name or InstanceNumber.
//! * **Spacing.** The slice step is the mean step between consecutive sorted
//!   positions (a vector, so a tilted gantry keeps its true geometry in the
//!   orientation). *Uneven spacing is an error*: every step must agree with the
//!   mean to within 1 % of its length (at least 0.001 mm), else the error names
//!   the gap and the two files around it (a missing slice, usually). Voxray
//!   renders on a regular grid, so silently resampling or ignoring a gap would
//!   show anatomy at the wrong place. Two slices at one position are an error
//!   too (the series holds several volumes: echoes, phases).
//! * **Values.** RescaleSlope/RescaleIntercept are applied (per slice): the
//!   result is `i16` when every rescaled value is an integer that fits, else
//!   `f32`; without a rescale (or with the identity) the stored type is kept.
//!   Bits above BitsStored are masked off (and the sign extended).
//! * **Orientation.** DICOM's patient space is LPS: the direction of i is the
//!   row cosine, of j the column cosine, of k the normalised step between
//!   slices (pointing from the first sorted slice to the last); the origin is
//!   the first slice's position.
//! * **Transfer syntaxes.** Implicit and explicit VR little endian, deflated
//!   explicit little endian, RLE lossless, JPEG baseline (8-bit) and JPEG
//!   lossless (process 14, any predictor). Others (JPEG 2000, JPEG-LS, 12-bit
//!   lossy JPEG, big endian, video) fail with an error naming the syntax.
//! * **Bounded work.** In a folder only files with the `DICM` marker at byte
//!   128 are parsed, and only up to their pixel data while scanning.

use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, Volume, VoxelData};
use rayon::prelude::*;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Sequences nest at most this deep (real files use 3 or 4).
const MAX_DEPTH: usize = 12;
/// Deflate cannot expand data by more than about 1032:1.
const DEFLATE_MAX_RATIO: u64 = 1032;
/// Header bytes read first while scanning a folder (more when the header is longer).
const FIRST_READ: usize = 64 * 1024;

const TAG_PIXEL_DATA: u32 = 0x7FE0_0010;
const TAG_ITEM: u32 = 0xFFFE_E000;
const TAG_ITEM_END: u32 = 0xFFFE_E00D;
const TAG_SEQ_END: u32 = 0xFFFE_E0DD;
const UNDEFINED: u32 = 0xFFFF_FFFF;

mod tag {
    pub const TRANSFER_SYNTAX: u32 = 0x0002_0010;
    pub const MODALITY: u32 = 0x0008_0060;
    pub const SERIES_DESCRIPTION: u32 = 0x0008_103E;
    pub const SLICE_THICKNESS: u32 = 0x0018_0050;
    pub const SPACING_BETWEEN_SLICES: u32 = 0x0018_0088;
    pub const IMAGER_PIXEL_SPACING: u32 = 0x0018_1164;
    pub const SERIES_UID: u32 = 0x0020_000E;
    pub const SERIES_NUMBER: u32 = 0x0020_0011;
    pub const POSITION: u32 = 0x0020_0032;
    pub const ORIENTATION: u32 = 0x0020_0037;
    pub const PLANE_POSITION_SEQ: u32 = 0x0020_9113;
    pub const PLANE_ORIENTATION_SEQ: u32 = 0x0020_9116;
    pub const SAMPLES_PER_PIXEL: u32 = 0x0028_0002;
    pub const PHOTOMETRIC: u32 = 0x0028_0004;
    pub const NUMBER_OF_FRAMES: u32 = 0x0028_0008;
    pub const ROWS: u32 = 0x0028_0010;
    pub const COLUMNS: u32 = 0x0028_0011;
    pub const PIXEL_SPACING: u32 = 0x0028_0030;
    pub const BITS_ALLOCATED: u32 = 0x0028_0100;
    pub const BITS_STORED: u32 = 0x0028_0101;
    pub const PIXEL_REPRESENTATION: u32 = 0x0028_0103;
    pub const RESCALE_INTERCEPT: u32 = 0x0028_1052;
    pub const RESCALE_SLOPE: u32 = 0x0028_1053;
    pub const PIXEL_MEASURES_SEQ: u32 = 0x0028_9110;
    pub const PIXEL_VALUE_TRANSFORM_SEQ: u32 = 0x0028_9145;
    pub const SHARED_GROUPS_SEQ: u32 = 0x5200_9229;
    pub const PER_FRAME_GROUPS_SEQ: u32 = 0x5200_9230;
    pub const FLOAT_PIXEL_DATA: u32 = 0x7FE0_0008;
    pub const DOUBLE_PIXEL_DATA: u32 = 0x7FE0_0009;
}

/// The sequences voxray looks inside, for implicit VR files (which do not
/// say which elements are sequences). Any other element of defined length
/// is kept as bytes (and undefined lengths are always sequences).
fn implicit_is_sequence(tag: u32) -> bool {
    matches!(
        tag,
        tag::PLANE_POSITION_SEQ
            | tag::PLANE_ORIENTATION_SEQ
            | tag::PIXEL_MEASURES_SEQ
            | tag::PIXEL_VALUE_TRANSFORM_SEQ
            | tag::SHARED_GROUPS_SEQ
            | tag::PER_FRAME_GROUPS_SEQ
    )
}

// ------------------------------------------------------------------ parsing

/// VRs whose explicit length is 4 bytes (after 2 reserved bytes).
fn long_vr(vr: &[u8]) -> bool {
    matches!(
        vr,
        b"OB"
            | b"OD"
            | b"OF"
            | b"OL"
            | b"OV"
            | b"OW"
            | b"SQ"
            | b"UC"
            | b"UN"
            | b"UR"
            | b"UT"
            | b"SV"
            | b"UV"
    )
}

/// An element's value: a byte range of the buffer, a sequence of items, or
/// encapsulated pixel data (the byte ranges of its items, offset table first).
#[derive(Clone, Debug)]
enum Value {
    Bytes(usize, usize),
    Seq(Vec<Vec<Element>>),
    Fragments(Vec<(usize, usize)>),
}

#[derive(Clone, Debug)]
struct Element {
    tag: u32,
    value: Value,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Syntax {
    Implicit,
    Explicit,
}

/// Why parsing stopped short.
enum ParseError {
    /// The buffer ended inside an element (more of the file may hold the rest).
    Truncated(String),
    Bad(String),
}

struct Parser<'a> {
    buf: &'a [u8],
    syntax: Syntax,
    /// Stop before the top-level pixel data (scanning a folder).
    stop_at_pixels: bool,
    /// Set when parsing stopped at the pixel data: its offset.
    pixel_offset: Option<usize>,
}

impl<'a> Parser<'a> {
    fn u16(&self, at: usize) -> Option<u16> {
        Some(u16::from_le_bytes(
            self.buf.get(at..at + 2)?.try_into().ok()?,
        ))
    }
    fn u32(&self, at: usize) -> Option<u32> {
        Some(u32::from_le_bytes(
            self.buf.get(at..at + 4)?.try_into().ok()?,
        ))
    }

    /// Elements from `pos` until `end` (or an item delimiter when `in_item`).
    /// Returns them with the position after them.
    fn elements(
        &mut self,
        mut pos: usize,
        end: usize,
        depth: usize,
        in_item: bool,
    ) -> std::result::Result<(Vec<Element>, usize), ParseError> {
        let trunc = |what: &str, at: usize| ParseError::Truncated(format!("{what} at byte {at}"));
        let mut out = Vec::new();
        while pos < end {
            if end - pos < 8 {
                return Err(trunc("the data ends inside an element header", pos));
            }
            let group = self.u16(pos).unwrap_or(0) as u32;
            let elem = self.u16(pos + 2).unwrap_or(0) as u32;
            let t = (group << 16) | elem;
            if t == TAG_ITEM_END {
                if in_item {
                    return Ok((out, pos + 8));
                }
                return Err(ParseError::Bad(format!(
                    "an item delimiter outside an item at byte {pos}"
                )));
            }
            if t == TAG_SEQ_END || t == TAG_ITEM {
                return Err(ParseError::Bad(format!(
                    "an unexpected sequence delimiter or item at byte {pos}"
                )));
            }
            if depth == 0 && t == TAG_PIXEL_DATA && self.stop_at_pixels {
                self.pixel_offset = Some(pos);
                return Ok((out, pos));
            }
            // The meta group is always explicit VR little endian.
            let explicit = self.syntax == Syntax::Explicit || group == 0x0002;
            let (vr, len, header) = if explicit {
                let vr = [self.buf[pos + 4], self.buf[pos + 5]];
                if !vr.iter().all(|c| c.is_ascii_uppercase()) {
                    return Err(ParseError::Bad(format!(
                        "element ({group:04X},{elem:04X}) at byte {pos} has no valid VR (the file is not explicit VR as its transfer syntax says, or is corrupt)"
                    )));
                }
                if long_vr(&vr) {
                    if end - pos < 12 {
                        return Err(trunc("the data ends inside an element header", pos));
                    }
                    (vr, self.u32(pos + 8).unwrap_or(0), 12)
                } else {
                    (vr, self.u16(pos + 6).unwrap_or(0) as u32, 8)
                }
            } else {
                let vr = if implicit_is_sequence(t) {
                    *b"SQ"
                } else {
                    *b"UN"
                };
                (vr, self.u32(pos + 4).unwrap_or(0), 8)
            };
            let start = pos + header;
            let value;
            if len == UNDEFINED {
                if depth >= MAX_DEPTH {
                    return Err(ParseError::Bad(format!(
                        "sequences nest deeper than {MAX_DEPTH} levels at byte {pos}"
                    )));
                }
                if t == TAG_PIXEL_DATA || t == tag::FLOAT_PIXEL_DATA {
                    let (frags, next) = self.fragments(start, end)?;
                    value = Value::Fragments(frags);
                    pos = next;
                } else if &vr == b"SQ" || &vr == b"UN" || !explicit {
                    let (items, next) = self.items(start, end, None, depth + 1)?;
                    value = Value::Seq(items);
                    pos = next;
                } else {
                    return Err(ParseError::Bad(format!(
                        "element ({group:04X},{elem:04X}) at byte {pos} has an undefined length, which only sequences may have"
                    )));
                }
            } else {
                let len = len as usize;
                if len > end - start {
                    // A length past the end of the data: the file is cut
                    // short, or the length is a lie. Nothing is allocated for it.
                    return Err(ParseError::Truncated(format!(
                        "element ({group:04X},{elem:04X}) at byte {pos} claims {len} bytes, only {} follow",
                        end - start
                    )));
                }
                if &vr == b"SQ" && depth < MAX_DEPTH {
                    let (items, _) =
                        self.items(start, start + len, Some(start + len), depth + 1)?;
                    value = Value::Seq(items);
                } else if &vr == b"SQ" {
                    return Err(ParseError::Bad(format!(
                        "sequences nest deeper than {MAX_DEPTH} levels at byte {pos}"
                    )));
                } else {
                    value = Value::Bytes(start, len);
                }
                pos = start + len;
            }
            out.push(Element { tag: t, value });
            if depth == 0
                && matches!(
                    t,
                    TAG_PIXEL_DATA | tag::FLOAT_PIXEL_DATA | tag::DOUBLE_PIXEL_DATA
                )
            {
                // Nothing after the pixels matters (padding, signatures).
                return Ok((out, pos));
            }
        }
        if in_item {
            return Err(trunc("an item without its end", pos));
        }
        Ok((out, pos))
    }

    /// The items of a sequence starting at `pos`: up to `defined_end`, or to
    /// the sequence delimiter.
    fn items(
        &mut self,
        mut pos: usize,
        end: usize,
        defined_end: Option<usize>,
        depth: usize,
    ) -> std::result::Result<(Vec<Vec<Element>>, usize), ParseError> {
        let mut items = Vec::new();
        loop {
            if defined_end == Some(pos) {
                return Ok((items, pos));
            }
            if end < pos + 8 {
                return Err(ParseError::Truncated(format!(
                    "a sequence without its end at byte {pos}"
                )));
            }
            let t =
                ((self.u16(pos).unwrap_or(0) as u32) << 16) | self.u16(pos + 2).unwrap_or(0) as u32;
            let len = self.u32(pos + 4).unwrap_or(0);
            match t {
                TAG_SEQ_END => return Ok((items, pos + 8)),
                TAG_ITEM if len == UNDEFINED => {
                    let (elements, next) = self.elements(pos + 8, end, depth, true)?;
                    items.push(elements);
                    pos = next;
                }
                TAG_ITEM => {
                    let start = pos + 8;
                    let len = len as usize;
                    if len > end - start {
                        return Err(ParseError::Truncated(format!(
                            "an item at byte {pos} claims {len} bytes, only {} follow",
                            end - start
                        )));
                    }
                    let (elements, _) = self.elements(start, start + len, depth, false)?;
                    items.push(elements);
                    pos = start + len;
                }
                _ => {
                    return Err(ParseError::Bad(format!(
                        "a sequence holds something other than items at byte {pos}"
                    )))
                }
            }
        }
    }

    /// Encapsulated pixel data: items of bytes up to the sequence delimiter.
    fn fragments(
        &self,
        mut pos: usize,
        end: usize,
    ) -> std::result::Result<(Vec<(usize, usize)>, usize), ParseError> {
        let mut out = Vec::new();
        loop {
            if end < pos + 8 {
                return Err(ParseError::Truncated(format!(
                    "encapsulated pixel data without its end at byte {pos}"
                )));
            }
            let t =
                ((self.u16(pos).unwrap_or(0) as u32) << 16) | self.u16(pos + 2).unwrap_or(0) as u32;
            let len = self.u32(pos + 4).unwrap_or(0) as usize;
            match t {
                TAG_SEQ_END => return Ok((out, pos + 8)),
                TAG_ITEM => {
                    let start = pos + 8;
                    if len > end - start {
                        return Err(ParseError::Truncated(format!(
                            "a pixel data fragment at byte {pos} claims {len} bytes, only {} follow",
                            end - start
                        )));
                    }
                    out.push((start, len));
                    pos = start + len;
                }
                _ => {
                    return Err(ParseError::Bad(format!(
                        "encapsulated pixel data holds something other than items at byte {pos}"
                    )))
                }
            }
        }
    }
}

fn find(elements: &[Element], t: u32) -> Option<&Element> {
    elements.iter().find(|e| e.tag == t)
}

fn bytes<'a>(buf: &'a [u8], elements: &[Element], t: u32) -> Option<&'a [u8]> {
    match find(elements, t)?.value {
        Value::Bytes(s, l) => buf.get(s..s + l),
        _ => None,
    }
}

fn text(buf: &[u8], elements: &[Element], t: u32) -> Option<String> {
    let b = bytes(buf, elements, t)?;
    let s = String::from_utf8_lossy(b);
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    Some(s.to_string())
}

fn us(buf: &[u8], elements: &[Element], t: u32) -> Option<u16> {
    let b = bytes(buf, elements, t)?;
    Some(u16::from_le_bytes(b.get(..2)?.try_into().ok()?))
}

/// A DS/IS multi-value: numbers separated by backslashes.
fn numbers(buf: &[u8], elements: &[Element], t: u32) -> Option<Vec<f64>> {
    let s = text(buf, elements, t)?;
    s.split('\\')
        .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect()
}

fn number(buf: &[u8], elements: &[Element], t: u32) -> Option<f64> {
    numbers(buf, elements, t)?.first().copied()
}

fn items(elements: &[Element], t: u32) -> &[Vec<Element>] {
    match find(elements, t).map(|e| &e.value) {
        Some(Value::Seq(items)) => items,
        _ => &[],
    }
}

/// The first item of sequence `seq` in `group`, if any.
fn first_item(group: &[Element], seq: u32) -> Option<&[Element]> {
    items(group, seq).first().map(|v| v.as_slice())
}

// ------------------------------------------------------------ one file

/// How the pixel data is stored.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Codec {
    Native,
    Rle,
    Jpeg,
}

fn transfer_syntax(uid: &str) -> std::result::Result<(Syntax, Codec, bool), String> {
    Ok(match uid {
        "1.2.840.10008.1.2" => (Syntax::Implicit, Codec::Native, false),
        "1.2.840.10008.1.2.1" => (Syntax::Explicit, Codec::Native, false),
        "1.2.840.10008.1.2.1.99" => (Syntax::Explicit, Codec::Native, true),
        "1.2.840.10008.1.2.5" => (Syntax::Explicit, Codec::Rle, false),
        "1.2.840.10008.1.2.4.50"
        | "1.2.840.10008.1.2.4.51"
        | "1.2.840.10008.1.2.4.57"
        | "1.2.840.10008.1.2.4.70" => (Syntax::Explicit, Codec::Jpeg, false),
        other => {
            let name = match other {
                "1.2.840.10008.1.2.2" => "explicit VR big endian",
                "1.2.840.10008.1.2.4.80" | "1.2.840.10008.1.2.4.81" => "JPEG-LS",
                "1.2.840.10008.1.2.4.90" | "1.2.840.10008.1.2.4.91" => "JPEG 2000",
                "1.2.840.10008.1.2.4.92" | "1.2.840.10008.1.2.4.93" => "JPEG 2000 multi-component",
                "1.2.840.10008.1.2.4.201"
                | "1.2.840.10008.1.2.4.202"
                | "1.2.840.10008.1.2.4.203" => "HTJ2K",
                "1.2.840.10008.1.2.4.110"
                | "1.2.840.10008.1.2.4.111"
                | "1.2.840.10008.1.2.4.112" => "JPEG XL",
                "1.2.840.10008.1.2.4.100"
                | "1.2.840.10008.1.2.4.101"
                | "1.2.840.10008.1.2.4.102"
                | "1.2.840.10008.1.2.4.103"
                | "1.2.840.10008.1.2.4.104"
                | "1.2.840.10008.1.2.4.105"
                | "1.2.840.10008.1.2.4.106"
                | "1.2.840.10008.1.2.4.107"
                | "1.2.840.10008.1.2.4.108" => "MPEG video",
                _ if other.starts_with("1.2.840.10008.1.2.4.") => "a JPEG variant",
                _ => "unknown",
            };
            return Err(format!(
                "transfer syntax {other} ({name}) is not supported (voxray reads implicit and explicit little endian, deflate, RLE lossless, JPEG baseline and JPEG lossless)"
            ));
        }
    })
}

/// One image frame's place in space and its value mapping.
#[derive(Clone, Debug)]
struct FrameGeom {
    position: Option<[f64; 3]>,
    orientation: Option<[f64; 6]>,
    pixel_spacing: Option<[f64; 2]>,
    thickness: Option<f64>,
    slope: f64,
    intercept: f64,
}

/// What a file's header says (everything but the pixels).
#[derive(Clone, Debug)]
struct Header {
    path: PathBuf,
    codec: Codec,
    ts_uid: String,
    series_uid: String,
    description: String,
    series_number: String,
    modality: String,
    rows: usize,
    cols: usize,
    bits_allocated: u16,
    bits_stored: u16,
    signed: bool,
    float: bool,
    frames: Vec<FrameGeom>,
    spacing_between: Option<f64>,
}

/// A parsed file: the (possibly inflated) bytes, the header and the pixel data.
struct Parsed {
    buf: Vec<u8>,
    header: Header,
    /// The pixel data element (None while scanning, when parsing stopped before it).
    pixels: Option<Value>,
    /// Which fragments hold each frame (encapsulated pixel data), found once.
    groups: std::cell::OnceCell<std::result::Result<Vec<std::ops::Range<usize>>, String>>,
}

/// Does this file start like DICOM (the `DICM` marker after the 128-byte preamble)?
pub fn looks_like_dicom(path: &Path) -> bool {
    let mut head = [0u8; 132];
    match std::fs::File::open(path) {
        Ok(mut f) => f.read_exact(&mut head).is_ok() && &head[128..132] == b"DICM",
        Err(_) => false,
    }
}

/// Parses a file's bytes; `stop_at_pixels` stops before the pixel data
/// (scanning). `total` is the file's full length (the buffer may be a prefix).
fn parse(
    path: &Path,
    buf: Vec<u8>,
    total: u64,
    stop_at_pixels: bool,
) -> std::result::Result<Parsed, ParseError> {
    if buf.len() < 132 || &buf[128..132] != b"DICM" {
        return Err(ParseError::Bad(
            "not a DICOM file (no DICM marker at byte 128)".into(),
        ));
    }
    // The meta group: explicit VR little endian, group 0002, first.
    let mut meta_end = 132;
    while meta_end + 8 <= buf.len() && buf[meta_end..meta_end + 2] == [0x02, 0x00] {
        let vr = &buf[meta_end + 4..meta_end + 6];
        let (len, head) = if long_vr(vr) {
            let Some(l) = buf.get(meta_end + 8..meta_end + 12) else {
                return Err(ParseError::Truncated(
                    "the file meta group is cut short".into(),
                ));
            };
            (u32::from_le_bytes(l.try_into().unwrap()) as usize, 12)
        } else {
            (
                u16::from_le_bytes([buf[meta_end + 6], buf[meta_end + 7]]) as usize,
                8,
            )
        };
        if len > buf.len().saturating_sub(meta_end + head) {
            return Err(ParseError::Truncated(format!(
                "a file meta element at byte {meta_end} claims {len} bytes, only {} follow",
                buf.len().saturating_sub(meta_end + head)
            )));
        }
        meta_end += head + len;
    }
    let meta = Parser {
        buf: &buf,
        syntax: Syntax::Explicit,
        stop_at_pixels: false,
        pixel_offset: None,
    }
    .elements(132, meta_end, 0, false)?
    .0;
    let ts_uid = text(&buf, &meta, tag::TRANSFER_SYNTAX).ok_or_else(|| {
        ParseError::Bad("the file meta group has no transfer syntax (0002,0010)".into())
    })?;
    let (syntax, codec, deflated) = transfer_syntax(&ts_uid).map_err(ParseError::Bad)?;
    let mut buf = buf;
    // The bytes the pixel data can come from: the file, or for a deflated
    // data set what its compressed bytes can inflate to.
    let mut avail = total;
    if deflated {
        if (buf.len() as u64) < total {
            return Err(ParseError::Truncated("deflated data set".into()));
        }
        let compressed = buf.split_off(meta_end);
        let max = (compressed.len() as u64).saturating_mul(DEFLATE_MAX_RATIO) + 1024;
        avail = meta_end as u64 + max;
        // Inflate the header first (growing until the pixel data starts), then
        // only as much as the header says the pixels need.
        let mut limit = (1u64 << 20).min(max);
        loop {
            let mut tmp = buf.clone();
            let exhausted = inflate(&compressed, limit, &mut tmp)?;
            let mut p = Parser {
                buf: &tmp,
                syntax,
                stop_at_pixels: true,
                pixel_offset: None,
            };
            match p.elements(meta_end, tmp.len(), 0, false) {
                Ok((el, _)) if p.pixel_offset.is_some() => {
                    let h = header_of(path, &tmp, &el, codec, ts_uid.clone(), avail)
                        .map_err(ParseError::Bad)?;
                    let need = (h.rows * h.cols * (h.bits_allocated as usize / 8)) as u64
                        * h.frames.len() as u64;
                    let bound = (p.pixel_offset.unwrap() as u64 + 16 + need + (1 << 20)).min(max);
                    if bound > limit && !exhausted {
                        tmp = buf.clone();
                        inflate(&compressed, bound, &mut tmp)?;
                    }
                    buf = tmp;
                    break;
                }
                Ok(_) => {
                    buf = tmp;
                    break;
                }
                Err(ParseError::Truncated(_)) if !exhausted && limit < max => {
                    limit = limit.saturating_mul(4).min(max);
                }
                Err(e) => return Err(e),
            }
        }
    }
    let mut p = Parser {
        buf: &buf,
        syntax,
        stop_at_pixels,
        pixel_offset: None,
    };
    let (elements, _) = p.elements(meta_end, buf.len(), 0, false)?;
    if stop_at_pixels && p.pixel_offset.is_none() && (buf.len() as u64) < total {
        return Err(ParseError::Truncated("the header continues".into()));
    }
    let has_pixels = p.pixel_offset.is_some()
        || elements.iter().any(|e| {
            matches!(
                e.tag,
                TAG_PIXEL_DATA | tag::FLOAT_PIXEL_DATA | tag::DOUBLE_PIXEL_DATA
            )
        });
    if !has_pixels {
        return Err(ParseError::Bad("holds no pixel data (not an image)".into()));
    }
    let header = header_of(path, &buf, &elements, codec, ts_uid, avail).map_err(ParseError::Bad)?;
    let pixels = elements
        .iter()
        .find(|e| {
            matches!(
                e.tag,
                TAG_PIXEL_DATA | tag::FLOAT_PIXEL_DATA | tag::DOUBLE_PIXEL_DATA
            )
        })
        .map(|e| e.value.clone());
    Ok(Parsed {
        buf,
        header,
        pixels,
        groups: Default::default(),
    })
}

/// Inflates `compressed` (raw deflate) onto `out`, at most `limit` bytes;
/// true when the stream ended before the limit.
fn inflate(
    compressed: &[u8],
    limit: u64,
    out: &mut Vec<u8>,
) -> std::result::Result<bool, ParseError> {
    let before = out.len();
    flate2::read::DeflateDecoder::new(compressed)
        .take(limit)
        .read_to_end(out)
        .map_err(|e| ParseError::Bad(format!("corrupt deflated data set: {e}")))?;
    Ok(((out.len() - before) as u64) < limit)
}

fn header_of(
    path: &Path,
    buf: &[u8],
    el: &[Element],
    codec: Codec,
    ts_uid: String,
    avail: u64,
) -> std::result::Result<Header, String> {
    let rows = us(buf, el, tag::ROWS).ok_or("has no Rows (0028,0010)")? as usize;
    let cols = us(buf, el, tag::COLUMNS).ok_or("has no Columns (0028,0011)")? as usize;
    if rows == 0 || cols == 0 {
        return Err(format!("has an empty image ({cols}×{rows})"));
    }
    let spp = us(buf, el, tag::SAMPLES_PER_PIXEL).unwrap_or(1);
    if spp != 1 {
        let photometric = text(buf, el, tag::PHOTOMETRIC).unwrap_or_default();
        return Err(format!(
            "holds a colour image ({spp} samples per pixel, {photometric}): voxray reads grey-scale volumes"
        ));
    }
    let float =
        find(el, tag::FLOAT_PIXEL_DATA).is_some() || find(el, tag::DOUBLE_PIXEL_DATA).is_some();
    let bits_allocated = if find(el, tag::DOUBLE_PIXEL_DATA).is_some() {
        64
    } else {
        us(buf, el, tag::BITS_ALLOCATED).ok_or("has no BitsAllocated (0028,0100)")?
    };
    if !(matches!(bits_allocated, 8 | 16 | 32) || float && bits_allocated == 64) {
        return Err(format!(
            "BitsAllocated {bits_allocated} is not supported (8, 16 or 32)"
        ));
    }
    let bits_stored = us(buf, el, tag::BITS_STORED).unwrap_or(bits_allocated);
    if bits_stored == 0 || bits_stored > bits_allocated {
        return Err(format!(
            "BitsStored {bits_stored} does not fit BitsAllocated {bits_allocated}"
        ));
    }
    let signed = us(buf, el, tag::PIXEL_REPRESENTATION).unwrap_or(0) == 1;
    let n_frames = match number(buf, el, tag::NUMBER_OF_FRAMES) {
        None => 1usize,
        Some(n) if n >= 1.0 && n <= (1u64 << 24) as f64 && n.fract() == 0.0 => n as usize,
        Some(n) => return Err(format!("NumberOfFrames {n} is not a frame count")),
    };
    // Every frame takes bytes of the file: all its pixels when native, at
    // least a fragment when compressed. More frames than that is a lie.
    let frame_min = match codec {
        Codec::Native => (rows * cols * bits_allocated as usize / 8) as u64,
        _ => 2,
    };
    if n_frames as u64 > avail / frame_min {
        return Err(format!(
            "NumberOfFrames {n_frames} of {cols}×{rows} pixels cannot fit in {avail} bytes (truncated, or the header lies)"
        ));
    }
    // The frame's geometry: the top-level attributes, overridden by the
    // shared functional groups, overridden by each frame's own.
    let base = FrameGeom {
        position: numbers(buf, el, tag::POSITION).and_then(|v| v.try_into().ok()),
        orientation: numbers(buf, el, tag::ORIENTATION).and_then(|v| v.try_into().ok()),
        pixel_spacing: numbers(buf, el, tag::PIXEL_SPACING)
            .or_else(|| numbers(buf, el, tag::IMAGER_PIXEL_SPACING))
            .and_then(|v| v.try_into().ok()),
        thickness: number(buf, el, tag::SLICE_THICKNESS),
        slope: number(buf, el, tag::RESCALE_SLOPE).unwrap_or(1.0),
        intercept: number(buf, el, tag::RESCALE_INTERCEPT).unwrap_or(0.0),
    };
    let apply = |g: &mut FrameGeom, group: &[Element]| {
        if let Some(it) = first_item(group, tag::PLANE_POSITION_SEQ) {
            if let Some(v) = numbers(buf, it, tag::POSITION).and_then(|v| v.try_into().ok()) {
                g.position = Some(v);
            }
        }
        if let Some(it) = first_item(group, tag::PLANE_ORIENTATION_SEQ) {
            if let Some(v) = numbers(buf, it, tag::ORIENTATION).and_then(|v| v.try_into().ok()) {
                g.orientation = Some(v);
            }
        }
        if let Some(it) = first_item(group, tag::PIXEL_MEASURES_SEQ) {
            if let Some(v) = numbers(buf, it, tag::PIXEL_SPACING).and_then(|v| v.try_into().ok()) {
                g.pixel_spacing = Some(v);
            }
            if let Some(t) = number(buf, it, tag::SLICE_THICKNESS) {
                g.thickness = Some(t);
            }
        }
        if let Some(it) = first_item(group, tag::PIXEL_VALUE_TRANSFORM_SEQ) {
            if let Some(s) = number(buf, it, tag::RESCALE_SLOPE) {
                g.slope = s;
            }
            if let Some(i) = number(buf, it, tag::RESCALE_INTERCEPT) {
                g.intercept = i;
            }
        }
    };
    let mut shared = base;
    if let Some(group) = first_item(el, tag::SHARED_GROUPS_SEQ) {
        apply(&mut shared, group);
    }
    let per_frame = items(el, tag::PER_FRAME_GROUPS_SEQ);
    if !per_frame.is_empty() && per_frame.len() != n_frames {
        return Err(format!(
            "NumberOfFrames is {n_frames} but the per-frame functional groups hold {} frames",
            per_frame.len()
        ));
    }
    let frames = if per_frame.is_empty() {
        vec![shared; n_frames]
    } else {
        per_frame
            .iter()
            .map(|group| {
                let mut g = shared.clone();
                apply(&mut g, group);
                g
            })
            .collect()
    };
    Ok(Header {
        path: path.to_path_buf(),
        codec,
        ts_uid,
        series_uid: text(buf, el, tag::SERIES_UID).unwrap_or_default(),
        description: text(buf, el, tag::SERIES_DESCRIPTION).unwrap_or_default(),
        series_number: text(buf, el, tag::SERIES_NUMBER).unwrap_or_default(),
        modality: text(buf, el, tag::MODALITY).unwrap_or_default(),
        rows,
        cols,
        bits_allocated,
        bits_stored,
        signed,
        float,
        frames,
        spacing_between: number(buf, el, tag::SPACING_BETWEEN_SLICES),
    })
}

/// Reads and parses a file; when `scan`, only up to its pixel data (reading
/// more of the file only when the header is longer than the first read).
fn parse_file(path: &Path, scan: bool) -> Result<Parsed> {
    let (file, len) = super::open_regular(path)?;
    let mut want = if scan { FIRST_READ as u64 } else { len };
    let mut buf = Vec::new();
    let mut reader = file;
    loop {
        let target = want.min(len);
        (&mut reader)
            .take(target - buf.len() as u64)
            .read_to_end(&mut buf)
            .map_err(|e| Error::io(path, e))?;
        if (buf.len() as u64) < target {
            return Err(Error::file(path, "the file shrank while it was read"));
        }
        let complete = buf.len() as u64 == len;
        let attempt = if complete {
            std::mem::take(&mut buf)
        } else {
            buf.clone()
        };
        match parse(path, attempt, len, scan) {
            Ok(p) => return Ok(p),
            Err(ParseError::Truncated(_)) if !complete => {
                want = want.saturating_mul(4);
            }
            Err(ParseError::Truncated(m)) => {
                return Err(Error::file(path, format!("is truncated or corrupt: {m}")))
            }
            Err(ParseError::Bad(m)) => return Err(Error::file(path, m)),
        }
    }
}

// ----------------------------------------------------------------- pixels

/// The frames of the pixel data, each as its stored little-endian bytes
/// (`rows × cols × bytes per sample`).
fn frame_bytes(path: &Path, p: &Parsed, frame: usize) -> Result<Vec<u8>> {
    let h = &p.header;
    let bps = h.bits_allocated as usize / 8;
    let frame_len = h.rows * h.cols * bps;
    let n = h.frames.len();
    match (&p.pixels, h.codec) {
        (Some(Value::Bytes(start, len)), Codec::Native) => {
            let need = frame_len
                .checked_mul(n)
                .ok_or_else(|| Error::file(path, "the pixel data size overflows"))?;
            if *len < need {
                return Err(Error::file(
                    path,
                    format!(
                        "pixel data is truncated: {n} frame(s) of {}×{} {}-bit pixels need {need} bytes, it holds {len}",
                        h.cols, h.rows, h.bits_allocated
                    ),
                ));
            }
            let s = start + frame * frame_len;
            Ok(p.buf[s..s + frame_len].to_vec())
        }
        (Some(Value::Fragments(frags)), Codec::Rle | Codec::Jpeg) => {
            let groups = p
                .groups
                .get_or_init(|| frame_groups(&p.buf, frags, n, h.codec))
                .as_ref()
                .map_err(|m| Error::file(path, m.clone()))?;
            let data: Vec<u8> = frags[1..][groups[frame].clone()]
                .iter()
                .flat_map(|&(s, l)| p.buf[s..s + l].iter().copied())
                .collect();
            match h.codec {
                Codec::Rle => decode_rle(path, &data, h.rows, h.cols, bps),
                _ => decode_jpeg(path, &data, h, frame_len),
            }
        }
        (Some(Value::Fragments(_)), Codec::Native) => Err(Error::file(
            path,
            "pixel data is encapsulated but the transfer syntax is native",
        )),
        (Some(Value::Bytes(..)), _) => Err(Error::file(
            path,
            format!(
                "pixel data is not encapsulated but transfer syntax {} is compressed",
                h.ts_uid
            ),
        )),
        _ => Err(Error::file(path, "holds no pixel data")),
    }
}

/// Which fragments hold each of the `n` frames (index ranges into the
/// fragments after the offset table): one fragment per frame, all fragments
/// for a single frame, grouped by the basic offset table, or (JPEG without
/// one) by the start-of-image markers. Computed once per file.
fn frame_groups(
    buf: &[u8],
    frags: &[(usize, usize)],
    n: usize,
    codec: Codec,
) -> std::result::Result<Vec<std::ops::Range<usize>>, String> {
    let Some(((bot_s, bot_l), data)) = frags.split_first() else {
        return Err("encapsulated pixel data has no items".into());
    };
    if data.is_empty() {
        return Err("encapsulated pixel data has no fragments".into());
    }
    if n == 1 {
        return Ok(std::iter::once(0..data.len()).collect());
    }
    if data.len() == n {
        return Ok((0..n).map(|i| i..i + 1).collect());
    }
    // The basic offset table: where each frame's first fragment's item
    // header lies, counted from the first fragment's.
    if *bot_l == 4 * n {
        let base = data[0].0 - 8;
        let starts: Vec<usize> = buf[*bot_s..bot_s + bot_l]
            .chunks_exact(4)
            .map(|c| {
                let at = base.saturating_add(u32::from_le_bytes(c.try_into().unwrap()) as usize);
                // The first fragment whose header is at or after `at`.
                data.partition_point(|&(s, _)| s - 8 < at)
            })
            .collect();
        let mut groups = Vec::with_capacity(n);
        for f in 0..n {
            let end = starts.get(f + 1).copied().unwrap_or(data.len());
            if starts[f] >= end || starts[f] >= data.len() {
                return Err(format!(
                    "the basic offset table points frame {} at no fragment",
                    f + 1
                ));
            }
            groups.push(starts[f]..end);
        }
        return Ok(groups);
    }
    if codec == Codec::Jpeg {
        let starts: Vec<usize> = (0..data.len())
            .filter(|&i| buf[data[i].0..].starts_with(&[0xFF, 0xD8]))
            .collect();
        if starts.len() == n && starts[0] == 0 {
            return Ok((0..n)
                .map(|f| starts[f]..starts.get(f + 1).copied().unwrap_or(data.len()))
                .collect());
        }
    }
    Err(format!(
        "cannot tell which of {} pixel data fragments belong to each of {n} frames",
        data.len()
    ))
}

/// DICOM RLE lossless (PS3.5 annex G): a 64-byte header of segment offsets,
/// one segment per byte plane, most significant byte first.
fn decode_rle(path: &Path, data: &[u8], rows: usize, cols: usize, bps: usize) -> Result<Vec<u8>> {
    let err = |m: String| Error::file(path, format!("RLE data: {m}"));
    if data.len() < 64 {
        return Err(err("shorter than its 64-byte header".into()));
    }
    let word = |i: usize| u32::from_le_bytes(data[4 * i..4 * i + 4].try_into().unwrap()) as usize;
    let segments = word(0);
    if segments != bps {
        return Err(err(format!(
            "{segments} segments for {bps}-byte grey-scale samples"
        )));
    }
    let pixels = rows * cols;
    // A run of 128 equal bytes takes 2 bytes: no segment expands more.
    if pixels as u64 > (data.len() as u64) * 64 + 64 {
        return Err(err(format!(
            "{} bytes cannot hold {cols}×{rows} pixels (corrupt, or the header lies)",
            data.len()
        )));
    }
    let mut out = vec![0u8; pixels * bps];
    for seg in 0..segments {
        let start = word(1 + seg);
        let end = if seg + 1 < segments {
            word(2 + seg)
        } else {
            data.len()
        };
        if start < 64 || start > end || end > data.len() {
            return Err(err(format!("segment {seg} lies outside the data")));
        }
        let src = &data[start..end];
        // Segment `seg` holds byte `bps - 1 - seg` of each little-endian sample.
        let byte = bps - 1 - seg;
        let mut i = 0usize;
        let mut o = 0usize;
        while o < pixels && i < src.len() {
            let c = src[i] as i8;
            i += 1;
            if c >= 0 {
                let n = c as usize + 1;
                if i + n > src.len() {
                    return Err(err(format!("segment {seg} is truncated")));
                }
                for &b in &src[i..i + n] {
                    if o < pixels {
                        out[o * bps + byte] = b;
                        o += 1;
                    }
                }
                i += n;
            } else if c != -128 {
                let n = (1 - c as isize) as usize;
                let Some(&b) = src.get(i) else {
                    return Err(err(format!("segment {seg} is truncated")));
                };
                i += 1;
                for _ in 0..n {
                    if o < pixels {
                        out[o * bps + byte] = b;
                        o += 1;
                    }
                }
            }
        }
        if o < pixels {
            return Err(err(format!(
                "segment {seg} holds {o} of {pixels} samples (truncated)"
            )));
        }
    }
    Ok(out)
}

fn decode_jpeg(path: &Path, data: &[u8], h: &Header, frame_len: usize) -> Result<Vec<u8>> {
    let err = |m: String| {
        Error::file(
            path,
            format!("JPEG data (transfer syntax {}): {m}", h.ts_uid),
        )
    };
    // Every 8×8 block of a JPEG takes at least two bits (and a lossless pixel
    // one): a frame claiming more pixels than that is corrupt.
    if (h.rows * h.cols) as u64 > (data.len() as u64) * 256 + 4096 {
        return Err(err(format!(
            "{} bytes cannot hold {}×{} pixels (corrupt, or the header lies)",
            data.len(),
            h.cols,
            h.rows
        )));
    }
    // jpeg-decoder can panic on some corrupt streams; a panic there is a corrupt file.
    let decoded = std::panic::catch_unwind(|| {
        let mut d = jpeg_decoder::Decoder::new(std::io::Cursor::new(data));
        d.set_max_decoding_buffer_size(frame_len.max(h.rows * h.cols * 2) + 1024);
        // The stream's own size must be the header's before any pixel is decoded.
        d.read_info().map_err(|e| e.to_string())?;
        let info = d.info().ok_or("no frame header")?;
        if info.width as usize != h.cols || info.height as usize != h.rows {
            return Err(format!(
                "the image is {}×{}, the header says {}×{}",
                info.width, info.height, h.cols, h.rows
            ));
        }
        let pixels = d.decode().map_err(|e| e.to_string())?;
        let info = d.info().ok_or("no frame header")?;
        Ok::<_, String>((pixels, info))
    })
    .map_err(|_| err("the decoder failed on corrupt data".into()))?
    .map_err(err)?;
    let (pixels, info) = decoded;
    if info.width as usize != h.cols || info.height as usize != h.rows {
        return Err(err(format!(
            "the image is {}×{}, the header says {}×{}",
            info.width, info.height, h.cols, h.rows
        )));
    }
    let bps = h.bits_allocated as usize / 8;
    match (info.pixel_format, bps) {
        (jpeg_decoder::PixelFormat::L8, 1) => Ok(pixels),
        (jpeg_decoder::PixelFormat::L8, 2) => Ok(pixels.iter().flat_map(|&b| [b, 0]).collect()),
        (jpeg_decoder::PixelFormat::L16, 2) => Ok(pixels
            .chunks_exact(2)
            .flat_map(|c| u16::from_ne_bytes([c[0], c[1]]).to_le_bytes())
            .collect()),
        (f, _) => Err(err(format!(
            "decodes to {f:?} pixels, the header says {}-bit grey-scale",
            h.bits_allocated
        ))),
    }
}

/// Calls `f` with each stored value of a frame (its little-endian bytes),
/// masked to BitsStored and sign-extended when signed, before any rescale.
fn each_value(h: &Header, bytes: &[u8], mut f: impl FnMut(f64)) {
    let bits = h.bits_stored as u32;
    let raw = |v: u64, total: u32| -> f64 {
        let v = if bits < total {
            v & ((1u64 << bits) - 1)
        } else {
            v
        };
        if h.signed {
            let shift = 64 - bits;
            (((v << shift) as i64) >> shift) as f64
        } else {
            v as f64
        }
    };
    match (h.bits_allocated, h.float) {
        (32, true) => bytes
            .chunks_exact(4)
            .for_each(|c| f(f32::from_le_bytes(c.try_into().unwrap()) as f64)),
        (64, true) => bytes
            .chunks_exact(8)
            .for_each(|c| f(f64::from_le_bytes(c.try_into().unwrap()))),
        (8, _) => bytes.iter().for_each(|&b| f(raw(b as u64, 8))),
        (16, _) => bytes
            .chunks_exact(2)
            .for_each(|c| f(raw(u16::from_le_bytes([c[0], c[1]]) as u64, 16))),
        _ => bytes
            .chunks_exact(4)
            .for_each(|c| f(raw(u32::from_le_bytes(c.try_into().unwrap()) as u64, 32))),
    }
}

/// A decoded frame: its stored bytes, the header that says how to read
/// them, and its rescale.
struct Plane {
    bytes: Vec<u8>,
    header: std::sync::Arc<Header>,
    slope: f64,
    intercept: f64,
}

/// The voxels of the planes, in order: the stored type when no plane
/// rescales; else i16 when every rescaled value is an integer that fits,
/// else f32. Returns whether a rescale was applied.
fn voxels(planes: &[Plane]) -> (VoxelData, bool) {
    let h0 = &planes[0].header;
    let count: usize = planes
        .iter()
        .map(|p| p.bytes.len() / (h0.bits_allocated as usize / 8))
        .sum();
    let rescaled = planes.iter().any(|p| p.slope != 1.0 || p.intercept != 0.0);
    macro_rules! fill {
        ($variant:ident, $t:ty, $map:expr) => {{
            let mut out: Vec<$t> = Vec::with_capacity(count);
            crate::mem::advise_huge(&mut out);
            for p in planes {
                let (s, i) = (p.slope, p.intercept);
                each_value(&p.header, &p.bytes, |x| out.push(($map)(x, s, i)));
            }
            VoxelData::$variant(out.into())
        }};
    }
    let data = if h0.float {
        if h0.bits_allocated == 64 {
            fill!(F64, f64, |x: f64, s: f64, i: f64| x * s + i)
        } else {
            fill!(F32, f32, |x: f64, s: f64, i: f64| (x * s + i) as f32)
        }
    } else if !rescaled {
        match (h0.bits_allocated, h0.signed) {
            (8, false) => fill!(U8, u8, |x: f64, _, _| x as u8),
            (8, true) => fill!(I8, i8, |x: f64, _, _| x as i8),
            (16, false) => fill!(U16, u16, |x: f64, _, _| x as u16),
            (16, true) => fill!(I16, i16, |x: f64, _, _| x as i16),
            (_, false) => fill!(U32, u32, |x: f64, _, _| x as u32),
            (_, true) => fill!(I32, i32, |x: f64, _, _| x as i32),
        }
    } else {
        let mut fits = true;
        for p in planes {
            let (s, i) = (p.slope, p.intercept);
            each_value(&p.header, &p.bytes, |x| {
                let y = x * s + i;
                fits &= y.fract() == 0.0 && (i16::MIN as f64..=i16::MAX as f64).contains(&y);
            });
            if !fits {
                break;
            }
        }
        if fits {
            fill!(I16, i16, |x: f64, s: f64, i: f64| (x * s + i) as i16)
        } else {
            fill!(F32, f32, |x: f64, s: f64, i: f64| (x * s + i) as f32)
        }
    };
    (data, rescaled)
}

// ----------------------------------------------------------------- series

/// One slice of a series: a file and one of its frames.
#[derive(Clone)]
struct Slice {
    header: std::sync::Arc<Header>,
    frame: usize,
}

impl Slice {
    fn geom(&self) -> &FrameGeom {
        &self.header.frames[self.frame]
    }
    fn describe(&self) -> String {
        if self.header.frames.len() > 1 {
            format!("{} frame {}", self.header.path.display(), self.frame + 1)
        } else {
            self.header.path.display().to_string()
        }
    }
}

struct Series {
    uid: String,
    slices: Vec<Slice>,
}

/// Reads a DICOM series: `path` is a folder, or a file whose folder holds
/// its series. See the module documentation for the rules.
pub fn read(path: &Path, options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let (folder, chosen_file) = if meta.is_dir() {
        (path.to_path_buf(), None)
    } else {
        let parent = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        (parent.to_path_buf(), Some(path.to_path_buf()))
    };
    let name = super::volume_name(path);
    let mut skipped: Vec<String> = Vec::new();
    let mut headers: Vec<Header> = Vec::new();
    match &chosen_file {
        Some(file) => {
            // The named file must parse: its errors are the user's errors.
            let first = parse_file(file, true)?.header;
            for f in dicom_files(&folder)? {
                if same_file(&f, file) {
                    continue;
                }
                match parse_file(&f, true) {
                    Ok(p) if p.header.series_uid == first.series_uid => headers.push(p.header),
                    Ok(_) => {}
                    Err(e) => skipped.push(e.to_string()),
                }
            }
            headers.insert(0, first);
        }
        None => {
            let files = dicom_files(&folder)?;
            if files.is_empty() {
                return Err(Error::file(
                    path,
                    "holds no DICOM files (none has the DICM marker at byte 128)",
                ));
            }
            for f in files {
                match parse_file(&f, true) {
                    Ok(p) => headers.push(p.header),
                    Err(e) => skipped.push(e.to_string()),
                }
            }
            if headers.is_empty() {
                return Err(Error::file(
                    path,
                    format!(
                        "holds no readable DICOM image: {}",
                        skipped.first().cloned().unwrap_or_default()
                    ),
                ));
            }
        }
    }
    let series = group(headers);
    read_series(path, &name, series, options, &skipped, progress)
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

/// The files of `folder` that start like DICOM, in name order.
fn dicom_files(folder: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(folder).map_err(|e| Error::io(folder, e))? {
        let entry = entry.map_err(|e| Error::io(folder, e))?;
        let Ok(ft) = entry.file_type() else { continue };
        let p = entry.path();
        let is_file = ft.is_file() || (ft.is_symlink() && p.is_file());
        if is_file && looks_like_dicom(&p) {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Is this folder a DICOM series (does one of its first files start like DICOM)?
pub fn folder_has_dicom(folder: &Path) -> bool {
    let Ok(rd) = std::fs::read_dir(folder) else {
        return false;
    };
    rd.filter_map(|e| e.ok())
        .filter(|e| e.file_type().map(|t| t.is_file()).unwrap_or(false))
        .take(64)
        .any(|e| looks_like_dicom(&e.path()))
}

fn group(headers: Vec<Header>) -> Vec<Series> {
    let mut series: Vec<Series> = Vec::new();
    let mut index: std::collections::HashMap<String, usize> = Default::default();
    for h in headers {
        let h = std::sync::Arc::new(h);
        let slices = (0..h.frames.len()).map(|frame| Slice {
            header: h.clone(),
            frame,
        });
        match index.get(&h.series_uid) {
            Some(&i) => series[i].slices.extend(slices),
            None => {
                index.insert(h.series_uid.clone(), series.len());
                series.push(Series {
                    uid: h.series_uid.clone(),
                    slices: slices.collect(),
                });
            }
        }
    }
    series
}

fn describe_series(s: &Series) -> String {
    let h = &s.slices[0].header;
    let mut parts = vec![format!("{} slices", s.slices.len())];
    if !h.modality.is_empty() {
        parts.push(h.modality.clone());
    }
    if !h.series_number.is_empty() {
        parts.push(format!("#{}", h.series_number));
    }
    if !h.description.is_empty() {
        parts.push(format!("'{}'", h.description));
    }
    parts.join(", ")
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = norm(a);
    (n.is_finite() && n > 1e-9).then(|| [a[0] / n, a[1] / n, a[2] / n])
}

fn read_series(
    path: &Path,
    name: &str,
    mut series: Vec<Series>,
    options: &ReadOptions,
    skipped: &[String],
    progress: Progress,
) -> Result<Volume> {
    // The most slices first (ties: by UID, so the choice is stable).
    series.sort_by(|a, b| b.slices.len().cmp(&a.slices.len()).then(a.uid.cmp(&b.uid)));
    let index = match &options.series {
        Some(uid) => series.iter().position(|s| &s.uid == uid).ok_or_else(|| {
            let list: Vec<String> = series
                .iter()
                .map(|s| format!("{} ({})", s.uid, describe_series(s)))
                .collect();
            Error::file(
                path,
                format!("holds no series {uid}; it holds: {}", list.join("; ")),
            )
        })?,
        None => 0,
    };
    let mut notes: Vec<(String, String)> = Vec::new();
    if series.len() > 1 {
        let why = if options.series.is_some() {
            "chosen with --series"
        } else {
            "the one with the most slices; choose another with --series UID"
        };
        notes.push((
            "series".into(),
            format!(
                "{} series in the folder; opened {} ({why})",
                series.len(),
                series[index].uid
            ),
        ));
        for (i, s) in series.iter().enumerate() {
            let mark = if i == index { " (opened)" } else { "" };
            notes.push((
                format!("series {}", i + 1),
                format!("{}: {}{mark}", s.uid, describe_series(s)),
            ));
        }
    }
    if !skipped.is_empty() {
        notes.push((
            "skipped files".into(),
            format!("{}; first: {}", skipped.len(), skipped[0]),
        ));
    }
    let s = series.swap_remove(index);
    let mut volume = assemble(path, name, s.slices, progress)?;
    volume.notes.extend(notes);
    Ok(volume)
}

/// Sorts, checks and reads the slices of one series into a volume.
fn assemble(path: &Path, name: &str, mut slices: Vec<Slice>, progress: Progress) -> Result<Volume> {
    let first = slices[0].clone();
    let h0 = &first.header;
    for s in &slices {
        let h = &s.header;
        if (h.bits_allocated, h.signed, h.float) != (h0.bits_allocated, h0.signed, h0.float) {
            return Err(Error::file(
                &h.path,
                format!(
                    "its pixels are {}-bit {}, the series' first ({}) has {}-bit {}",
                    h.bits_allocated,
                    if h.signed { "signed" } else { "unsigned" },
                    h0.path.display(),
                    h0.bits_allocated,
                    if h0.signed { "signed" } else { "unsigned" }
                ),
            ));
        }
        if (h.rows, h.cols) != (h0.rows, h0.cols) {
            return Err(Error::file(
                &h.path,
                format!(
                    "its image is {}×{}, the series' first ({}) is {}×{}",
                    h.cols,
                    h.rows,
                    h0.path.display(),
                    h0.cols,
                    h0.rows
                ),
            ));
        }
    }
    // Orientation: all slices must share it.
    let orient = first.geom().orientation;
    let (row, col) = match orient {
        Some(o) => {
            let r = unit([o[0], o[1], o[2]]);
            let c = unit([o[3], o[4], o[5]]);
            match (r, c) {
                (Some(r), Some(c)) => (r, c),
                _ => {
                    return Err(Error::file(
                        &h0.path,
                        format!("ImageOrientationPatient {o:?} has a zero direction"),
                    ))
                }
            }
        }
        None => ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    };
    let normal = unit(cross(row, col)).ok_or_else(|| {
        Error::file(
            &h0.path,
            "ImageOrientationPatient has parallel row and column directions",
        )
    })?;
    for s in &slices {
        let same = match (s.geom().orientation, orient) {
            (Some(a), Some(b)) => a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() < 1e-4),
            (None, None) => true,
            _ => false,
        };
        if !same {
            return Err(Error::file(
                &s.header.path,
                format!(
                    "{}: its orientation differs from the series' first slice ({}): the series mixes planes (a localizer?)",
                    s.describe(),
                    first.describe()
                ),
            ));
        }
    }
    let positioned = slices.iter().all(|s| s.geom().position.is_some());
    let n = slices.len();
    let mut k_dir = normal;
    let mut notes = Vec::new();
    let sz;
    if positioned && n > 1 {
        let proj = |s: &Slice| dot(s.geom().position.unwrap(), normal);
        slices.sort_by(|a, b| proj(a).total_cmp(&proj(b)));
        let pos: Vec<[f64; 3]> = slices.iter().map(|s| s.geom().position.unwrap()).collect();
        for w in 0..n - 1 {
            if (proj(&slices[w + 1]) - proj(&slices[w])).abs() < 1e-6 {
                return Err(Error::file(
                    path,
                    format!(
                        "two slices lie at the same position {:?}: {} and {} (the series holds several volumes, such as echoes or time points)",
                        pos[w],
                        slices[w].describe(),
                        slices[w + 1].describe()
                    ),
                ));
            }
        }
        // The typical step: the median gap; every gap must match it.
        let gaps: Vec<[f64; 3]> = (0..n - 1).map(|w| sub(pos[w + 1], pos[w])).collect();
        let mut by_len: Vec<[f64; 3]> = gaps.clone();
        by_len.sort_by(|a, b| norm(*a).total_cmp(&norm(*b)));
        let typical = by_len[(n - 1) / 2];
        let tol = (0.01 * norm(typical)).max(1e-3);
        for (w, d) in gaps.iter().enumerate() {
            if norm(sub(*d, typical)) > tol {
                return Err(Error::file(
                    path,
                    format!(
                        "uneven slice spacing: the gap between {} and {} is {:.4} mm, the others {:.4} mm (a missing slice? voxray needs evenly spaced slices)",
                        slices[w].describe(),
                        slices[w + 1].describe(),
                        norm(*d),
                        norm(typical)
                    ),
                ));
            }
        }
        let total = sub(pos[n - 1], pos[0]);
        let mean = total.map(|c| c / (n - 1) as f64);
        let step = norm(mean);
        k_dir = unit(mean).unwrap_or(normal);
        sz = step;
    } else {
        if n > 1 {
            notes.push((
                "slice order".to_string(),
                "the files give no ImagePositionPatient: slices kept in file and frame order"
                    .to_string(),
            ));
        }
        sz = h0
            .spacing_between
            .or(first.geom().thickness)
            .filter(|v| *v > 0.0)
            .unwrap_or(1.0);
    }
    let ps = first.geom().pixel_spacing.unwrap_or([1.0, 1.0]);
    let spacing = [ps[1], ps[0], sz];
    if let Some(p) = crate::volume::spacing_problem(spacing) {
        return Err(Error::file(path, p));
    }
    let (count, _) = super::checked_sizes(path, [h0.cols as u64, h0.rows as u64, n as u64], 8)?;

    // Decode, one file at a time per thread (each file once).
    let plane = h0.rows * h0.cols;
    let done = AtomicU64::new(0);
    let total = n as u64;
    progress(0, total);
    // Each file once, with its (frame, slice) pairs.
    type FileFrames = (std::sync::Arc<Header>, Vec<(usize, usize)>);
    let mut by_file: Vec<FileFrames> = Vec::new();
    let mut file_index: std::collections::HashMap<*const Header, usize> = Default::default();
    for (z, s) in slices.iter().enumerate() {
        let key = std::sync::Arc::as_ptr(&s.header);
        match file_index.get(&key) {
            Some(&i) => by_file[i].1.push((s.frame, z)),
            None => {
                file_index.insert(key, by_file.len());
                by_file.push((s.header.clone(), vec![(s.frame, z)]));
            }
        }
    }
    let decoded: Vec<Result<Vec<(usize, Plane)>>> = by_file
        .par_iter()
        .map(|(h, frames)| {
            let p = parse_file(&h.path, false)?;
            let hh = std::sync::Arc::new(p.header.clone());
            if (hh.rows, hh.cols, hh.frames.len(), hh.bits_allocated)
                != (h.rows, h.cols, h.frames.len(), h.bits_allocated)
            {
                return Err(Error::file(&h.path, "the file changed while it was read"));
            }
            let mut out = Vec::new();
            for &(frame, z) in frames {
                let bytes = frame_bytes(&h.path, &p, frame)?;
                if bytes.len() != plane * (hh.bits_allocated as usize / 8) {
                    return Err(Error::file(
                        &h.path,
                        "a frame decodes to the wrong number of pixels",
                    ));
                }
                let g = &hh.frames[frame];
                out.push((
                    z,
                    Plane {
                        bytes,
                        header: hh.clone(),
                        slope: g.slope,
                        intercept: g.intercept,
                    },
                ));
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(d, total);
            }
            Ok(out)
        })
        .collect();
    let mut planes: Vec<Option<Plane>> = (0..n).map(|_| None).collect();
    for r in decoded {
        for (z, p) in r? {
            planes[z] = Some(p);
        }
    }
    let planes: Vec<Plane> = planes
        .into_iter()
        .map(|p| p.expect("every slice decoded"))
        .collect();
    let (data, rescaled) = voxels(&planes);
    drop(planes);
    debug_assert_eq!(data.len(), count);
    let mut volume = Volume::new(name, [h0.cols, h0.rows, n], spacing, data)
        .map_err(|e| Error::file(path, e.to_string()))?;
    if orient.is_some() || positioned {
        let origin = slices[0].geom().position.unwrap_or([0.0; 3]);
        volume = volume
            .with_orientation(Orientation {
                origin,
                directions: [row, col, k_dir],
            })
            .map_err(|e| Error::file(path, e.to_string()))?;
    }
    volume.notes.extend(notes);
    let h = &slices[0].header;
    if !h.modality.is_empty() {
        volume.notes.push(("modality".into(), h.modality.clone()));
    }
    if !h.description.is_empty() {
        volume
            .notes
            .push(("series description".into(), h.description.clone()));
    }
    volume
        .notes
        .push(("series UID".into(), h.series_uid.clone()));
    volume
        .notes
        .push(("transfer syntax".into(), h.ts_uid.clone()));
    if rescaled {
        volume.notes.push((
            "rescale".into(),
            format!(
                "slope {} intercept {} applied",
                first.geom().slope,
                first.geom().intercept
            ),
        ));
    }
    Ok(volume)
}

/// Reads one DICOM file held in memory (single- or multi-frame) as a volume
/// on its own: the entry point the fuzzer drives. `path` names it in errors.
pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Volume> {
    let len = bytes.len() as u64;
    let p = match parse(path, bytes, len, false) {
        Ok(p) => p,
        Err(ParseError::Truncated(m)) => {
            return Err(Error::file(path, format!("is truncated or corrupt: {m}")))
        }
        Err(ParseError::Bad(m)) => return Err(Error::file(path, m)),
    };
    let h = std::sync::Arc::new(p.header.clone());
    let slices: Vec<Slice> = (0..h.frames.len())
        .map(|frame| Slice {
            header: h.clone(),
            frame,
        })
        .collect();
    // Decode from memory: the same steps as `assemble` without re-reading.
    super::checked_sizes(path, [h.cols as u64, h.rows as u64, slices.len() as u64], 8)?;
    let plane = h.rows * h.cols * (h.bits_allocated as usize / 8);
    let mut planes = Vec::new();
    for s in &slices {
        let bytes = frame_bytes(path, &p, s.frame)?;
        if bytes.len() != plane {
            return Err(Error::file(
                path,
                "a frame decodes to the wrong number of pixels",
            ));
        }
        let g = s.geom();
        planes.push(Plane {
            bytes,
            header: h.clone(),
            slope: g.slope,
            intercept: g.intercept,
        });
    }
    let (data, _) = voxels(&planes);
    Volume::new(
        super::volume_name(path),
        [h.cols, h.rows, slices.len()],
        [1.0; 3],
        data,
    )
    .map_err(|e| Error::file(path, e.to_string()))
}
