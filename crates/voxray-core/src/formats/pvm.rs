//! PVM (Stefan Roettger's volume format, the V^3 renderer's): `PVM`, `PVM2`
//! and `PVM3` files, raw or wrapped in the DDS differential bit-stream
//! compression (`DDS v3d`, `DDS v3e`). Written from the format's
//! description:
//!
//! * A PVM file is text lines, then the voxels: the magic line, `W H D`, for
//!   PVM2/3 the voxel's relative size `sx sy sz`, then the bytes per voxel
//!   (1: 8-bit; 2: 16-bit, most significant byte first). PVM3 adds four
//!   NUL-terminated strings after the voxels: description, courtesy,
//!   parameters, comment.
//! * A DDS file is its 8-byte magic and a bit stream read most significant bit
//!   first: 2 bits `skip − 1`, 16 bits `strip − 1`, then runs: 7 bits count
//!   (0 ends the stream), 3 bits code (the width of each delta: 0 for code 0,
//!   else code + 1), and `count` deltas of that width, each biased by half its
//!   range. A byte is the previous byte plus its delta, and beyond the first
//!   `strip` bytes also plus the difference of the two bytes one strip back
//!   (a planar prediction), all modulo 256. The decoded bytes are a PVM file
//!   whose bytes were grouped by their position modulo `skip` (for `v3e`
//!   within blocks of `skip · 2^24` bytes), which is undone last.

use super::common;
use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{ScalarType, Volume, VoxelData};
use std::io::Read;
use std::path::Path;

const DDS_V3D: &[u8] = b"DDS v3d\n";
const DDS_V3E: &[u8] = b"DDS v3e\n";
/// v3e's interleaving block (in values of one residue class).
const V3E_BLOCK: usize = 1 << 24;
/// Every run of up to 127 bytes costs at least 10 bits.
pub const DDS_MAX_RATIO: u64 = 127 * 8 / 10 + 1;
/// The header lines are short; a PVM whose header is longer is not one.
const MAX_HEADER: usize = 4096;

/// True when `first` (a file's first bytes) starts with a PVM or DDS
/// (compressed PVM) magic line.
pub fn is_pvm(first: &[u8]) -> bool {
    first.starts_with(DDS_V3D)
        || first.starts_with(DDS_V3E)
        || first.starts_with(b"PVM\n")
        || first.starts_with(b"PVM2\n")
        || first.starts_with(b"PVM3\n")
}

/// A bit reader, most significant bit first; past the end it reads zeros
/// (so a cut stream ends as if with a zero count).
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    acc: u64,
    have: u32,
}

impl Bits<'_> {
    fn read(&mut self, n: u32) -> u32 {
        if n == 0 {
            return 0;
        }
        while self.have < n {
            let byte = self.data.get(self.pos).copied().unwrap_or(0);
            self.pos += 1;
            self.acc = (self.acc << 8) | byte as u64;
            self.have += 8;
        }
        self.have -= n;
        ((self.acc >> self.have) & ((1u64 << n) - 1)) as u32
    }
    fn exhausted(&self) -> bool {
        self.pos > self.data.len() + 8
    }
}

/// Decodes a DDS bit stream (the bytes after the magic) into the bytes it
/// stands for; `block` is 0 for `v3d` and `V3E_BLOCK` for `v3e`.
pub fn dds_decode(path: &Path, stream: &[u8], block: usize) -> Result<Vec<u8>> {
    let mut bits = Bits {
        data: stream,
        pos: 0,
        acc: 0,
        have: 0,
    };
    let skip = bits.read(2) as usize + 1;
    let strip = bits.read(16) as usize + 1;
    // At most 127 bytes for every 10 bits of the stream.
    let cap = (stream.len() as u64 * 8 / 10 * 127 + 127).min(usize::MAX as u64 / 2) as usize;
    let mut out: Vec<u8> = Vec::with_capacity((stream.len() * 4).min(cap).min(256 << 20));
    let mut act: u8 = 0;
    loop {
        let count = bits.read(7) as usize;
        if count == 0 || bits.exhausted() {
            break;
        }
        let code = bits.read(3);
        let width = if code == 0 { 0 } else { code + 1 };
        let half = ((1u32 << width) / 2) as i32;
        if out.len() + count > cap {
            return Err(Error::file(
                path,
                "corrupt DDS stream: it decodes to more than it can hold",
            ));
        }
        for _ in 0..count {
            let delta = bits.read(width) as i32 - half;
            let cnt = out.len();
            let mut v = act as i32 + delta;
            if strip > 1 && cnt > strip {
                v += out[cnt - strip] as i32 - out[cnt - strip - 1] as i32;
            }
            act = v.rem_euclid(256) as u8;
            out.push(act);
        }
    }
    if bits.exhausted() {
        return Err(Error::file(
            path,
            format!(
                "DDS stream is truncated: it ends without its end mark after {} bytes",
                out.len()
            ),
        ));
    }
    Ok(deinterleave(out, skip, block))
}

