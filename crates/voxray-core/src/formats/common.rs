//! What the readers share: bounded reads and decompression, component
//! selection, and orientation helpers (RAS → LPS, axis vectors → spacing and
//! direction cosines).

use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use std::io::{BufRead, Read};
use std::path::Path;

use super::Progress;

/// Deflate (gzip or zlib) cannot expand its input by more than about 1032:1.
pub(crate) const DEFLATE_MAX_RATIO: u64 = 1032;
/// bzip2's run-length stage lets a block of ~40 bytes stand for ~45 MB of one
/// repeated byte: no stream expands by more than about 1.2 million to 1.
pub(crate) const BZIP2_MAX_RATIO: u64 = 1_500_000;
/// Bytes read at a time (and between progress reports).
const CHUNK: usize = 1 << 20;

/// A compressed stream's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Compression {
    Gzip,
    Zlib,
    Bzip2,
}

impl Compression {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Compression::Gzip => "gzip",
            Compression::Zlib => "zlib",
            Compression::Bzip2 => "bzip2",
        }
    }
    pub(crate) fn max_ratio(self) -> u64 {
        match self {
            Compression::Gzip | Compression::Zlib => DEFLATE_MAX_RATIO,
            Compression::Bzip2 => BZIP2_MAX_RATIO,
        }
    }
    /// The most bytes `compressed` bytes of this kind can decompress to.
    pub(crate) fn max_output(self, compressed: u64) -> u64 {
        compressed
            .saturating_mul(self.max_ratio())
            .saturating_add(1024)
    }
}

/// Fails when `wanted` bytes cannot come out of `compressed` bytes of `kind`.
pub(crate) fn check_ratio(
    path: &Path,
    kind: Compression,
    compressed: u64,
    wanted: u64,
    declared: &str,
) -> Result<()> {
    if wanted > kind.max_output(compressed) {
        return Err(Error::file(
            path,
            format!(
                "{declared}, more than {compressed} bytes of {} data can hold (file truncated or sizes wrong)",
                kind.name()
            ),
        ));
    }
    Ok(())
}

/// Reads up to `max` bytes from `r` (fewer at its end).
pub(crate) fn read_prefix<R: Read>(path: &Path, r: R, max: u64) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    r.take(max)
        .read_to_end(&mut out)
        .map_err(|e| Error::io(path, e))?;
    Ok(out)
}

/// Reads exactly `n` bytes (already checked against what the source holds),
/// a piece at a time, reporting progress in bytes. The bytes go straight into
/// the output's spare capacity: no zero-fill, no second copy.
pub(crate) fn read_exact_progress<R: Read>(
    path: &Path,
    r: &mut R,
    n: usize,
    progress: Progress,
) -> Result<Vec<u8>> {
    // Into the spare capacity (not a zeroed buffer: glibc reuses freed heap
    // memory for calloc and must then clear it, which costs as much as the
    // read). `read_to_end` starts each call with an 8 KiB read and doubles
    // it, so the calls take large pieces: about a dozen system calls for
    // 16 MiB, and a progress report per piece.
    const PIECE: usize = 16 << 20;
    let mut buf = crate::mem::byte_buffer(n);
    while buf.len() < n {
        let want = (n - buf.len()).min(PIECE);
        let got = r
            .by_ref()
            .take(want as u64)
            .read_to_end(&mut buf)
            .map_err(|e| Error::io(path, e))?;
        if got < want {
            return Err(Error::file(
                path,
                format!("data is truncated: {n} bytes needed, {} present", buf.len()),
            ));
        }
        progress(buf.len() as u64, n as u64);
    }
    Ok(buf)
}

/// Inflates a whole gzip or zlib stream held in memory whose output is known
/// to be `wanted` bytes, with libdeflate (about 1.7× zlib's speed), where it
/// is built. None when the stream does not give exactly `wanted` bytes, is
/// corrupt, or is not a kind libdeflate reads: the caller then runs the
/// streaming decoder over the same bytes, which names the problem.
pub(crate) fn inflate_exact(kind: Compression, data: &[u8], wanted: usize) -> Option<Vec<u8>> {
    #[cfg(not(target_arch = "wasm32"))]
    {
        // One byte of room past `wanted` tells "exact" from "holds more".
        let mut out = crate::mem::zeroed_vec::<u8>(wanted.checked_add(1)?);
        let mut d = libdeflater::Decompressor::new();
        let got = match kind {
            Compression::Zlib => d.zlib_decompress(data, &mut out).ok()?,
            Compression::Gzip => {
                // libdeflate reads the first member and ignores what follows:
                // accept only when the last member's size field (ISIZE, the
                // last 4 bytes before any trailing whitespace) is this one's.
                let end = data.iter().rposition(|b| !b.is_ascii_whitespace())? + 1;
                let isize =
                    u32::from_le_bytes(data.get(end.checked_sub(4)?..end)?.try_into().ok()?);
                if isize != wanted as u32 {
                    return None;
                }
                d.gzip_decompress(data, &mut out).ok()?
            }
            Compression::Bzip2 => return None,
        };
        if got != wanted {
            return None;
        }
        out.truncate(wanted);
        Some(out)
    }
    #[cfg(target_arch = "wasm32")]
    {
        let _ = (kind, data, wanted);
        None
    }
}

