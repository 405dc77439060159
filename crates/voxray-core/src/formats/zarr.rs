//! OME-Zarr: 0.4 (Zarr v2) and 0.5 (Zarr v3) images in a local folder, and a
//! writer of OME-Zarr 0.4.
//!
//! **Reading.** The group's `multiscales` metadata names the axes (any subset
//! of t, c, z, y, x, in the file's order) and the resolution levels; level 0
//! (`ReadOptions::level` picks another) is read, one channel and one time
//! point (`ReadOptions::channel`, `::time`, default 0). The spacing is the
//! level's scale transform (times the multiscale's own, if any) along x, y,
//! z. Chunks may be missing (they hold the fill value). Codecs: Blosc
//! (lz4, lz4hc, zstd, zlib inside; byte shuffle or none), zstd, gzip, zlib
//! (v2), the v3 `bytes` (either endian) and `crc32c` codecs, and v3 sharding
//! (`sharding_indexed`, index at either end; only the inner chunks that meet
//! the region read are decoded). A plain Zarr array of up to three
//! dimensions (z, y, x) reads too.
//!
//! Every chunk's decoded size is known from the metadata: decompression stops
//! one byte past it (an overlong chunk is an error), Blosc headers must
//! declare exactly it, and a chunk file may claim at most
//! [`MAX_RATIO`] times its own size, so a compression bomb fails before it
//! is inflated.
//!
//! **Writing** ([`write`]): OME-Zarr 0.4 on Zarr v2, `/`-separated chunk keys,
//! chunks of 64³ by default, zstd or Blosc (zstd inside, byte shuffle), and a
//! pyramid of 2× averaged levels down to about 64 voxels along the longest
//! axis, each with scale and translation transforms (the translation keeps a
//! coarse voxel centred on the fine voxels it averages; the volume's origin
//! is added when it has an orientation, which is also kept whole in a
//! `voxray` attribute and restored on reading).

use super::{Progress, ReadOptions};
use crate::error::{Error, Result};
use crate::volume::{Orientation, ScalarType, Volume, VoxelData};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// A chunk may decode to at most this many times its stored bytes (zstd's
/// run-length blocks come close to 2^15; deflate's limit is about 1032).
pub const MAX_RATIO: u64 = 1 << 16;

/// The folder inside an image that voxray writes holding each level's
/// value ranges by group of blocks (`<level>.ranges`, `blocks::Ranges`):
/// what lets a bricked renderer skip empty space without reading it. Other
/// readers ignore it; without it the ranges are found on first use and kept
/// in the cache folder.
pub const RANGES_DIR: &str = "voxray-ranges";

fn write_ranges(path: &Path, level: usize, ranges: &crate::blocks::Ranges) -> Result<()> {
    let dir = path.join(RANGES_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    write_file(&dir.join(format!("{level}.ranges")), &ranges.to_bytes())
}
/// A metadata file longer than this is not metadata.
const MAX_META_BYTES: u64 = 16 << 20;
/// At most this many chunks are visited for one read.
const MAX_CHUNKS: u64 = 1 << 24;

/// The byte codecs voxray decodes.
#[derive(Clone, Debug, PartialEq)]
enum Codec {
    Blosc,
    Zstd,
    Gzip,
    Zlib,
    Crc32c,
}

#[derive(Clone, Debug, PartialEq)]
enum KeyEncoding {
    /// `0.1.2` (v2, and v3's `v2` encoding), with its separator.
    V2(char),
    /// `c/0/1/2` (v3's default encoding), with its separator.
    Default(char),
}

/// What an array's metadata says.
#[derive(Clone, Debug)]
pub struct ArrayMeta {
    dir: PathBuf,
    shape: Vec<u64>,
    chunks: Vec<u64>,
    dtype: ScalarType,
    big_endian: bool,
    /// The fill value as one element's bytes, in the array's byte order.
    fill: Vec<u8>,
    codecs: Vec<Codec>,
    key: KeyEncoding,
    dimension_names: Option<Vec<String>>,
    /// Sharded (v3 `sharding_indexed`): each chunk file is a shard of inner chunks.
    shard: Option<Box<Shard>>,
}

/// A shard's layout: the inner chunks' shape and codecs, and its index.
#[derive(Clone, Debug)]
struct Shard {
    inner: Vec<u64>,
    big_endian: bool,
    codecs: Vec<Codec>,
    index_at_end: bool,
    /// The index ends with a crc32c checksum.
    index_crc: bool,
}

impl ArrayMeta {
    fn chunk_len(&self) -> u64 {
        self.chunks.iter().product::<u64>()
    }
    fn chunk_bytes(&self) -> u64 {
        self.chunk_len().saturating_mul(self.dtype.size() as u64)
    }
    fn chunk_path(&self, idx: &[u64]) -> PathBuf {
        let parts: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
        let rel = match self.key {
            KeyEncoding::V2(sep) => parts.join(&sep.to_string()),
            KeyEncoding::Default(sep) => {
                let mut s = String::from("c");
                for p in &parts {
                    s.push(sep);
                    s.push_str(p);
                }
                s
            }
        };
        // A `/` separator makes nested folders; any other is part of one name.
        let mut p = self.dir.clone();
        for piece in rel.split('/') {
            p.push(piece);
        }
        p
    }
}

fn bad(path: &Path, m: impl Into<String>) -> Error {
    Error::file(path, m.into())
}

/// Reads a small JSON file (metadata), refusing what cannot be metadata.
fn read_json(path: &Path) -> Result<Value> {
    let (file, len) = super::open_regular(path)?;
    if len > MAX_META_BYTES {
        return Err(bad(
            path,
            format!("is {len} bytes: too long for Zarr metadata"),
        ));
    }
    let mut buf = Vec::with_capacity(len as usize);
    file.take(MAX_META_BYTES)
        .read_to_end(&mut buf)
        .map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&buf).map_err(|e| bad(path, format!("is not valid JSON: {e}")))
}

fn dtype_v2(path: &Path, s: &str) -> Result<(ScalarType, bool)> {
    // The first character is the byte order (split on a char boundary: the
    // string may be anything).
    let (order, rest) = s.split_at(s.chars().next().map_or(0, char::len_utf8));
    let big = match order {
        "<" | "|" => false,
        ">" => true,
        _ => {
            return Err(bad(
                path,
                format!("dtype '{s}' has no byte order (<, > or |)"),
            ))
        }
    };
    let ty = match rest {
        "i1" => ScalarType::I8,
        "u1" | "b1" => ScalarType::U8,
        "i2" => ScalarType::I16,
        "u2" => ScalarType::U16,
        "i4" => ScalarType::I32,
        "u4" => ScalarType::U32,
        "f4" => ScalarType::F32,
        "f8" => ScalarType::F64,
        _ => {
            return Err(bad(
                path,
                format!("dtype '{s}' is not supported (voxray reads i1 u1 i2 u2 i4 u4 f4 f8)"),
            ))
        }
    };
    Ok((ty, big))
}

fn dtype_v3(path: &Path, s: &str) -> Result<ScalarType> {
    Ok(match s {
        "int8" => ScalarType::I8,
        "uint8" | "bool" => ScalarType::U8,
        "int16" => ScalarType::I16,
        "uint16" => ScalarType::U16,
        "int32" => ScalarType::I32,
        "uint32" => ScalarType::U32,
        "float32" => ScalarType::F32,
        "float64" => ScalarType::F64,
        _ => {
            return Err(bad(
                path,
                format!("data type '{s}' is not supported (voxray reads int8 uint8 int16 uint16 int32 uint32 float32 float64)"),
            ))
        }
    })
}

fn u64_list(path: &Path, v: Option<&Value>, what: &str) -> Result<Vec<u64>> {
    let arr = v
        .and_then(Value::as_array)
        .ok_or_else(|| bad(path, format!("has no '{what}' list")))?;
    if arr.is_empty() || arr.len() > 32 {
        return Err(bad(path, format!("'{what}' has {} entries", arr.len())));
    }
    arr.iter()
        .map(|x| {
            x.as_u64()
                .ok_or_else(|| bad(path, format!("'{what}' holds {x}, not a count")))
        })
        .collect()
}

/// One element's bytes for a fill value.
fn fill_bytes(path: &Path, v: Option<&Value>, ty: ScalarType, big: bool) -> Result<Vec<u8>> {
    let x: f64 = match v {
        None | Some(Value::Null) => 0.0,
        Some(Value::Number(n)) => n.as_f64().unwrap_or(0.0),
        Some(Value::Bool(b)) => *b as u8 as f64,
        Some(Value::String(s)) => match s.as_str() {
            "NaN" => f64::NAN,
            "Infinity" => f64::INFINITY,
            "-Infinity" => f64::NEG_INFINITY,
            _ => return Err(bad(path, format!("fill value '{s}' is not understood"))),
        },
        Some(other) => return Err(bad(path, format!("fill value {other} is not understood"))),
    };
    let mut le = Vec::new();
    use crate::volume::Scalar;
    match ty {
        ScalarType::I8 => (x as i8).write_le(&mut le),
        ScalarType::U8 => (x as u8).write_le(&mut le),
        ScalarType::I16 => (x as i16).write_le(&mut le),
        ScalarType::U16 => (x as u16).write_le(&mut le),
        ScalarType::I32 => (x as i32).write_le(&mut le),
        ScalarType::U32 => (x as u32).write_le(&mut le),
        ScalarType::F32 => (x as f32).write_le(&mut le),
        ScalarType::F64 => x.write_le(&mut le),
    }
    if big {
        le.reverse();
    }
    Ok(le)
}

fn codec_v2(path: &Path, c: &Value) -> Result<Codec> {
    let id = c.get("id").and_then(Value::as_str).unwrap_or("");
    Ok(match id {
        "blosc" => Codec::Blosc,
        "zstd" => Codec::Zstd,
        "gzip" => Codec::Gzip,
        "zlib" => Codec::Zlib,
        _ => {
            return Err(bad(
                path,
                format!(
                    "compressor '{id}' is not supported (voxray reads blosc, zstd, gzip, zlib)"
                ),
            ))
        }
    })
}