/// Undoes DDS's grouping of bytes by position modulo `skip`.
fn deinterleave(data: Vec<u8>, skip: usize, block: usize) -> Vec<u8> {
    if skip <= 1 || data.is_empty() {
        return data;
    }
    let mut out = vec![0u8; data.len()];
    let chunk = if block == 0 { data.len() } else { skip * block };
    for start in (0..data.len()).step_by(chunk) {
        let end = (start + chunk).min(data.len());
        let part = &data[start..end];
        let dst = &mut out[start..end];
        let mut ptr = 0;
        for i in 0..skip {
            let mut k = i;
            while k < dst.len() {
                dst[k] = part[ptr];
                ptr += 1;
                k += skip;
            }
        }
    }
    out
}

/// What a PVM header says.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// 1, 2 or 3 (`PVM`, `PVM2`, `PVM3`).
    pub version: u8,
    /// Voxels along x, y and z.
    pub dims: [u64; 3],
    /// Voxel size along x, y and z (1 in version 1, which does not give it).
    pub spacing: [f64; 3],
    /// Bytes per voxel: 1 (8-bit) or 2 (16-bit, big-endian).
    pub components: u64,
    /// Where the voxels start.
    pub data_offset: usize,
}

/// Parses the text lines at the start of a (decoded) PVM file.
pub fn parse_header(path: &Path, b: &[u8]) -> Result<Header> {
    let err = |m: String| Error::file(path, m);
    let version = if b.starts_with(b"PVM\n") {
        1
    } else if b.starts_with(b"PVM2\n") {
        2
    } else if b.starts_with(b"PVM3\n") {
        3
    } else {
        return Err(err(
            "not a PVM file (no PVM, PVM2, PVM3 or DDS magic)".into()
        ));
    };
    let mut pos = if version == 1 { 4 } else { 5 };
    let mut lines: Vec<String> = Vec::new();
    let wanted = if version == 1 { 2 } else { 3 };
    while lines.len() < wanted {
        if pos > MAX_HEADER {
            return Err(err("the PVM header is too long".into()));
        }
        let end = b[pos..]
            .iter()
            .position(|&c| c == b'\n')
            .map(|i| pos + i)
            .ok_or_else(|| err("the PVM header is truncated".into()))?;
        let line = std::str::from_utf8(&b[pos..end])
            .map_err(|_| err("a PVM header line is not text".into()))?
            .trim()
            .to_string();
        pos = end + 1;
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        lines.push(line);
    }
    let dims: Vec<u64> = common::numbers(&lines[0])
        .filter(|v: &Vec<u64>| v.len() == 3)
        .ok_or_else(|| {
            err(format!(
                "PVM sizes '{}' are not three whole numbers",
                lines[0]
            ))
        })?;
    let dims = [dims[0], dims[1], dims[2]];
    let mut spacing = [1.0; 3];
    if version > 1 {
        let s: Vec<f64> = common::numbers(&lines[1])
            .filter(|v: &Vec<f64>| v.len() == 3)
            .ok_or_else(|| {
                err(format!(
                    "PVM voxel size '{}' is not three numbers",
                    lines[1]
                ))
            })?;
        for a in 0..3 {
            if !(s[a].is_finite() && s[a] > 0.0) {
                return Err(err(format!(
                    "PVM voxel size '{}': spacing must be positive and finite",
                    lines[1]
                )));
            }
            spacing[a] = s[a];
        }
    }
    let comp_line = &lines[wanted - 1];
    let components: u64 = comp_line
        .parse()
        .map_err(|_| err(format!("PVM bytes per voxel '{comp_line}' is not a number")))?;
    if components != 1 && components != 2 {
        return Err(err(format!(
            "{components} bytes per voxel: voxray reads 8-bit and 16-bit PVM volumes (1 or 2 bytes per voxel)"
        )));
    }
    super::checked_sizes(path, dims, components as usize)?;
    Ok(Header {
        version,
        dims,
        spacing,
        components,
        data_offset: pos,
    })
}