/// Whether `compressed` bytes are few enough to hold in memory for
/// [`inflate_exact`]: deflate's worst case (stored blocks) adds 5 bytes per
/// 64 KiB, so a stream for `wanted` bytes is never much longer; a longer
/// file (a data file far larger than its header says) is streamed instead.
pub(crate) fn fits_in_memory(compressed: u64, wanted: usize) -> bool {
    compressed
        <= (wanted as u64)
            .saturating_add(wanted as u64 / 100)
            .saturating_add(1 << 20)
}

/// Inflates one zlib stream straight into `dst`, true when it fills `dst`
/// exactly (libdeflate refuses a stream that holds more). False: use the
/// streaming decoder, which names the problem.
pub(crate) fn inflate_zlib_into(data: &[u8], dst: &mut [u8]) -> bool {
    #[cfg(not(target_arch = "wasm32"))]
    {
        matches!(libdeflater::Decompressor::new().zlib_decompress(data, dst), Ok(n) if n == dst.len())
    }
    #[cfg(target_arch = "wasm32")]
    {
        let _ = (data, dst);
        false
    }
}

/// A decoder of `kind` over `r`.
pub(crate) fn decoder<'a, R: BufRead + 'a>(kind: Compression, r: R) -> Box<dyn Read + 'a> {
    match kind {
        Compression::Gzip => Box::new(flate2::bufread::MultiGzDecoder::new(r)),
        Compression::Zlib => Box::new(flate2::bufread::ZlibDecoder::new(r)),
        Compression::Bzip2 => Box::new(bzip2::bufread::MultiBzDecoder::new(r)),
    }
}

/// Decompresses until `wanted` bytes are out, reading at most one byte more
/// (so a stream holding too much is told from one that is exact). The output
/// grows with what the stream really gives: a header claiming more than the
/// stream holds costs no memory.
pub(crate) fn decompress<R: BufRead>(
    path: &Path,
    kind: Compression,
    r: R,
    wanted: usize,
    progress: Progress,
) -> Result<Vec<u8>> {
    let mut dec = decoder(kind, r);
    let limit = wanted.saturating_add(1);
    let mut out = crate::mem::byte_buffer(limit.min(64 << 20));
    while out.len() < limit {
        let want = (limit - out.len()).min(CHUNK);
        let before = out.len();
        // Straight into the output's spare capacity (no staging buffer).
        match (&mut dec).take(want as u64).read_to_end(&mut out) {
            Ok(_) => {}
            Err(e) => {
                let what = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    "truncated"
                } else {
                    "corrupt"
                };
                return Err(Error::file(
                    path,
                    format!(
                        "{what} {} data after {} of {wanted} bytes: {e}",
                        kind.name(),
                        out.len()
                    ),
                ));
            }
        }
        progress(out.len().min(wanted) as u64, wanted as u64);
        if out.len() - before < want {
            break; // the stream ended
        }
    }
    Ok(out)
}