/// A v3 codec list: the `bytes` codec's endianness, the byte codecs, and a
/// shard layout when the list is `sharding_indexed` (not nested).
fn codecs_v3(
    path: &Path,
    list: &[Value],
    outer: bool,
) -> Result<(bool, Vec<Codec>, Option<Box<Shard>>)> {
    let mut big_endian = false;
    let mut codecs = Vec::new();
    let mut seen_bytes = false;
    let mut shard = None;
    for c in list {
        let name = c.get("name").and_then(Value::as_str).unwrap_or("");
        let conf = c.get("configuration");
        match name {
            "bytes" => {
                seen_bytes = true;
                big_endian = conf
                    .and_then(|c| c.get("endian"))
                    .and_then(Value::as_str)
                    == Some("big");
            }
            "transpose" => {
                let order = conf.and_then(|c| c.get("order")).and_then(Value::as_array);
                let identity = order.is_some_and(|o| {
                    o.iter().enumerate().all(|(i, v)| v.as_u64() == Some(i as u64))
                });
                if !identity {
                    return Err(bad(path, "the transpose codec is not supported"));
                }
            }
            "blosc" => codecs.push(Codec::Blosc),
            "zstd" => codecs.push(Codec::Zstd),
            "gzip" => codecs.push(Codec::Gzip),
            "crc32c" => codecs.push(Codec::Crc32c),
            "sharding_indexed" if outer && list.len() == 1 => {
                let inner = u64_list(path, conf.and_then(|c| c.get("chunk_shape")), "chunk_shape")?;
                let inner_list = conf
                    .and_then(|c| c.get("codecs"))
                    .and_then(Value::as_array)
                    .ok_or_else(|| bad(path, "the sharding codec has no 'codecs' list"))?;
                let (big, inner_codecs, _) = codecs_v3(path, inner_list, false)?;
                let index_list = conf
                    .and_then(|c| c.get("index_codecs"))
                    .and_then(Value::as_array)
                    .cloned()
                    .unwrap_or_default();
                let (index_big, index_codecs, _) = codecs_v3(path, &index_list, false)?;
                if index_big || !(index_codecs.is_empty() || index_codecs == [Codec::Crc32c]) {
                    return Err(bad(path, "shard index codecs other than little-endian bytes and crc32c are not supported"));
                }
                let at = conf
                    .and_then(|c| c.get("index_location"))
                    .and_then(Value::as_str)
                    .unwrap_or("end");
                shard = Some(Box::new(Shard {
                    inner,
                    big_endian: big,
                    codecs: inner_codecs,
                    index_at_end: at != "start",
                    index_crc: !index_codecs.is_empty(),
                }));
                seen_bytes = true;
            }
            "sharding_indexed" => {
                return Err(bad(path, "nested or combined sharding codecs are not supported"))
            }
            other => {
                return Err(bad(
                    path,
                    format!("codec '{other}' is not supported (voxray reads bytes, blosc, zstd, gzip, crc32c, sharding_indexed)"),
                ))
            }
        }
    }
    if !seen_bytes {
        return Err(bad(path, "has no 'bytes' codec"));
    }
    Ok((big_endian, codecs, shard))
}

/// Parses an array's metadata: `.zarray` (v2) or `zarr.json` (v3).
/// `dir` is the array's folder (where its chunks are).
pub fn parse_array_meta(path: &Path, dir: &Path, meta: &Value) -> Result<ArrayMeta> {
    let format = meta.get("zarr_format").and_then(Value::as_u64).unwrap_or(0);
    let am = match format {
        2 => {
            let shape = u64_list(path, meta.get("shape"), "shape")?;
            let chunks = u64_list(path, meta.get("chunks"), "chunks")?;
            let dtype = meta.get("dtype").and_then(Value::as_str).ok_or_else(|| {
                bad(
                    path,
                    "has no 'dtype' string (structured dtypes are not supported)",
                )
            })?;
            let (dtype, big_endian) = dtype_v2(path, dtype)?;
            if meta.get("order").and_then(Value::as_str).unwrap_or("C") != "C" {
                return Err(bad(
                    path,
                    "order 'F' is not supported (voxray reads C-ordered arrays)",
                ));
            }
            if let Some(f) = meta.get("filters").filter(|f| !f.is_null()) {
                if f.as_array().is_none_or(|a| !a.is_empty()) {
                    return Err(bad(path, format!("filters {f} are not supported")));
                }
            }
            let codecs = match meta.get("compressor") {
                None | Some(Value::Null) => vec![],
                Some(c) => vec![codec_v2(path, c)?],
            };
            let sep = match meta.get("dimension_separator").and_then(Value::as_str) {
                None | Some(".") => '.',
                Some("/") => '/',
                Some(s) => {
                    return Err(bad(
                        path,
                        format!("dimension separator '{s}' is not '.' or '/'"),
                    ))
                }
            };
            ArrayMeta {
                dir: dir.to_path_buf(),
                fill: fill_bytes(path, meta.get("fill_value"), dtype, big_endian)?,
                shape,
                chunks,
                dtype,
                big_endian,
                codecs,
                key: KeyEncoding::V2(sep),
                dimension_names: None,
                shard: None,
            }
        }
        3 => {
            if meta.get("node_type").and_then(Value::as_str) != Some("array") {
                return Err(bad(path, "is not a Zarr array (node_type is not 'array')"));
            }
            let shape = u64_list(path, meta.get("shape"), "shape")?;
            let grid = meta.get("chunk_grid");
            if grid.and_then(|g| g.get("name")).and_then(Value::as_str) != Some("regular") {
                return Err(bad(path, "only regular chunk grids are supported"));
            }
            let chunks = u64_list(
                path,
                grid.and_then(|g| g.get("configuration"))
                    .and_then(|c| c.get("chunk_shape")),
                "chunk_shape",
            )?;
            let dtype = meta
                .get("data_type")
                .and_then(Value::as_str)
                .ok_or_else(|| bad(path, "has no 'data_type' string"))?;
            let dtype = dtype_v3(path, dtype)?;
            let list = meta
                .get("codecs")
                .and_then(Value::as_array)
                .ok_or_else(|| bad(path, "has no 'codecs' list"))?;
            let (big_endian, codecs, shard) = codecs_v3(path, list, true)?;
            let kenc = meta.get("chunk_key_encoding");
            let kname = kenc
                .and_then(|k| k.get("name"))
                .and_then(Value::as_str)
                .unwrap_or("default");
            let ksep = kenc
                .and_then(|k| k.get("configuration"))
                .and_then(|c| c.get("separator"))
                .and_then(Value::as_str);
            let key = match (kname, ksep) {
                ("default", None | Some("/")) => KeyEncoding::Default('/'),
                ("default", Some(".")) => KeyEncoding::Default('.'),
                ("v2", None | Some(".")) => KeyEncoding::V2('.'),
                ("v2", Some("/")) => KeyEncoding::V2('/'),
                _ => {
                    return Err(bad(
                        path,
                        format!("chunk key encoding '{kname}' is not supported"),
                    ))
                }
            };
            let names = meta
                .get("dimension_names")
                .and_then(Value::as_array)
                .map(|a| {
                    a.iter()
                        .map(|n| n.as_str().unwrap_or("").to_string())
                        .collect::<Vec<_>>()
                });
            ArrayMeta {
                dir: dir.to_path_buf(),
                fill: fill_bytes(path, meta.get("fill_value"), dtype, big_endian)?,
                shape,
                chunks,
                dtype,
                big_endian,
                codecs,
                key,
                dimension_names: names,
                shard,
            }
        }
        _ => {
            return Err(bad(
                path,
                "is not Zarr v2 or v3 array metadata (no zarr_format 2 or 3)",
            ))
        }
    };
    if am.shape.len() != am.chunks.len() {
        return Err(bad(
            path,
            format!(
                "shape has {} dimensions, chunks {}",
                am.shape.len(),
                am.chunks.len()
            ),
        ));
    }
    if am.chunks.contains(&0) {
        return Err(bad(
            path,
            format!("chunk shape {:?} has an empty axis", am.chunks),
        ));
    }
    if am
        .chunks
        .iter()
        .try_fold(am.dtype.size() as u64, |a, &c| a.checked_mul(c))
        .is_none_or(|b| b > isize::MAX as u64 / 4)
    {
        return Err(bad(
            path,
            format!("chunk shape {:?} is absurdly large", am.chunks),
        ));
    }
    let mut am = am;
    if let Some(sh) = &am.shard {
        if sh.inner.len() != am.chunks.len()
            || sh
                .inner
                .iter()
                .zip(am.chunks.iter())
                .any(|(&i, &c)| i == 0 || c % i != 0)
        {
            return Err(bad(
                path,
                format!(
                    "inner chunks {:?} do not divide the shards {:?}",
                    sh.inner, am.chunks
                ),
            ));
        }
        // The shard's own big-endianness is its inner chunks'.
        am.big_endian = sh.big_endian;
    }
    Ok(am)
}

impl ArrayMeta {
    /// The metadata of a shard's inner chunks (same array, inner chunk shape).
    fn inner(&self) -> Option<ArrayMeta> {
        let sh = self.shard.as_ref()?;
        Some(ArrayMeta {
            chunks: sh.inner.clone(),
            codecs: sh.codecs.clone(),
            shard: None,
            ..self.clone()
        })
    }
}

/// Decoded chunks, each with its index in the (inner) chunk grid.
type DecodedChunks = Vec<(Vec<u64>, Vec<u8>)>;

/// Splits a shard file into its inner chunks: (global inner chunk index,
/// decoded bytes) for each one stored (empty ones hold the fill value).
fn decode_shard(
    path: &Path,
    meta: &ArrayMeta,
    shard_idx: &[u64],
    stored: &[u8],
    wanted: &(dyn Fn(&[u64]) -> bool + Sync),
) -> Result<DecodedChunks> {
    let sh = meta.shard.as_ref().expect("a sharded array");
    let inner = meta.inner().expect("a sharded array");
    let per: Vec<u64> = (0..meta.chunks.len())
        .map(|a| meta.chunks[a] / sh.inner[a])
        .collect();
    let count = per
        .iter()
        .try_fold(1usize, |acc, &p| acc.checked_mul(p as usize));
    let index_len = count
        .and_then(|c| c.checked_mul(16))
        .map(|n| n + if sh.index_crc { 4 } else { 0 })
        .ok_or_else(|| bad(path, "the shard index is too large"))?;
    let count = count.unwrap_or(0);
    if stored.len() < index_len {
        return Err(bad(
            path,
            format!(
                "a shard of {} bytes cannot hold its index of {index_len} bytes",
                stored.len()
            ),
        ));
    }
    let index = if sh.index_at_end {
        &stored[stored.len() - index_len..]
    } else {
        &stored[..index_len]
    };
    let mut out = Vec::new();
    for n in 0..count {
        let word = |k: usize| {
            u64::from_le_bytes(
                index[16 * n + 8 * k..16 * n + 8 * k + 8]
                    .try_into()
                    .unwrap(),
            )
        };
        let (offset, nbytes) = (word(0), word(1));
        if offset == u64::MAX && nbytes == u64::MAX {
            continue; // an empty inner chunk
        }
        let end = offset
            .checked_add(nbytes)
            .filter(|&e| e <= stored.len() as u64)
            .ok_or_else(|| {
                bad(
                    path,
                    format!("the shard index points inner chunk {n} past the end of the shard"),
                )
            })?;
        // The inner chunk's grid position inside the shard (C order).
        let mut rest = n as u64;
        let mut idx = vec![0u64; per.len()];
        for a in (0..per.len()).rev() {
            idx[a] = shard_idx[a] * per[a] + rest % per[a];
            rest /= per[a];
        }
        if !wanted(&idx) {
            continue; // outside the region read (another channel, say)
        }
        let bytes = decode_chunk(path, &inner, &stored[offset as usize..end as usize])?;
        out.push((idx, bytes));
    }
    Ok(out)
}

