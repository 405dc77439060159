//! The cache folder: what voxray derives from a file once and keeps for the
//! next run (its pyramid, its bricks' value ranges), under
//! `$VOXRAY_CACHE_DIR`, else `$XDG_CACHE_HOME/voxray`, else
//! `~/.cache/voxray`, else the temporary folder's `voxray-cache`. Each file gets a folder named by a hash of its
//! canonical path, length and modification time, so an edited file is
//! derived again. Deleting the folder is always safe.

use std::path::{Path, PathBuf};

/// The cache folder, if one can be named (it is made when first written).
pub fn dir() -> Option<PathBuf> {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    env("VOXRAY_CACHE_DIR")
        .or_else(|| env("XDG_CACHE_HOME").map(|p| p.join("voxray")))
        .or_else(|| env("HOME").map(|p| p.join(".cache").join("voxray")))
        .or_else(|| Some(std::env::temp_dir().join("voxray-cache")))
}

/// FNV-1a, 64 bits: a stable name for a key (no dependency, same on every run).
pub fn fnv64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The folder for what is derived from `path` under `kind` ("ranges",
/// "pyramid"), keyed by `stamp` (the file whose length and modification
/// time say whether it changed: the data file itself, or a folder's
/// metadata file). None when there is no cache folder or `stamp` cannot
/// be read.
pub fn entry(kind: &str, path: &Path, stamp: &Path) -> Option<PathBuf> {
    let base = dir()?;
    let canon = std::fs::canonicalize(path).ok()?;
    let meta = std::fs::metadata(stamp).ok()?;
    let mtime = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let key = format!("{}\n{}\n{}", canon.display(), meta.len(), mtime);
    let stem = path
        .file_name()
        .map(|n| {
            n.to_string_lossy().replace(
                |c: char| !c.is_ascii_alphanumeric() && c != '.' && c != '-' && c != '_',
                "_",
            )
        })
        .unwrap_or_default();
    Some(
        base.join(kind)
            .join(format!("{stem}-{:016x}", fnv64(key.as_bytes()))),
    )
}

/// Writes `bytes` to `path` through a temporary file renamed into place, so
/// that a reader never sees half a file (two runs writing race harmlessly).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