/// Decompresses a whole stream and keeps its last `keep` bytes (NRRD's
/// `byte skip: -1`); at most `limit` bytes may come out in all.
pub(crate) fn decompress_tail<R: BufRead>(
    path: &Path,
    kind: Compression,
    r: R,
    keep: usize,
    limit: u64,
) -> Result<Vec<u8>> {
    let mut dec = decoder(kind, r);
    let mut buf: Vec<u8> = Vec::with_capacity(keep.min(64 << 20));
    let mut chunk = vec![0u8; CHUNK];
    let mut total = 0u64;
    loop {
        let n = match dec.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                return Err(Error::file(
                    path,
                    format!(
                        "corrupt or truncated {} data after {total} bytes: {e}",
                        kind.name()
                    ),
                ))
            }
        };
        total += n as u64;
        if total > limit {
            return Err(Error::file(
                path,
                format!(
                    "byte skip -1: the {} stream holds more than {limit} bytes, far more than the {keep} bytes of voxels (a compression bomb, or sizes wrong)",
                    kind.name()
                ),
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
        if buf.len() > keep.saturating_mul(2).max(CHUNK) {
            buf.drain(..buf.len() - keep);
        }
    }
    if buf.len() > keep {
        buf.drain(..buf.len() - keep);
    }
    Ok(buf)
}

/// Every `ncomp`-th element of `bytes` (elements of `size` bytes), starting at `c`.
pub(crate) fn component(bytes: &[u8], size: usize, ncomp: usize, c: usize) -> Vec<u8> {
    if ncomp == 1 {
        return bytes.to_vec();
    }
    let stride = size * ncomp;
    let mut out = Vec::with_capacity(bytes.len() / ncomp);
    for e in bytes.chunks_exact(stride) {
        out.extend_from_slice(&e[c * size..(c + 1) * size]);
    }
    out
}

/// Picks one of `n` values along an extra axis: `chosen` (from `--flag`), or
/// the only one; anything else is an error naming the flag.
pub(crate) fn pick_index(
    path: &Path,
    n: u64,
    chosen: Option<usize>,
    flag: &str,
    what: &str,
) -> Result<usize> {
    match chosen {
        _ if n == 1 => Ok(0),
        None => Err(Error::file(
            path,
            format!(
                "the file holds {n} {what}s: choose one with {flag} N (0 to {})",
                n - 1
            ),
        )),
        Some(c) if (c as u64) < n => Ok(c),
        Some(c) => Err(Error::file(
            path,
            format!("{flag} {c}: the file holds {n} {what}s (0 to {})", n - 1),
        )),
    }
}

/// A `[u64; 3]` of dims as `usize`, after `checked_sizes` said they fit.
pub(crate) fn dims_usize(d: [u64; 3]) -> [usize; 3] {
    d.map(|v| v as usize)
}

/// Builds the volume, turning `Volume::new`'s complaint into one naming `path`.
pub(crate) fn make_volume(
    path: &Path,
    name: String,
    dims: [u64; 3],
    spacing: [f64; 3],
    data: VoxelData,
) -> Result<Volume> {
    Volume::new(name, dims_usize(dims), spacing, data).map_err(|e| Error::file(path, e.to_string()))
}

/// Sets an orientation, naming `path` if it is refused.
pub(crate) fn orient(path: &Path, v: Volume, o: Option<Orientation>) -> Result<Volume> {
    match o {
        None => Ok(v),
        Some(o) => v
            .with_orientation(o)
            .map_err(|e| Error::file(path, e.to_string())),
    }
}

pub(crate) fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Axis vectors (each the step from one voxel to the next, in LPS) and the
/// origin → (spacing, orientation); None where a vector is zero or not finite.
pub(crate) fn from_axes(origin: [f64; 3], axes: [[f64; 3]; 3]) -> Option<([f64; 3], Orientation)> {
    let mut spacing = [1.0; 3];
    let mut directions = [[0.0; 3]; 3];
    for a in 0..3 {
        let n = norm(axes[a]);
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        spacing[a] = n;
        // (+ 0.0 turns -0.0 into 0.0, which reads better.)
        directions[a] = axes[a].map(|c| c / n + 0.0);
    }
    if !origin.iter().all(|v| v.is_finite()) {
        return None;
    }
    let origin = origin.map(|c| c + 0.0);
    Some((spacing, Orientation { origin, directions }))
}

/// RAS (NIfTI, NRRD's right-anterior-superior) → LPS: x and y change sign.
pub(crate) fn ras_to_lps(v: [f64; 3]) -> [f64; 3] {
    [-v[0], -v[1], v[2]]
}

/// Parses whitespace-separated numbers.
pub(crate) fn numbers<T: std::str::FromStr>(text: &str) -> Option<Vec<T>> {
    text.split_whitespace().map(|t| t.parse().ok()).collect()
}

/// Typed voxels from bytes whose length is `count × size` (checked by the caller).
pub(crate) fn voxels(ty: ScalarType, bytes: &[u8], big_endian: bool) -> VoxelData {
    VoxelData::from_bytes(ty, bytes, big_endian.into())
}

/// Parses `count` whitespace-separated numbers of type `ty` from text,
/// refusing non-numbers, fractions in integer data, values out of range, and
/// too few or too many values.
pub(crate) fn parse_ascii(
    path: &Path,
    ty: ScalarType,
    text: &[u8],
    count: usize,
    allow_extra: bool,
) -> Result<VoxelData> {
    let text =
        std::str::from_utf8(text).map_err(|_| Error::file(path, "ascii data is not text"))?;
    let mut vals: Vec<f64> = Vec::with_capacity(count.min(text.len() / 2 + 1));
    for tok in text
        .split(|c: char| c.is_ascii_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
    {
        if vals.len() == count {
            if allow_extra {
                break;
            }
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

/// The stem of a file name without its compression and format extensions
/// (`brain.nii.gz` → `brain`).
pub(crate) fn stem_without(path: &Path, exts: &[&str]) -> String {
    let name = path
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or("volume")
        .to_string();
    let lower = name.to_ascii_lowercase();
    for ext in exts {
        if lower.ends_with(ext) && lower.len() > ext.len() {
            return name[..name.len() - ext.len()].to_string();
        }
    }
    super::volume_name(path)
}