// ------------------------------------------------------------------ codecs

/// Decodes one chunk's stored bytes into its `meta.chunk_bytes()` bytes (in
/// the array's byte order). `path` names the chunk in errors.
pub fn decode_chunk(path: &Path, meta: &ArrayMeta, stored: &[u8]) -> Result<Vec<u8>> {
    let want = meta.chunk_bytes();
    if want
        > (stored.len() as u64)
            .saturating_mul(MAX_RATIO)
            .saturating_add(1 << 16)
    {
        return Err(bad(
            path,
            format!(
                "a chunk of {} bytes cannot hold the {want} bytes its metadata declares (corrupt, or a compression bomb)",
                stored.len()
            ),
        ));
    }
    let mut data: Vec<u8> = stored.to_vec();
    // Bytes-to-bytes codecs are undone last to first.
    for (n, codec) in meta.codecs.iter().enumerate().rev() {
        // The innermost codec yields the chunk; outer ones yield at most the
        // chunk plus codec overhead.
        let limit = if n == 0 {
            want
        } else {
            want + want / 8 + (1 << 16)
        };
        data = match codec {
            Codec::Blosc => blosc_decode(path, &data, limit as usize)?,
            Codec::Zstd => zstd_decode(path, &data, limit)?,
            Codec::Gzip => bounded(
                path,
                "gzip",
                limit,
                flate2::read::MultiGzDecoder::new(&data[..]),
            )?,
            Codec::Zlib => bounded(
                path,
                "zlib",
                limit,
                flate2::read::ZlibDecoder::new(&data[..]),
            )?,
            Codec::Crc32c => {
                if data.len() < 4 {
                    return Err(bad(path, "chunk is shorter than its crc32c checksum"));
                }
                data.truncate(data.len() - 4);
                data
            }
        };
    }
    if data.len() as u64 != want {
        return Err(bad(
            path,
            format!(
                "chunk decodes to {} bytes, its metadata declares {want} (chunk shape {:?} of {})",
                data.len(),
                meta.chunks,
                meta.dtype
            ),
        ));
    }
    Ok(data)
}

/// Decodes a whole zstd chunk of at most `limit` bytes with the reference C
/// library (about 3× ruzstd's speed) in one call, into a buffer of exactly
/// that room (so a bomb stops at the limit), with one decoder context per
/// thread (making one costs as much as decoding a small chunk).
#[cfg(not(target_arch = "wasm32"))]
fn zstd_decode(path: &Path, data: &[u8], limit: u64) -> Result<Vec<u8>> {
    use std::cell::RefCell;
    thread_local! {
        static CONTEXT: RefCell<Option<zstd::bulk::Decompressor<'static>>> = const { RefCell::new(None) };
    }
    let mut out = Vec::new();
    out.try_reserve_exact(limit as usize)
        .map_err(|_| bad(path, format!("cannot allocate {limit} bytes for a chunk")))?;
    CONTEXT.with(|c| {
        let mut c = c.borrow_mut();
        if c.is_none() {
            *c = Some(
                zstd::bulk::Decompressor::new()
                    .map_err(|e| bad(path, format!("cannot start a zstd decoder: {e}")))?,
            );
        }
        let d = c.as_mut().expect("just made");
        d.decompress_to_buffer(data, &mut out).map_err(|e| {
            bad(
                path,
                format!("zstd data does not decode into the {limit} bytes its metadata allows (corrupt, or a compression bomb): {e}"),
            )
        })
    })?;
    Ok(out)
}

/// A zstd decoder over `data`: ruzstd (pure Rust) on the web.
#[cfg(target_arch = "wasm32")]
fn zstd_decode(path: &Path, data: &[u8], limit: u64) -> Result<Vec<u8>> {
    let r = ruzstd::decoding::StreamingDecoder::new(data)
        .map_err(|e| bad(path, format!("corrupt zstd data: {e}")))?;
    bounded(path, "zstd", limit, r)
}

/// Reads at most `limit + 1` bytes from a decompressor: more than `limit`
/// is an error (the chunk is larger than its metadata says).
fn bounded(path: &Path, what: &str, limit: u64, r: impl Read) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    out.try_reserve(limit.min(1 << 26) as usize)
        .map_err(|_| bad(path, format!("cannot allocate {limit} bytes for a chunk")))?;
    r.take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|e| bad(path, format!("corrupt {what} data: {e}")))?;
    if out.len() as u64 > limit {
        return Err(bad(
            path,
            format!("{what} data decompresses to more than the {limit} bytes its metadata allows (a compression bomb?)"),
        ));
    }
    Ok(out)
}

/// Decodes a Blosc (version 1 format) buffer: a 16-byte header, then either
/// the bytes themselves or blocks (each split in one stream per byte of the
/// type unless flagged otherwise) compressed by lz4, zstd or zlib, byte
/// shuffled or not.
fn blosc_decode(path: &Path, src: &[u8], limit: usize) -> Result<Vec<u8>> {
    let err = |m: String| bad(path, format!("Blosc data: {m}"));
    if src.len() < 16 {
        return Err(err("shorter than its 16-byte header".into()));
    }
    let word = |at: usize| -> Option<usize> {
        Some(u32::from_le_bytes(src.get(at..at + 4)?.try_into().ok()?) as usize)
    };
    let flags = src[2];
    let typesize = src[3].max(1) as usize;
    let nbytes = word(4).unwrap_or(0);
    let blocksize = word(8).unwrap_or(0);
    let cbytes = word(12).unwrap_or(0);
    if src[0] > 4 {
        return Err(err(format!("format version {} is not Blosc 1", src[0])));
    }
    if nbytes > limit {
        return Err(err(format!(
            "its header declares {nbytes} bytes, the chunk holds {limit} (a compression bomb?)"
        )));
    }
    if cbytes > src.len() {
        return Err(err(format!("truncated: {} of {cbytes} bytes", src.len())));
    }
    if flags & 0x2 != 0 {
        // Stored without compression.
        return src
            .get(16..16 + nbytes)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| err("truncated".into()));
    }
    if flags & 0x4 != 0 {
        return Err(err(
            "bit shuffle is not supported (byte shuffle or none)".into()
        ));
    }
    let shuffle = flags & 0x1 != 0 && typesize > 1;
    let dont_split = flags & 0x10 != 0;
    let compressor = flags >> 5;
    if nbytes == 0 {
        return Ok(Vec::new());
    }
    if blocksize == 0 {
        return Err(err("block size 0".into()));
    }
    let blocksize = blocksize.min(nbytes);
    let nblocks = nbytes.div_ceil(blocksize);
    if 16 + 4 * nblocks > src.len() {
        return Err(err(format!(
            "{nblocks} blocks do not fit {} bytes",
            src.len()
        )));
    }
    let mut out = vec![0u8; nbytes];
    let mut tmp = vec![0u8; blocksize];
    for b in 0..nblocks {
        let start = word(16 + 4 * b).unwrap_or(usize::MAX);
        let bsize = if b + 1 == nblocks {
            nbytes - b * blocksize
        } else {
            blocksize
        };
        let leftover = bsize < blocksize;
        let streams = if !dont_split && !leftover {
            typesize
        } else {
            1
        };
        let neblock = bsize / streams;
        if neblock * streams != bsize {
            return Err(err(format!(
                "block {b} does not split into {streams} streams"
            )));
        }
        let dst = if shuffle {
            &mut tmp[..bsize]
        } else {
            &mut out[b * blocksize..b * blocksize + bsize]
        };
        let mut pos = start;
        for s in 0..streams {
            let Some(cs) = src.get(pos..pos + 4) else {
                return Err(err(format!("block {b} starts past the end")));
            };
            let cs = i32::from_le_bytes(cs.try_into().unwrap());
            pos += 4;
            let part = &mut dst[s * neblock..(s + 1) * neblock];
            if cs < 0 {
                // Blosc 2 encodes a run of one byte as a negative size.
                part.fill((-cs) as u8);
                continue;
            }
            let cs = cs as usize;
            let Some(stream) = src.get(pos..pos + cs) else {
                return Err(err(format!("block {b} is truncated")));
            };
            pos += cs;
            if cs == neblock {
                part.copy_from_slice(stream);
                continue;
            }
            let got = match compressor {
                1 => lz4_flex::block::decompress_into(stream, part)
                    .map_err(|e| err(format!("corrupt lz4 block {b}: {e}")))?,
                3 => {
                    let v = bounded(
                        path,
                        "zlib",
                        neblock as u64,
                        flate2::read::ZlibDecoder::new(stream),
                    )?;
                    part[..v.len()].copy_from_slice(&v);
                    v.len()
                }
                4 => {
                    let v = zstd_decode(path, stream, neblock as u64)?;
                    part[..v.len()].copy_from_slice(&v);
                    v.len()
                }
                0 => {
                    return Err(err(
                        "the blosclz compressor is not supported (lz4, lz4hc, zstd, zlib are)"
                            .into(),
                    ))
                }
                2 => {
                    return Err(err(
                        "the snappy compressor is not supported (lz4, lz4hc, zstd, zlib are)"
                            .into(),
                    ))
                }
                c => return Err(err(format!("unknown compressor {c}"))),
            };
            if got != neblock {
                return Err(err(format!(
                    "block {b} decodes to {got} of {neblock} bytes"
                )));
            }
        }
        if shuffle {
            let n = bsize / typesize;
            let o = &mut out[b * blocksize..b * blocksize + bsize];
            for j in 0..typesize {
                for i in 0..n {
                    o[i * typesize + j] = tmp[j * n + i];
                }
            }
            let rest = n * typesize;
            o[rest..].copy_from_slice(&tmp[rest..bsize]);
        }
    }
    Ok(out)
}

// --------------------------------------------------------------- multiscales

/// An axis role in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    T,
    C,
    Z,
    Y,
    X,
}

struct Multiscale {
    axes: Vec<Role>,
    /// Each level's path and scale/translation (per axis).
    levels: Vec<(String, Vec<f64>, Vec<f64>)>,
    voxray_orientation: Option<Orientation>,
    /// Level 0's value range and threshold, where voxray wrote them.
    voxray_statistics: Option<((f64, f64), f64)>,
}