/// Reads a PVM from its (decoded) bytes.
fn read_pvm(path: &Path, b: &[u8], how: &str) -> Result<Volume> {
    let h = if how.is_empty() {
        parse_header(path, b)?
    } else {
        parse_header(path, b).map_err(|e| match e {
            Error::File { message, .. } if message.starts_with("not a PVM") => Error::file(
                path,
                "the DDS stream does not decode to a PVM file (corrupt, or not a volume)",
            ),
            other => other,
        })?
    };
    let (_, bytes) = super::checked_sizes(path, h.dims, h.components as usize)?;
    let [x, y, z] = h.dims;
    let data = b.get(h.data_offset..h.data_offset + bytes).ok_or_else(|| {
        Error::file(
            path,
            format!(
                "data is truncated: {x}×{y}×{z} voxels of {} byte(s) need {bytes} bytes, the file holds {}",
                h.components,
                b.len().saturating_sub(h.data_offset)
            ),
        )
    })?;
    let voxels = if h.components == 1 {
        VoxelData::U8(data.to_vec().into())
    } else {
        common::voxels(ScalarType::U16, data, true)
    };
    let v = common::make_volume(
        path,
        common::stem_without(path, &[".pvm"]),
        h.dims,
        h.spacing,
        voxels,
    )?;
    let mut v = v;
    v.notes.push((
        "format".into(),
        format!(
            "PVM{}{how}",
            if h.version == 1 {
                String::new()
            } else {
                h.version.to_string()
            }
        ),
    ));
    if h.version == 3 {
        let mut rest = &b[h.data_offset + bytes..];
        for name in ["description", "courtesy", "parameters", "comment"] {
            if rest.is_empty() {
                break;
            }
            let end = rest.iter().position(|&c| c == 0).unwrap_or(rest.len());
            let text = String::from_utf8_lossy(&rest[..end.min(1024)])
                .trim()
                .to_string();
            if !text.is_empty() {
                v.notes.push((name.into(), text));
            }
            rest = &rest[(end + 1).min(rest.len())..];
        }
    }
    Ok(v)
}

/// Reads a PVM or DDS file whose bytes are in memory.
pub fn from_bytes(path: &Path, bytes: &[u8], _options: &ReadOptions) -> Result<Volume> {
    if let Some(stream) = bytes.strip_prefix(DDS_V3D) {
        let decoded = dds_decode(path, stream, 0)?;
        read_pvm(path, &decoded, ", DDS v3d compressed")
    } else if let Some(stream) = bytes.strip_prefix(DDS_V3E) {
        let decoded = dds_decode(path, stream, V3E_BLOCK)?;
        read_pvm(path, &decoded, ", DDS v3e compressed")
    } else {
        read_pvm(path, bytes, "")
    }
}

/// Reads a `.pvm` file.
pub fn read(path: impl AsRef<Path>, options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let path = path.as_ref();
    let (mut file, len) = super::open_regular(path)?;
    let head = common::read_prefix(path, &mut file, MAX_HEADER as u64 + 8)?;
    if !head.starts_with(DDS_V3D) && !head.starts_with(DDS_V3E) {
        // Uncompressed: the header says how much the file must hold.
        let h = parse_header(path, &head)?;
        let (_, bytes) = super::checked_sizes(path, h.dims, h.components as usize)?;
        let need = h.data_offset as u64 + bytes as u64;
        let [x, y, z] = h.dims;
        if len < need {
            return Err(Error::file(
                path,
                format!(
                    "file is truncated: {x}×{y}×{z} voxels of {} byte(s) need {need} bytes with the header, the file holds {len}",
                    h.components
                ),
            ));
        }
        // The PVM3 strings are at most a few kilobytes.
        if len > need + (64 << 10) {
            return Err(Error::file(
                path,
                format!("file is {len} bytes, far more than the {need} its header declares"),
            ));
        }
    }
    // A DDS stream is read whole: its size bounds what it decodes to.
    let mut all = head;
    file.read_to_end(&mut all).map_err(|e| Error::io(path, e))?;
    progress(all.len() as u64, len);
    from_bytes(path, &all, options)
}