fn role_of(path: &Path, name: &str, ty: Option<&str>) -> Result<Role> {
    Ok(match (name.to_ascii_lowercase().as_str(), ty) {
        ("t" | "time", _) | (_, Some("time")) => Role::T,
        ("c" | "channel", _) | (_, Some("channel")) => Role::C,
        ("z", _) => Role::Z,
        ("y", _) => Role::Y,
        ("x", _) => Role::X,
        _ => {
            return Err(bad(
                path,
                format!("axis '{name}' is not one of t, c, z, y, x"),
            ))
        }
    })
}

fn transforms(path: &Path, v: Option<&Value>, n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut scale = vec![1.0; n];
    let mut translation = vec![0.0; n];
    for t in v
        .and_then(Value::as_array)
        .map(|a| a.as_slice())
        .unwrap_or(&[])
    {
        let kind = t.get("type").and_then(Value::as_str).unwrap_or("");
        let nums = |key: &str| -> Result<Vec<f64>> {
            let a = t
                .get(key)
                .and_then(Value::as_array)
                .ok_or_else(|| bad(path, format!("a {kind} transform has no '{key}' list")))?;
            if a.len() != n {
                return Err(bad(
                    path,
                    format!("a {kind} transform has {} values for {n} axes", a.len()),
                ));
            }
            a.iter()
                .map(|x| {
                    x.as_f64()
                        .ok_or_else(|| bad(path, format!("{kind} value {x} is not a number")))
                })
                .collect()
        };
        match kind {
            "scale" => {
                let s = nums("scale")?;
                for a in 0..n {
                    scale[a] *= s[a];
                    translation[a] *= s[a];
                }
            }
            "translation" => {
                let s = nums("translation")?;
                for a in 0..n {
                    translation[a] += s[a];
                }
            }
            "identity" => {}
            other => {
                return Err(bad(
                    path,
                    format!("coordinate transform '{other}' is not supported"),
                ))
            }
        }
    }
    Ok((scale, translation))
}

/// The first multiscale image of a group's attributes.
fn parse_multiscales(path: &Path, attrs: &Value) -> Result<Multiscale> {
    let ms = attrs
        .get("ome")
        .and_then(|o| o.get("multiscales"))
        .or_else(|| attrs.get("multiscales"))
        .and_then(Value::as_array)
        .and_then(|a| a.first())
        .ok_or_else(|| bad(path, "has no OME-Zarr 'multiscales' metadata"))?;
    let axes_v = ms.get("axes").and_then(Value::as_array);
    let axes: Vec<Role> = match axes_v {
        Some(a) => a
            .iter()
            .map(|ax| match ax {
                Value::String(s) => role_of(path, s, None),
                other => role_of(
                    path,
                    other.get("name").and_then(Value::as_str).unwrap_or(""),
                    other.get("type").and_then(Value::as_str),
                ),
            })
            .collect::<Result<_>>()?,
        // OME-Zarr 0.1/0.2: always 5-D t, c, z, y, x.
        None => vec![Role::T, Role::C, Role::Z, Role::Y, Role::X],
    };
    for r in [Role::T, Role::C, Role::Z, Role::Y, Role::X] {
        if axes.iter().filter(|&&a| a == r).count() > 1 {
            return Err(bad(path, format!("the axis {r:?} appears twice")));
        }
    }
    let n = axes.len();
    let (gs, gt) = transforms(path, ms.get("coordinateTransformations"), n)?;
    let datasets = ms
        .get("datasets")
        .and_then(Value::as_array)
        .filter(|d| !d.is_empty())
        .ok_or_else(|| bad(path, "multiscales has no datasets"))?;
    let mut levels = Vec::new();
    for d in datasets {
        let p = d
            .get("path")
            .and_then(Value::as_str)
            .ok_or_else(|| bad(path, "a dataset has no path"))?;
        if p.split('/').any(|c| c == ".." || c.is_empty()) || p.starts_with('/') {
            return Err(bad(
                path,
                format!("dataset path '{p}' leaves the image folder"),
            ));
        }
        let (s, t) = transforms(path, d.get("coordinateTransformations"), n)?;
        let scale: Vec<f64> = (0..n).map(|a| s[a] * gs[a]).collect();
        let translation: Vec<f64> = (0..n).map(|a| t[a] * gs[a] + gt[a]).collect();
        levels.push((p.to_string(), scale, translation));
    }
    let voxray_orientation = attrs
        .get("voxray")
        .and_then(|v| v.get("orientation"))
        .and_then(|o| {
            let f = |v: &Value| -> Option<[f64; 3]> {
                let a = v.as_array()?;
                Some([
                    a.first()?.as_f64()?,
                    a.get(1)?.as_f64()?,
                    a.get(2)?.as_f64()?,
                ])
            };
            let dirs = o.get("directions")?.as_array()?;
            Some(Orientation {
                origin: f(o.get("origin")?)?,
                directions: [f(dirs.first()?)?, f(dirs.get(1)?)?, f(dirs.get(2)?)?],
            })
        });
    let voxray_statistics = attrs
        .get("voxray")
        .and_then(|v| v.get("statistics"))
        .and_then(|st| {
            let r = st.get("value_range")?.as_array()?;
            let (lo, hi) = (r.first()?.as_f64()?, r.get(1)?.as_f64()?);
            let t = st.get("threshold")?.as_f64()?;
            (lo.is_finite() && hi.is_finite() && t.is_finite() && lo <= hi).then_some(((lo, hi), t))
        });
    Ok(Multiscale {
        axes,
        levels,
        voxray_orientation,
        voxray_statistics,
    })
}

/// The group's attributes (v2 `.zattrs` or v3 `zarr.json` attributes) and
/// whether it is v3; None when the folder is a plain array.
fn group_attrs(dir: &Path) -> Result<Option<(Value, bool)>> {
    let v3 = dir.join("zarr.json");
    if v3.is_file() {
        let j = read_json(&v3)?;
        return match j.get("node_type").and_then(Value::as_str) {
            Some("group") => Ok(Some((
                j.get("attributes").cloned().unwrap_or(json!({})),
                true,
            ))),
            Some("array") => Ok(None),
            _ => Err(bad(&v3, "is not a Zarr v3 group or array (no node_type)")),
        };
    }
    let zattrs = dir.join(".zattrs");
    if dir.join(".zarray").is_file() {
        return Ok(None);
    }
    if zattrs.is_file() {
        return Ok(Some((read_json(&zattrs)?, false)));
    }
    Err(bad(
        dir,
        "is not an OME-Zarr folder (no zarr.json, .zattrs or .zarray)",
    ))
}

fn array_meta_at(dir: &Path) -> Result<ArrayMeta> {
    let v3 = dir.join("zarr.json");
    let p = if v3.is_file() {
        v3
    } else {
        dir.join(".zarray")
    };
    let j = read_json(&p)?;
    parse_array_meta(&p, dir, &j)
}

/// The image's folder (a metadata file names its folder) and its name (the
/// folder's, without `.ome.zarr`).
fn folder_and_name(path: &Path) -> (PathBuf, String) {
    let dir = if path.is_file()
        && matches!(
            path.file_name().and_then(|n| n.to_str()),
            Some("zarr.json" | ".zattrs" | ".zgroup" | ".zarray")
        ) {
        path.parent().unwrap_or(Path::new(".")).to_path_buf()
    } else {
        path.to_path_buf()
    };
    let name = {
        let n = super::volume_name(&dir);
        n.strip_suffix(".ome").map(str::to_string).unwrap_or(n)
    };
    (dir, name)
}

/// Reads an OME-Zarr image folder (or a plain Zarr array of up to 3-D).
pub fn read(path: &Path, options: &ReadOptions, progress: Progress) -> Result<Volume> {
    let (dir, name) = folder_and_name(path);
    let Some((attrs, _v3)) = group_attrs(&dir)? else {
        // A plain array: its last three axes are z, y, x.
        let meta = array_meta_at(&dir)?;
        let n = meta.shape.len();
        if n > 3 {
            return Err(bad(
                &dir,
                format!("is a plain {n}-D Zarr array without OME metadata: voxray reads up to 3-D (z, y, x)"),
            ));
        }
        let axes: Vec<Role> = [Role::Z, Role::Y, Role::X][3 - n..].to_vec();
        let v = read_level(&dir, &name, &meta, &axes, &vec![1.0; n], options, progress)?;
        return Ok(v);
    };
    let ms = parse_multiscales(&dir, &attrs)?;
    let level = options.level.unwrap_or(0);
    if level >= ms.levels.len() {
        return Err(bad(
            &dir,
            format!(
                "has {} resolution level(s) (0 to {}): level {level} does not exist",
                ms.levels.len(),
                ms.levels.len() - 1
            ),
        ));
    }
    let (lpath, scale, translation) = &ms.levels[level];
    let ldir = lpath.split('/').fold(dir.clone(), |p, c| p.join(c));
    let meta = array_meta_at(&ldir)?;
    if meta.shape.len() != ms.axes.len() {
        return Err(bad(
            &ldir,
            format!(
                "has {} dimensions, the multiscales metadata names {} axes",
                meta.shape.len(),
                ms.axes.len()
            ),
        ));
    }
    if let Some(names) = &meta.dimension_names {
        let _ = names;
    }
    let mut v = read_level(&ldir, &name, &meta, &ms.axes, scale, options, progress)?;
    // Notes: the levels and what was read.
    let mut listing = Vec::new();
    for (i, (p, s, _)) in ms.levels.iter().enumerate() {
        let d = p.split('/').fold(dir.clone(), |q, c| q.join(c));
        let shape = match array_meta_at(&d) {
            Ok(m) => spatial_shape(&ms.axes, &m.shape),
            Err(_) => "unreadable".to_string(),
        };
        let sp = spatial_scale(&ms.axes, s);
        listing.push(format!("{i}: {shape} (spacing {sp})"));
    }
    v.notes.push((
        "levels".into(),
        format!(
            "{} resolution level(s); read level {level}. {}",
            ms.levels.len(),
            listing.join("; ")
        ),
    ));
    let count = |r: Role| ms.axes.iter().position(|&a| a == r).map(|a| meta.shape[a]);
    if let Some(c) = count(Role::C) {
        v.notes.push((
            "channels".into(),
            format!("{c}; read channel {}", options.channel.unwrap_or(0)),
        ));
    }
    if let Some(t) = count(Role::T) {
        v.notes.push((
            "time points".into(),
            format!("{t}; read time {}", options.time.unwrap_or(0)),
        ));
    }
    // Orientation: voxray's own attribute, moved to this level's first voxel.
    if let Some(o) = ms.voxray_orientation {
        let t0 = &ms.levels[0].2;
        let mut origin = o.origin;
        for (a, role) in ms.axes.iter().enumerate() {
            let k = match role {
                Role::X => 0,
                Role::Y => 1,
                Role::Z => 2,
                _ => continue,
            };
            let shift = translation[a] - t0[a];
            for (c, item) in origin.iter_mut().enumerate() {
                *item += shift * o.directions[k][c];
            }
        }
        v = v
            .with_orientation(Orientation {
                origin,
                directions: o.directions,
            })
            .map_err(|e| bad(&dir, e.to_string()))?;
    }
    Ok(v)
}

/// The decoded chunks a `ZarrImage` keeps (a brick's apron reaches into up
/// to 26 neighbouring chunks, which the neighbouring bricks read too).
const CHUNK_CACHE_BYTES: usize = 256 << 20;

/// Decoded chunks by file, the least recently used dropped past a byte budget.
#[derive(Debug)]
struct ChunkCache {
    budget: usize,
    inner: Mutex<ChunkLru>,
}

#[derive(Debug, Default)]
struct ChunkLru {
    chunks: std::collections::HashMap<PathBuf, (Arc<Vec<u8>>, u64)>,
    order: std::collections::BTreeMap<u64, PathBuf>,
    clock: u64,
    bytes: usize,
}

impl ChunkCache {
    fn new(budget: usize) -> ChunkCache {
        ChunkCache {
            budget,
            inner: Mutex::new(ChunkLru::default()),
        }
    }
    fn get(&self, path: &Path) -> Option<Arc<Vec<u8>>> {
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        c.clock += 1;
        let stamp = c.clock;
        let (chunk, old) = {
            let (chunk, s) = c.chunks.get_mut(path)?;
            (chunk.clone(), std::mem::replace(s, stamp))
        };
        c.order.remove(&old);
        c.order.insert(stamp, path.to_path_buf());
        Some(chunk)
    }
    fn put(&self, path: PathBuf, chunk: Arc<Vec<u8>>) {
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if c.chunks.contains_key(&path) {
            return;
        }
        c.clock += 1;
        let stamp = c.clock;
        c.bytes += chunk.len();
        c.order.insert(stamp, path.clone());
        c.chunks.insert(path, (chunk, stamp));
        while c.bytes > self.budget && c.chunks.len() > 1 {
            let Some((&oldest, _)) = c.order.iter().next() else {
                break;
            };
            if let Some(p) = c.order.remove(&oldest) {
                if let Some((old, _)) = c.chunks.remove(&p) {
                    c.bytes -= old.len();
                }
            }
        }
    }
}

/// One resolution level of an opened image: its array, and its grid in x,
/// y, z order.
#[derive(Clone, Debug)]
struct ImageLevel {
    dir: PathBuf,
    meta: ArrayMeta,
    dims: [usize; 3],
    spacing: [f64; 3],
    translation: [f64; 3],
}

/// An OME-Zarr image (or plain array) opened for reading boxes of voxels
/// from any of its levels, one chunk at a time: what the bricked renderers
/// read a volume bigger than memory through. One channel and time point
/// (`ReadOptions`'s), as [`read`] reads.
#[derive(Clone, Debug)]
pub struct ZarrImage {
    name: String,
    axes: Vec<Role>,
    levels: Vec<ImageLevel>,
    options: ReadOptions,
    statistics: Option<((f64, f64), f64)>,
    /// Level 0's placement in patient space (voxray's attribute), where stored.
    orientation: Option<Orientation>,
    /// Chunks decoded lately: neighbouring bricks share the chunks their
    /// aprons reach into.
    chunks: Arc<ChunkCache>,
}

impl ZarrImage {
    /// Opens the image at `path` (its folder, or a metadata file in it):
    /// reads every level's metadata, no voxels.
    pub fn open(path: &Path, options: &ReadOptions) -> Result<ZarrImage> {
        let (dir, name) = folder_and_name(path);
        let mut statistics = None;
        let mut orientation = None;
        let (axes, listed): (Vec<Role>, Vec<(PathBuf, Vec<f64>, Vec<f64>)>) = match group_attrs(
            &dir,
        )? {
            None => {
                let meta = array_meta_at(&dir)?;
                let n = meta.shape.len();
                if n > 3 {
                    return Err(bad(
                            &dir,
                            format!("is a plain {n}-D Zarr array without OME metadata: voxray reads up to 3-D (z, y, x)"),
                        ));
                }
                (
                    [Role::Z, Role::Y, Role::X][3 - n..].to_vec(),
                    vec![(dir.clone(), vec![1.0; n], vec![0.0; n])],
                )
            }
            Some((attrs, _)) => {
                let ms = parse_multiscales(&dir, &attrs)?;
                statistics = ms.voxray_statistics;
                orientation = ms.voxray_orientation;
                if let Some(o) = &orientation {
                    o.check(&dir.display().to_string())?;
                }
                let levels = ms
                    .levels
                    .iter()
                    .map(|(p, s, t)| {
                        (
                            p.split('/').fold(dir.clone(), |q, c| q.join(c)),
                            s.clone(),
                            t.clone(),
                        )
                    })
                    .collect();
                (ms.axes, levels)
            }
        };
        let pos = |r: Role| axes.iter().position(|&a| a == r);
        let mut levels = Vec::with_capacity(listed.len());
        for (ldir, scale, translation) in listed {
            let meta = array_meta_at(&ldir)?;
            if meta.shape.len() != axes.len() {
                return Err(bad(
                    &ldir,
                    format!(
                        "has {} dimensions, the multiscales metadata names {} axes",
                        meta.shape.len(),
                        axes.len()
                    ),
                ));
            }
            let along = |r: Role, v: &[f64], default: f64| pos(r).map(|a| v[a]).unwrap_or(default);
            let dims64 =
                [Role::X, Role::Y, Role::Z].map(|r| pos(r).map(|a| meta.shape[a]).unwrap_or(1));
            super::checked_sizes(&ldir, dims64, meta.dtype.size())?;
            let dims = dims64.map(|d| d as usize);
            crate::volume::check_dims(&ldir.display().to_string(), dims)?;
            let spacing = [Role::X, Role::Y, Role::Z].map(|r| along(r, &scale, 1.0).abs());
            if let Some(p) = crate::volume::spacing_problem(spacing) {
                return Err(bad(&ldir, format!("its scale transform gives {p}")));
            }
            let translation = [Role::X, Role::Y, Role::Z].map(|r| along(r, &translation, 0.0));
            if let Some(first) = levels.first() {
                let first: &ImageLevel = first;
                if meta.dtype != first.meta.dtype {
                    return Err(bad(&ldir, "holds another voxel type than level 0"));
                }
            }
            levels.push(ImageLevel {
                dir: ldir,
                meta,
                dims,
                spacing,
                translation,
            });
        }
        let image = ZarrImage {
            name,
            axes,
            levels,
            options: options.clone(),
            statistics,
            orientation,
            chunks: Arc::new(ChunkCache::new(CHUNK_CACHE_BYTES)),
        };
        // The channel and time point exist: said when the image is opened,
        // not at its first read.
        for (r, pick, what) in [
            (Role::C, options.channel.unwrap_or(0), "channel"),
            (Role::T, options.time.unwrap_or(0), "time point"),
        ] {
            match image.axes.iter().position(|&a| a == r) {
                Some(a) if pick as u64 >= image.levels[0].meta.shape[a] => {
                    return Err(bad(
                        &dir,
                        format!(
                            "has {} {what}(s): {what} {pick} does not exist",
                            image.levels[0].meta.shape[a]
                        ),
                    ))
                }
                None if pick > 0 => {
                    return Err(bad(
                        &dir,
                        format!("has no {what} axis: {what} {pick} does not exist"),
                    ))
                }
                _ => {}
            }
        }
        Ok(image)
    }

    /// The image's name (its folder's, without `.ome.zarr`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Level 0's placement in patient space, where voxray stored it.
    pub fn orientation(&self) -> Option<Orientation> {
        self.orientation
    }
    /// The voxel type.
    pub fn scalar_type(&self) -> ScalarType {
        self.levels[0].meta.dtype
    }
    /// Level 0's value range and Otsu threshold, where the file has them
    /// (voxray writes them).
    pub fn statistics(&self) -> Option<((f64, f64), f64)> {
        self.statistics
    }
    /// How many resolution levels it has (level 0 the finest).
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }
    /// Level `l`'s voxels per axis (x, y, z).
    pub fn dims(&self, l: usize) -> [usize; 3] {
        self.levels[l].dims
    }
    /// Level `l`'s voxel spacing (x, y, z).
    pub fn spacing(&self, l: usize) -> [f64; 3] {
        self.levels[l].spacing
    }
    /// Where level `l`'s first voxel lies (its translation, x, y, z).
    pub fn translation(&self, l: usize) -> [f64; 3] {
        self.levels[l].translation
    }
    /// Level `l`'s chunk shape along x, y and z (a shard's inner chunks
    /// where sharded; 1 along an axis the image lacks).
    pub fn chunk_shape(&self, l: usize) -> [usize; 3] {
        let meta = &self.levels[l].meta;
        let chunks = meta.shard.as_ref().map_or(&meta.chunks, |s| &s.inner);
        [Role::X, Role::Y, Role::Z].map(|r| {
            self.axes
                .iter()
                .position(|&a| a == r)
                .and_then(|i| chunks.get(i))
                .map_or(1, |&c| c as usize)
        })
    }
    /// The voxels `origin .. origin + dims` of level `l`, which must lie inside it.
    pub fn read_box(&self, l: usize, origin: [usize; 3], dims: [usize; 3]) -> Result<VoxelData> {
        let level = self.levels.get(l).ok_or_else(|| {
            bad(
                &self.levels[0].dir,
                format!(
                    "has {} level(s): level {l} does not exist",
                    self.levels.len()
                ),
            )
        })?;
        let bytes = read_region(
            &level.dir,
            &level.meta,
            &self.axes,
            origin.map(|v| v as u64),
            dims.map(|v| v as u64),
            &self.options,
            &|_, _| {},
            Some(&self.chunks),
        )?;
        Ok(VoxelData::from_byte_vec(
            level.meta.dtype,
            bytes,
            level.meta.big_endian,
        ))
    }
}

fn spatial_shape(axes: &[Role], shape: &[u64]) -> String {
    let get = |r: Role| {
        axes.iter()
            .position(|&a| a == r)
            .map(|a| shape[a])
            .unwrap_or(1)
    };
    format!("{}×{}×{}", get(Role::X), get(Role::Y), get(Role::Z))
}

fn spatial_scale(axes: &[Role], s: &[f64]) -> String {
    let get = |r: Role| {
        axes.iter()
            .position(|&a| a == r)
            .map(|a| s[a])
            .unwrap_or(1.0)
    };
    format!("{}×{}×{}", get(Role::X), get(Role::Y), get(Role::Z))
}

/// Reads one channel and time point of a level into a volume.
fn read_level(
    dir: &Path,
    name: &str,
    meta: &ArrayMeta,
    axes: &[Role],
    scale: &[f64],
    options: &ReadOptions,
    progress: Progress,
) -> Result<Volume> {
    let pos = |r: Role| axes.iter().position(|&a| a == r);
    let size = |r: Role| pos(r).map(|a| meta.shape[a]).unwrap_or(1);
    let dims = [size(Role::X), size(Role::Y), size(Role::Z)];
    let spacing =
        [Role::X, Role::Y, Role::Z].map(|r| pos(r).map(|a| scale[a].abs()).unwrap_or(1.0));
    if let Some(p) = crate::volume::spacing_problem(spacing) {
        return Err(bad(dir, format!("its scale transform gives {p}")));
    }
    let out = read_region(dir, meta, axes, [0; 3], dims, options, progress, None)?;
    let data = VoxelData::from_byte_vec(meta.dtype, out, meta.big_endian);
    let [x, y, z] = dims.map(|d| d as usize);
    Volume::new(name, [x, y, z], spacing, data).map_err(|e| bad(dir, e.to_string()))
}

/// The bytes (the array's own order) of one channel and time point of an
/// array over the box of voxels `origin .. origin + dims` (x, y, z), which
/// must lie inside it: only the chunks that meet the box are read.
#[allow(clippy::too_many_arguments)]
fn read_region(
    dir: &Path,
    meta: &ArrayMeta,
    axes: &[Role],
    origin: [u64; 3],
    dims: [u64; 3],
    options: &ReadOptions,
    progress: Progress,
    cache: Option<&ChunkCache>,
) -> Result<Vec<u8>> {
    let n = axes.len();
    let pos = |r: Role| axes.iter().position(|&a| a == r);
    // The region read: one index on t and c, the box on z, y, x.
    let mut lo = vec![0u64; n];
    let mut hi = meta.shape.clone();
    for (k, r) in [Role::X, Role::Y, Role::Z].into_iter().enumerate() {
        let (a, b) = (origin[k], origin[k].checked_add(dims[k]));
        let limit = pos(r).map(|a| meta.shape[a]).unwrap_or(1);
        if b.is_none_or(|b| b > limit) || dims[k] == 0 {
            return Err(bad(
                dir,
                format!(
                    "a region of {dims:?} voxels at {origin:?} does not lie inside the array (shape {:?})",
                    meta.shape
                ),
            ));
        }
        if let Some(ax) = pos(r) {
            lo[ax] = a;
            hi[ax] = a + dims[k];
        }
    }
    for (r, pick, what) in [
        (Role::C, options.channel.unwrap_or(0), "channel"),
        (Role::T, options.time.unwrap_or(0), "time point"),
    ] {
        if let Some(a) = pos(r) {
            if pick as u64 >= meta.shape[a] {
                return Err(bad(
                    dir,
                    format!(
                        "has {} {what}(s): {what} {pick} does not exist",
                        meta.shape[a]
                    ),
                ));
            }
            lo[a] = pick as u64;
            hi[a] = pick as u64 + 1;
        } else if pick > 0 {
            return Err(bad(
                dir,
                format!("has no {what} axis: {what} {pick} does not exist"),
            ));
        }
    }
    let esize = meta.dtype.size();
    let (count, bytes) = super::checked_sizes(dir, dims, esize)?;
    // The chunks the region touches.
    let clo: Vec<u64> = (0..n).map(|a| lo[a] / meta.chunks[a]).collect();
    let chi: Vec<u64> = (0..n).map(|a| hi[a].div_ceil(meta.chunks[a])).collect();
    let nchunks = (0..n).try_fold(1u64, |acc, a| acc.checked_mul(chi[a] - clo[a]));
    let nchunks = match nchunks {
        Some(c) if c <= MAX_CHUNKS => c,
        _ => {
            return Err(bad(
                dir,
                format!(
                    "the image spans more than {MAX_CHUNKS} chunks (shape {:?}, chunks {:?})",
                    meta.shape, meta.chunks
                ),
            ))
        }
    };
    let mut out: Vec<u8> = Vec::new();
    out.try_reserve_exact(bytes).map_err(|_| {
        bad(
            dir,
            format!("cannot allocate {bytes} bytes for {count} voxels"),
        )
    })?;
    crate::mem::advise_huge(&mut out);
    if meta.fill.iter().all(|&b| b == 0) {
        out.resize(bytes, 0);
    } else {
        for _ in 0..count {
            out.extend_from_slice(&meta.fill);
        }
    }
    // Each output axis's stride, per array axis (0 for t and c).
    let stride: Vec<usize> = axes
        .iter()
        .map(|r| match r {
            Role::X => 1,
            Role::Y => dims[0] as usize,
            Role::Z => (dims[0] * dims[1]) as usize,
            _ => 0,
        })
        .collect();
    let chunk_list: Vec<Vec<u64>> = {
        let mut v = Vec::with_capacity(nchunks as usize);
        let mut idx = clo.clone();
        'all: loop {
            v.push(idx.clone());
            let mut a = n;
            loop {
                if a == 0 {
                    break 'all;
                }
                a -= 1;
                idx[a] += 1;
                if idx[a] < chi[a] {
                    break;
                }
                idx[a] = clo[a];
            }
        }
        v
    };
    progress(0, nchunks);
    let mut done = 0u64;
    // Chunks are copied with the inner chunks' shape when the array is sharded.
    let inner = meta.inner();
    let chunk_meta = inner.as_ref().unwrap_or(meta);
    // A shard file also holds its index: 16 bytes per inner chunk.
    let index_bytes = match &inner {
        Some(i) => {
            (0..n)
                .map(|a| meta.chunks[a] / i.chunks[a])
                .product::<u64>()
                .saturating_mul(16)
                + 4
        }
        None => 0,
    };
    // Does an inner chunk meet the region?
    let wanted = |idx: &[u64]| {
        (0..n).all(|a| {
            let c = chunk_meta.chunks[a];
            idx[a] * c < hi[a] && (idx[a] + 1) * c > lo[a]
        })
    };
    for batch in chunk_list.chunks(64) {
        let decoded: Vec<Result<Vec<(Vec<u64>, Arc<Vec<u8>>)>>> = batch
            .par_iter()
            .map(|idx| -> Result<Vec<(Vec<u64>, Arc<Vec<u8>>)>> {
                let p = meta.chunk_path(idx);
                if let Some(hit) = cache.and_then(|c| c.get(&p)) {
                    return Ok(vec![(idx.clone(), hit)]);
                }
                let Ok(m) = std::fs::metadata(&p) else {
                    return Ok(Vec::new()); // a missing chunk holds the fill value
                };
                if !m.is_file() {
                    return Err(bad(&p, "is not a chunk file"));
                }
                let limit = meta.chunk_bytes() + meta.chunk_bytes() / 8 + (1 << 16) + index_bytes;
                if m.len() > limit {
                    return Err(bad(
                        &p,
                        format!(
                            "is {} bytes, more than a chunk of {} bytes can take",
                            m.len(),
                            meta.chunk_bytes()
                        ),
                    ));
                }
                let (f, len) = super::open_regular(&p)?;
                let mut stored = Vec::with_capacity(len as usize);
                f.take(len)
                    .read_to_end(&mut stored)
                    .map_err(|e| Error::io(&p, e))?;
                if meta.shard.is_some() {
                    Ok(decode_shard(&p, meta, idx, &stored, &wanted)?
                        .into_iter()
                        .map(|(i, c)| (i, Arc::new(c)))
                        .collect())
                } else {
                    let chunk = Arc::new(decode_chunk(&p, meta, &stored)?);
                    if let Some(c) = cache {
                        c.put(p, chunk.clone());
                    }
                    Ok(vec![(idx.clone(), chunk)])
                }
            })
            .collect();
        for r in decoded {
            for (idx, chunk) in r? {
                copy_chunk(chunk_meta, &idx, &chunk, &lo, &hi, &stride, &mut out);
            }
            done += 1;
        }
        progress(done, nchunks);
    }
    Ok(out)
}

/// Copies the part of chunk `idx` inside [lo, hi) into the output.
fn copy_chunk(
    meta: &ArrayMeta,
    idx: &[u64],
    chunk: &[u8],
    lo: &[u64],
    hi: &[u64],
    stride: &[usize],
    out: &mut [u8],
) {
    let n = idx.len();
    let es = meta.dtype.size();
    let start: Vec<u64> = (0..n)
        .map(|a| (idx[a] * meta.chunks[a]).max(lo[a]))
        .collect();
    let end: Vec<u64> = (0..n)
        .map(|a| ((idx[a] + 1) * meta.chunks[a]).min(hi[a]))
        .collect();
    if (0..n).any(|a| start[a] >= end[a]) {
        return;
    }
    // Strides inside the chunk (C order).
    let mut cstride = vec![1usize; n];
    for a in (0..n.saturating_sub(1)).rev() {
        cstride[a] = cstride[a + 1] * meta.chunks[a + 1] as usize;
    }
    let last = n - 1;
    let run = (end[last] - start[last]) as usize;
    let contiguous = stride[last] == 1;
    let mut g = start.clone();
    loop {
        let mut ci = 0usize;
        let mut oi = 0usize;
        for a in 0..n {
            ci += (g[a] - idx[a] * meta.chunks[a]) as usize * cstride[a];
            oi += (g[a] - lo[a]) as usize * stride[a];
        }
        if contiguous {
            out[oi * es..(oi + run) * es].copy_from_slice(&chunk[ci * es..(ci + run) * es]);
        } else {
            for r in 0..run {
                let (c, o) = (ci + r * cstride[last], oi + r * stride[last]);
                out[o * es..(o + 1) * es].copy_from_slice(&chunk[c * es..(c + 1) * es]);
            }
        }
        // Next row: advance every axis but the last.
        let mut a = last;
        loop {
            if a == 0 {
                return;
            }
            a -= 1;
            g[a] += 1;
            if g[a] < end[a] {
                break;
            }
            g[a] = start[a];
        }
    }
}

/// The fuzzer's entry point: a little-endian u16 length, that many bytes of
/// metadata JSON, then one chunk (see [`fuzz_meta_and_chunk`]).
pub fn fuzz_input(data: &[u8]) -> Result<usize> {
    if data.len() < 2 {
        return Err(bad(Path::new("<fuzz>"), "too short"));
    }
    let n = (u16::from_le_bytes([data[0], data[1]]) as usize).min(data.len() - 2);
    let (meta, chunk) = data[2..].split_at(n);
    fuzz_meta_and_chunk(meta, chunk)
}

/// Parses array metadata and decodes one chunk with it, in memory. Also
/// parses the JSON as group attributes (multiscales).
pub fn fuzz_meta_and_chunk(meta_json: &[u8], chunk: &[u8]) -> Result<usize> {
    let path = Path::new("<fuzz>");
    let meta: Value =
        serde_json::from_slice(meta_json).map_err(|e| bad(path, format!("not JSON: {e}")))?;
    let _ = parse_multiscales(path, &meta);
    let am = parse_array_meta(path, path, &meta)?;
    if am.shard.is_some() {
        let zero = vec![0u64; am.chunks.len()];
        return Ok(decode_shard(path, &am, &zero, chunk, &|_| true)?.len());
    }
    let decoded = decode_chunk(path, &am, chunk)?;
    Ok(decoded.len())
}

/// The fuzzer's entry point for reading a box of voxels (what the bricked
/// renderers read through, `ZarrImage::read_box`): a little-endian u16
/// length, that many bytes of `.zarray` JSON, six little-endian u16s (the
/// box's origin and size, x, y, z), then the bytes of chunk 0. They are
/// written into a folder of this process's own and read back as a plain
/// array, so the metadata's shape and chunks, the box's bounds and the chunk's
/// decoding all meet arbitrary input.
pub fn fuzz_region(data: &[u8]) -> Result<usize> {
    let path = Path::new("<fuzz>");
    if data.len() < 14 {
        return Err(bad(path, "too short"));
    }
    let n = (u16::from_le_bytes([data[0], data[1]]) as usize).min(data.len() - 14);
    let (meta, rest) = data[2..].split_at(n);
    let (region, chunk) = rest.split_at(12);
    let v: Vec<usize> = region
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]) as usize)
        .collect();
    let dir = std::env::temp_dir().join(format!("voxray-fuzz-region-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    std::fs::write(dir.join(".zarray"), meta).map_err(|e| Error::io(&dir, e))?;
    let parsed = ZarrImage::open(&dir, &ReadOptions::default());
    let out = parsed.and_then(|image| {
        let first = image.levels[0]
            .meta
            .chunk_path(&vec![0; image.levels[0].meta.shape.len()]);
        if let Some(parent) = first.parent() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        std::fs::write(&first, chunk).map_err(|e| Error::io(&first, e))?;
        // At most 32³ voxels a box (and so as many chunks): enough to cross chunks.
        let size = [v[3], v[4], v[5]].map(|s| s.clamp(1, 32));
        image.read_box(0, [v[0], v[1], v[2]], size).map(|d| d.len())
    });
    let _ = std::fs::remove_dir_all(&dir);
    out
}

// ------------------------------------------------------------------ writer

/// How [`write`] compresses chunks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Compression {
    /// Plain zstd frames (numcodecs' `zstd`).
    Zstd,
    /// Blosc with zstd inside and byte shuffle (ome-zarr-py's default codec).
    Blosc,
    /// Uncompressed chunks.
    None,
}

/// Options of [`write`].
#[derive(Clone, Copy, Debug)]
pub struct WriteOptions {
    /// Chunk edge in voxels (chunks are `chunk`³, clipped to the volume).
    pub chunk: usize,
    /// How chunks are compressed (default zstd).
    pub compression: Compression,
    /// Levels are added while the longest axis is longer than this.
    pub coarsest: usize,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            chunk: 64,
            compression: Compression::Zstd,
            coarsest: 64,
        }
    }
}

fn dtype_name(ty: ScalarType) -> &'static str {
    match ty {
        ScalarType::I8 => "|i1",
        ScalarType::U8 => "|u1",
        ScalarType::I16 => "<i2",
        ScalarType::U16 => "<u2",
        ScalarType::I32 => "<i4",
        ScalarType::U32 => "<u4",
        ScalarType::F32 => "<f4",
        ScalarType::F64 => "<f8",
    }
}

fn zstd_compress(data: &[u8]) -> Vec<u8> {
    ruzstd::encoding::compress_to_vec(data, ruzstd::encoding::CompressionLevel::Fastest)
}

/// One Blosc 1 buffer: a single block, byte-shuffled, zstd inside (or
/// stored when that does not shrink it).
fn blosc_compress(data: &[u8], typesize: usize) -> Vec<u8> {
    let n = data.len();
    let mut shuffled = vec![0u8; n];
    let count = n / typesize;
    for i in 0..count {
        for j in 0..typesize {
            shuffled[j * count + i] = data[i * typesize + j];
        }
    }
    shuffled[count * typesize..].copy_from_slice(&data[count * typesize..]);
    let z = zstd_compress(&shuffled);
    let header = |flags: u8, cbytes: usize| {
        let mut h = vec![2u8, 1, flags, typesize as u8];
        h.extend_from_slice(&(n as u32).to_le_bytes());
        h.extend_from_slice(&(n as u32).to_le_bytes());
        h.extend_from_slice(&(cbytes as u32).to_le_bytes());
        h
    };
    if z.len() + 8 >= n {
        let mut out = header(0x2 | 0x1 | 0x10, 16 + n);
        out.extend_from_slice(data);
        return out;
    }
    // flags: byte shuffle, don't split, compressor zstd (4 << 5).
    let mut out = header(0x1 | 0x10 | (4 << 5), 16 + 4 + 4 + z.len());
    out.extend_from_slice(&20u32.to_le_bytes());
    out.extend_from_slice(&(z.len() as u32).to_le_bytes());
    out.extend_from_slice(&z);
    out
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

fn write_json(path: &Path, v: &Value) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(|e| bad(path, e.to_string()))?;
    write_file(path, text.as_bytes())
}

/// Writes a volume as an OME-Zarr 0.4 image (Zarr v2) in the folder `path`
/// (created; an existing folder must be empty or an earlier Zarr image).
pub fn write(path: impl AsRef<Path>, volume: &Volume, options: &WriteOptions) -> Result<()> {
    let path = path.as_ref();
    prepare_folder(path, options)?;
    let mut levels = vec![volume.clone()];
    while levels
        .last()
        .unwrap()
        .dims
        .iter()
        .copied()
        .max()
        .unwrap_or(1)
        > options.coarsest.max(1)
    {
        let next = levels.last().unwrap().halved()?;
        if next.dims == levels.last().unwrap().dims {
            break;
        }
        levels.push(next);
    }
    for (l, v) in levels.iter().enumerate() {
        write_ranges(path, l, &crate::blocks::Ranges::of_volume(v)?)?;
        let dir = path.join(l.to_string());
        let chunks = write_array_meta(&dir, v.dims, v.scalar_type(), options)?;
        let bytes = v.data.to_le_bytes();
        let cz = (0..v.dims[2].div_ceil(chunks[0])).collect::<Vec<_>>();
        write_chunks(
            &dir,
            v.dims,
            chunks,
            v.scalar_type().size(),
            options,
            0,
            &bytes,
            &cz,
        )?;
    }
    let spacings: Vec<[f64; 3]> = levels.iter().map(|v| v.spacing).collect();
    write_group(
        path,
        &volume.name,
        &spacings,
        (volume.value_range(), volume.threshold()),
        volume.orientation,
    )
}

/// Writes an 8-bit volume of `dims` voxels that need not fit in memory as
/// an OME-Zarr 0.4 image, the same files [`write`] writes for that volume:
/// `plane(z, out)` fills plane z (x fastest, `dims[0] × dims[1]` bytes), asked
/// for once each, in order. Each level holds one chunk-deep slab of planes
/// at a time; the pyramid's planes are averaged as their pairs arrive (as
/// `Volume::halved` averages), and level 0's statistics counted on the way.
/// `progress(done, total)` in planes of level 0.
pub fn write_planes(
    path: impl AsRef<Path>,
    name: &str,
    dims: [usize; 3],
    spacing: [f64; 3],
    options: &WriteOptions,
    plane: &mut dyn FnMut(usize, &mut [u8]) -> Result<()>,
    progress: Progress,
) -> Result<()> {
    write_planes_of::<u8>(
        path.as_ref(),
        name,
        dims,
        spacing,
        None,
        options,
        plane,
        progress,
    )
}

/// [`write_planes`] for voxels of any type `T`, with an orientation. For
/// 32-bit and float types every plane is asked for twice, in order (the
/// statistics' second pass: the histogram over the value range found in the
/// first); 8- and 16-bit types once.
#[allow(clippy::too_many_arguments)]
pub fn write_planes_of<T: crate::volume::Pixel>(
    path: &Path,
    name: &str,
    dims: [usize; 3],
    spacing: [f64; 3],
    orientation: Option<Orientation>,
    options: &WriteOptions,
    plane: &mut dyn FnMut(usize, &mut [T]) -> Result<()>,
    progress: Progress,
) -> Result<()> {
    crate::volume::check_dims(&path.display().to_string(), dims)?;
    if let Some(p) = crate::volume::spacing_problem(spacing) {
        return Err(bad(path, p));
    }
    prepare_folder(path, options)?;
    // The levels' grids, as `write` makes them.
    let half = |n: usize| if n > 1 { n.div_ceil(2) } else { 1 };
    let mut grids = vec![(dims, spacing)];
    while grids.last().unwrap().0.iter().copied().max().unwrap_or(1) > options.coarsest.max(1) {
        let (d, s) = *grids.last().unwrap();
        let next = d.map(half);
        if next == d {
            break;
        }
        grids.push((
            next,
            [0, 1, 2].map(|a| if d[a] > 1 { s[a] * 2.0 } else { s[a] }),
        ));
    }
    struct Level<T> {
        dir: PathBuf,
        dims: [usize; 3],
        chunks: [usize; 3],
        /// The planes of the chunk row being filled (little-endian bytes), and how many there are.
        slab: Vec<u8>,
        held: usize,
        /// A plane waiting for the next one, to average into the next level.
        pending: Option<Vec<T>>,
        ranges: crate::blocks::RangeBuilder,
    }
    let es = T::TYPE.size();
    let mut levels = Vec::with_capacity(grids.len());
    for (l, (d, _)) in grids.iter().enumerate() {
        let dir = path.join(l.to_string());
        let chunks = write_array_meta(&dir, *d, T::TYPE, options)?;
        levels.push(Level::<T> {
            dir,
            dims: *d,
            chunks,
            slab: Vec::with_capacity(chunks[0] * d[0] * d[1] * es),
            held: 0,
            pending: None,
            ranges: crate::blocks::RangeBuilder::new(*d),
        });
    }
    // Plane `z` of level `l` arrives: into its slab (written when full), and
    // averaged with its pair into level l + 1.
    fn arrive<T: crate::volume::Pixel>(
        levels: &mut [Level<T>],
        l: usize,
        z: usize,
        data: &[T],
        options: &WriteOptions,
    ) -> Result<()> {
        let lv = &mut levels[l];
        lv.ranges.plane(data)?;
        for &v in data {
            v.write_le(&mut lv.slab);
        }
        lv.held += 1;
        if lv.held == lv.chunks[0] || z + 1 == lv.dims[2] {
            let cz = z / lv.chunks[0];
            write_chunks(
                &lv.dir,
                lv.dims,
                lv.chunks,
                T::TYPE.size(),
                options,
                cz * lv.chunks[0],
                &lv.slab,
                &[cz],
            )?;
            lv.held = 0;
            lv.slab.clear();
        }
        if l + 1 == levels.len() {
            return Ok(());
        }
        let (fine, nz) = (levels[l].dims, levels[l].dims[2]);
        // Pairs of planes (one, at an odd end; every plane when z does not halve).
        let pair = if nz == 1 {
            Some((data.to_vec(), None))
        } else if z % 2 == 0 && z + 1 < nz {
            levels[l].pending = Some(data.to_vec());
            None
        } else if z % 2 == 0 {
            Some((data.to_vec(), None))
        } else {
            Some((
                levels[l].pending.take().expect("the even plane came first"),
                Some(data.to_vec()),
            ))
        };
        let Some((a, b)) = pair else { return Ok(()) };
        let out = halve_planes(&a, b.as_deref(), [fine[0], fine[1]]);
        let cz = if nz == 1 { z } else { z / 2 };
        arrive(levels, l + 1, cz, &out, options)
    }
    let mut stats = crate::volume::StatsBuilder::new(T::TYPE);
    let mut buf = vec![T::from_mean(0.0); dims[0] * dims[1]];
    progress(0, dims[2] as u64);
    for z in 0..dims[2] {
        plane(z, &mut buf)?;
        stats.add(&buf);
        arrive(&mut levels, 0, z, &buf, options)?;
        progress(z as u64 + 1, dims[2] as u64);
    }
    if stats.needs_second_pass() {
        stats.first_pass_done();
        for z in 0..dims[2] {
            plane(z, &mut buf)?;
            stats.add(&buf);
        }
    }
    for (l, lv) in levels.into_iter().enumerate() {
        write_ranges(path, l, &lv.ranges.finish()?)?;
    }
    let spacings: Vec<[f64; 3]> = grids.iter().map(|g| g.1).collect();
    write_group(path, name, &spacings, stats.finish(), orientation)
}

/// The plane of the next level made from planes `a` and `b` (b absent at an
/// odd end, or where z does not halve) of a level whose planes are
/// `fine[0] × fine[1]`: 2×2×2 averages, as `Volume::halved` makes them (the
/// same sums in the same order, so the same bytes).
pub fn halve_planes<T: crate::volume::Pixel>(a: &[T], b: Option<&[T]>, fine: [usize; 2]) -> Vec<T> {
    let half = |n: usize| if n > 1 { n.div_ceil(2) } else { 1 };
    let coarse = [half(fine[0]), half(fine[1])];
    let (fx, fy) = (
        if fine[0] > 1 { 2 } else { 1 },
        if fine[1] > 1 { 2 } else { 1 },
    );
    let mut out = Vec::with_capacity(coarse[0] * coarse[1]);
    let nx = fine[0];
    for j in 0..coarse[1] {
        // The fine rows averaged into row j (one at an odd edge or a 1-voxel axis).
        let y0 = j * fy;
        let y1 = (y0 + fy).min(fine[1]);
        let rows: Vec<&[T]> = std::iter::once(a)
            .chain(b)
            .flat_map(|p| (y0..y1).map(move |y| &p[nx * y..nx * (y + 1)]))
            .collect();
        let mut start = 0;
        if fx == 2 && rows.len() >= 2 {
            // Whole 2×2(×2) blocks in one pass, summed in the general loop's order.
            let four = |r: &[&[T]], x: usize| {
                r[0][x].to_f64() + r[0][x + 1].to_f64() + r[1][x].to_f64() + r[1][x + 1].to_f64()
            };
            if rows.len() == 4 {
                for i in 0..nx / 2 {
                    let x = 2 * i;
                    let sum = four(&rows[..2], x)
                        + rows[2][x].to_f64()
                        + rows[2][x + 1].to_f64()
                        + rows[3][x].to_f64()
                        + rows[3][x + 1].to_f64();
                    out.push(T::from_mean(sum / 8.0));
                }
                start = nx / 2;
            } else if rows.len() == 2 {
                for i in 0..nx / 2 {
                    out.push(T::from_mean(four(&rows, 2 * i) / 4.0));
                }
                start = nx / 2;
            }
        }
        for i in start..coarse[0] {
            let x0 = i * fx;
            let x1 = (x0 + fx).min(nx);
            // Plane by plane, row by row, x fastest: `Volume::halved`'s order of the sum.
            let mut sum = 0f64;
            for r in &rows {
                for v in &r[x0..x1] {
                    sum += v.to_f64();
                }
            }
            let count = rows.len() * (x1 - x0);
            out.push(T::from_mean(sum / count.max(1) as f64));
        }
    }
    out
}

/// An empty folder at `path` for an image (an earlier Zarr image there is replaced).
fn prepare_folder(path: &Path, options: &WriteOptions) -> Result<()> {
    if options.chunk == 0 {
        return Err(bad(path, "chunk size must be positive"));
    }
    if path.exists() {
        let empty = std::fs::read_dir(path)
            .map_err(|e| Error::io(path, e))?
            .next()
            .is_none();
        if !empty && !path.join(".zattrs").exists() && !path.join(".zgroup").exists() {
            return Err(bad(
                path,
                "exists and is not an empty folder or a Zarr image: not overwritten",
            ));
        }
        if !empty {
            std::fs::remove_dir_all(path).map_err(|e| Error::io(path, e))?;
        }
    }
    std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))
}

/// A level's folder and `.zarray`; its chunk shape (z, y, x).
fn write_array_meta(
    dir: &Path,
    dims: [usize; 3],
    ty: ScalarType,
    options: &WriteOptions,
) -> Result<[usize; 3]> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let [nx, ny, nz] = dims;
    let c = options.chunk;
    let chunks = [c.min(nz), c.min(ny), c.min(nx)];
    let compressor = match options.compression {
        Compression::Zstd => json!({"id": "zstd", "level": 1, "checksum": false}),
        Compression::Blosc => {
            json!({"id": "blosc", "cname": "zstd", "clevel": 1, "shuffle": 1, "blocksize": 0})
        }
        Compression::None => Value::Null,
    };
    write_json(
        &dir.join(".zarray"),
        &json!({
            "zarr_format": 2,
            "shape": [nz, ny, nx],
            "chunks": chunks,
            "dtype": dtype_name(ty),
            "compressor": compressor,
            "fill_value": 0,
            "order": "C",
            "filters": null,
            "dimension_separator": "/",
        }),
    )?;
    Ok(chunks)
}

/// The chunks of the chunk rows `rows` (along z) of a level of `dims`,
/// from `bytes`: its planes from plane `z0` on, little-endian, x fastest.
#[allow(clippy::too_many_arguments)]
fn write_chunks(
    dir: &Path,
    dims: [usize; 3],
    chunks: [usize; 3],
    es: usize,
    options: &WriteOptions,
    z0: usize,
    bytes: &[u8],
    rows: &[usize],
) -> Result<()> {
    let [nx, ny, nz] = dims;
    let grid = [ny.div_ceil(chunks[1]), nx.div_ceil(chunks[2])];
    let mut jobs = Vec::new();
    for &cz in rows {
        for cy in 0..grid[0] {
            for cx in 0..grid[1] {
                jobs.push([cz, cy, cx]);
            }
        }
    }
    jobs.par_iter().try_for_each(|&[cz, cy, cx]| -> Result<()> {
        // A full chunk, padded with the fill value (0) past the edges.
        let mut chunk = vec![0u8; chunks[0] * chunks[1] * chunks[2] * es];
        for z in 0..chunks[0] {
            let gz = cz * chunks[0] + z;
            if gz >= nz {
                break;
            }
            for y in 0..chunks[1] {
                let gy = cy * chunks[1] + y;
                if gy >= ny {
                    break;
                }
                let gx0 = cx * chunks[2];
                let run = chunks[2].min(nx - gx0);
                let src = (gx0 + nx * (gy + ny * (gz - z0))) * es;
                let dst = (chunks[2] * (y + chunks[1] * z)) * es;
                chunk[dst..dst + run * es].copy_from_slice(&bytes[src..src + run * es]);
            }
        }
        let stored = match options.compression {
            Compression::Zstd => zstd_compress(&chunk),
            Compression::Blosc => blosc_compress(&chunk, es),
            Compression::None => chunk,
        };
        let cdir = dir.join(cz.to_string()).join(cy.to_string());
        std::fs::create_dir_all(&cdir).map_err(|e| Error::io(&cdir, e))?;
        write_file(&cdir.join(cx.to_string()), &stored)
    })
}

/// The group's `.zgroup` and `.zattrs`: the multiscales of the levels (their
/// spacings, level 0's first), level 0's statistics, the orientation.
fn write_group(
    path: &Path,
    name: &str,
    spacings: &[[f64; 3]],
    statistics: ((f64, f64), f64),
    orientation: Option<Orientation>,
) -> Result<()> {
    let origin = orientation.map(|o| o.origin).unwrap_or([0.0; 3]);
    let s0 = spacings[0];
    let datasets: Vec<Value> = spacings
        .iter()
        .enumerate()
        .map(|(l, sp)| {
            // Level l's voxel (0,0,0) sits at the centre of the level-0 voxels it averages.
            let f = [0, 1, 2].map(|a| sp[a] / s0[a]);
            let t = [0, 1, 2].map(|a| origin[a] + (f[a] - 1.0) / 2.0 * s0[a]);
            json!({
                "path": l.to_string(),
                "coordinateTransformations": [
                    {"type": "scale", "scale": [sp[2], sp[1], sp[0]]},
                    {"type": "translation", "translation": [t[2], t[1], t[0]]},
                ],
            })
        })
        .collect();
    write_json(&path.join(".zgroup"), &json!({"zarr_format": 2}))?;
    let mut attrs = json!({
        "multiscales": [{
            "version": "0.4",
            "name": name,
            "axes": [
                {"name": "z", "type": "space"},
                {"name": "y", "type": "space"},
                {"name": "x", "type": "space"},
            ],
            "datasets": datasets,
            "type": "mean",
            "metadata": {"method": "voxray: 2×2×2 mean", "version": env!("CARGO_PKG_VERSION")},
        }],
    });
    // Level 0's statistics, which the defaults (window, threshold) come
    // from: a bricked reader then need not read level 0 whole to find them.
    let ((lo, hi), threshold) = statistics;
    attrs["voxray"] = json!({
        "statistics": {"value_range": [lo, hi], "threshold": threshold},
    });
    if let Some(o) = orientation {
        attrs["voxray"]["orientation"] =
            json!({"origin": o.origin, "directions": o.directions, "space": "LPS"});
    }
    write_json(&path.join(".zattrs"), &attrs)
}
