//! A raw volume on disk as a brick source: an uncompressed NRRD, NIfTI or
//! MetaImage file's voxels memory-mapped and read a box at a time in place
//! (`formats::raw_layout` says where they lie), so a volume larger than
//! memory is never read whole. Its coarser levels are built once, in one
//! pass over the file (2×2×2 averages, `Volume::halved`'s bytes), into the
//! cache folder (`cache::entry("pyramid", ..)`: an OME-Zarr image of
//! levels 1 and up, every level's value ranges, level 0's statistics) and
//! read from there by later runs.

use crate::blocks::{RangeBuilder, Ranges};
use crate::bricks::{pyramid, BrickSource, Level, RangeStore};
use crate::error::{Error, Result};
use crate::formats::{zarr, Progress, RawLayout, ReadOptions};
use crate::volume::{Pixel, ScalarType, StatsBuilder, VoxelData};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `$body` with the type alias `$T` naming the voxel type of `$scalar`.
macro_rules! for_type {
    ($scalar:expr, $T:ident => $body:expr) => {
        match $scalar {
            ScalarType::I8 => {
                type $T = i8;
                $body
            }
            ScalarType::U8 => {
                type $T = u8;
                $body
            }
            ScalarType::I16 => {
                type $T = i16;
                $body
            }
            ScalarType::U16 => {
                type $T = u16;
                $body
            }
            ScalarType::I32 => {
                type $T = i32;
                $body
            }
            ScalarType::U32 => {
                type $T = u32;
                $body
            }
            ScalarType::F32 => {
                type $T = f32;
                $body
            }
            ScalarType::F64 => {
                type $T = f64;
                $body
            }
        }
    };
}

/// See the module docs.
pub struct MappedSource {
    layout: RawLayout,
    map: memmap2::Mmap,
    levels: Vec<Level>,
    /// Levels 1 and up: its level k is level k + 1.
    pyramid: Option<zarr::ZarrImage>,
    statistics: ((f64, f64), f64),
    ranges: RangeStore,
    entry: PathBuf,
}

/// The file in a pyramid entry that says it is complete.
const DONE: &str = "done";

impl MappedSource {
    /// The source of `path` if its voxels lie raw (`formats::raw_layout`),
    /// with levels down to `coarsest` voxels along the longest axis; None
    /// for any other file. The first open of a file builds its pyramid
    /// (`progress(done, total)` in planes of level 0); later ones reuse it.
    pub fn open(
        path: &Path,
        options: &ReadOptions,
        coarsest: usize,
        progress: Progress,
    ) -> Result<Option<MappedSource>> {
        let Some((layout, map)) = map_raw(path, options)? else {
            return Ok(None);
        };
        let mut levels = pyramid(
            Level {
                dims: layout.dims,
                spacing: layout.spacing,
                offset: [0.0; 3],
            },
            coarsest,
        );
        let entry = crate::cache::entry("pyramid", path, &layout.data).ok_or_else(|| {
            Error::file(
                path,
                "has no cache folder for its pyramid (set VOXRAY_CACHE_DIR)",
            )
        })?;
        let key = levels_key(&layout, &levels);
        let complete = std::fs::read(entry.join(DONE)).ok().as_deref() == Some(&key[..]);
        // A complete entry that does not load (a file in it deleted or
        // damaged) is built again: it is derived data.
        let loaded = match complete.then(|| load_entry(&entry, &levels, layout.scalar_type)) {
            Some(Ok(l)) => l,
            _ => {
                for_type!(layout.scalar_type, T => build::<T>(&layout, &map, &levels, coarsest, &entry, progress)?);
                load_entry(&entry, &levels, layout.scalar_type)?
            }
        };
        let (statistics, pyramid, matching) = loaded;
        levels.truncate(1 + matching);
        let ranges = RangeStore::new(&levels, Some(entry.clone()), Some(entry.clone()));
        Ok(Some(MappedSource {
            layout,
            map,
            levels,
            pyramid,
            statistics,
            ranges,
            entry,
        }))
    }

    /// The cache folder holding its pyramid.
    pub fn pyramid_folder(&self) -> &Path {
        &self.entry
    }

    /// Level 0's planes `z0 .. z0 + n` (x fastest), read in place: what a
    /// streaming conversion reads.
    pub fn planes(&self, z0: usize, n: usize) -> Result<VoxelData> {
        let [nx, ny, _] = self.layout.dims;
        self.read_box(0, [0, 0, z0], [nx, ny, n])
    }
}

/// The raw layout of `path` and its data file mapped, checked to hold the
/// voxels; None when the file's voxels do not lie raw.
fn map_raw(path: &Path, options: &ReadOptions) -> Result<Option<(RawLayout, memmap2::Mmap)>> {
    let Some(layout) = crate::formats::raw_layout(path, options)? else {
        return Ok(None);
    };
    crate::volume::check_dims(&path.display().to_string(), layout.dims)?;
    let file = std::fs::File::open(&layout.data).map_err(|e| Error::io(&layout.data, e))?;
    // SAFETY: the map is only read. Another program truncating or
    // rewriting the file while it is open is outside what voxray can
    // guard against (as for every memory-mapped reader).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(&layout.data, e))?;
    let bytes = layout.dims.iter().product::<usize>() * layout.scalar_type.size();
    if (map.len() as u64) < layout.offset + bytes as u64 {
        return Err(Error::file(
            &layout.data,
            "is shorter than its voxels (it changed while open?)",
        ));
    }
    Ok(Some((layout, map)))
}

/// `voxray convert IN OUT.ome.zarr` for a raw file: its planes read in
/// place and streamed into the OME-Zarr writer (`zarr::write_planes_of`),
/// so a volume larger than memory converts; the same bytes as reading it
/// whole and writing that. False (nothing written) when `path`'s voxels do
/// not lie raw.
pub fn convert_to_zarr(
    path: &Path,
    options: &ReadOptions,
    out: &Path,
    write: &zarr::WriteOptions,
    progress: Progress,
) -> Result<bool> {
    let Some((layout, map)) = map_raw(path, options)? else {
        return Ok(false);
    };
    // Planes are read in order, once each (twice for wide types' statistics).
    let _ = map.advise(memmap2::Advice::Sequential);
    fn stream<T: Pixel>(
        layout: &RawLayout,
        map: &memmap2::Mmap,
        out: &Path,
        write: &zarr::WriteOptions,
        progress: Progress,
    ) -> Result<()> {
        zarr::write_planes_of::<T>(
            out,
            &layout.name,
            layout.dims,
            layout.spacing,
            layout.orientation,
            write,
            &mut |z, plane| {
                plane.copy_from_slice(&plane_of::<T>(layout, map, z));
                release_before(layout, map, z);
                Ok(())
            },
            progress,
        )
    }
    for_type!(layout.scalar_type, T => stream::<T>(&layout, &map, out, write, progress)?);
    Ok(true)
}

/// A complete entry's statistics and pyramid, and how many of `levels`
/// past level 0 the pyramid holds (all of them, unless it was built with
/// other levels).
fn load_entry(
    entry: &Path,
    levels: &[Level],
    scalar: ScalarType,
) -> Result<(((f64, f64), f64), Option<zarr::ZarrImage>, usize)> {
    let stats_path = entry.join("statistics.json");
    let text = std::fs::read_to_string(&stats_path).map_err(|e| Error::io(&stats_path, e))?;
    let statistics = parse_statistics(&text).ok_or_else(|| {
        Error::file(
            &stats_path,
            "is not voxray's statistics (delete the folder to build it again)",
        )
    })?;
    if levels.len() < 2 {
        return Ok((statistics, None, 0));
    }
    let z = zarr::ZarrImage::open(&entry.join("pyramid.ome.zarr"), &ReadOptions::default())?;
    let matching = (1..levels.len())
        .take_while(|&k| {
            k - 1 < z.level_count() && z.dims(k - 1) == levels[k].dims && z.scalar_type() == scalar
        })
        .count();
    Ok((statistics, Some(z), matching))
}

/// What says a pyramid entry is complete, and for which voxels: the
/// levels, and how level 0 lies in the file (a header edited to another
/// type or offset over the same data file is built again).
fn levels_key(layout: &RawLayout, levels: &[Level]) -> Vec<u8> {
    format!(
        "{:?} at {} {}\n{:?}\n",
        layout.scalar_type,
        layout.offset,
        if layout.big_endian {
            "big-endian"
        } else {
            "little-endian"
        },
        levels.iter().map(|l| l.dims).collect::<Vec<_>>()
    )
    .into_bytes()
}

fn parse_statistics(text: &str) -> Option<((f64, f64), f64)> {
    let v: serde_json::Value = serde_json::from_str(text).ok()?;
    let r = v.get("value_range")?.as_array()?;
    Some((
        (r.first()?.as_f64()?, r.get(1)?.as_f64()?),
        v.get("threshold")?.as_f64()?,
    ))
}

/// Lets the kernel drop the map's pages of level 0's planes before `z` (a
/// pass over the file reads each plane once): the process then holds a few
/// planes of the file, not all of it, and its memory is what it computes.
fn release_before(layout: &RawLayout, map: &memmap2::Mmap, z: usize) {
    // 64 KiB: a multiple of every page size voxray runs on.
    const ALIGN: usize = 1 << 16;
    let [nx, ny, _] = layout.dims;
    let end = layout.offset as usize + z * nx * ny * layout.scalar_type.size();
    let end = end / ALIGN * ALIGN;
    if end > 0 {
        // SAFETY: the map is a read-only mapping of a file; dropping its pages
        // makes the next read of them fetch the same bytes from the file again
        // (no reference sees other contents). Errors only mean the pages stay.
        let _ = unsafe { map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, 0, end) };
    }
}

/// Plane `z` of level 0, typed (the file's byte order undone).
fn plane_of<T: Pixel>(layout: &RawLayout, map: &[u8], z: usize) -> Vec<T> {
    let [nx, ny, _] = layout.dims;
    let es = T::TYPE.size();
    let start = layout.offset as usize + z * nx * ny * es;
    convert(&map[start..start + nx * ny * es], es, layout.big_endian)
}

fn convert<T: Pixel>(bytes: &[u8], es: usize, big_endian: bool) -> Vec<T> {
    if big_endian && es > 1 {
        let mut b = [0u8; 8];
        bytes
            .chunks_exact(es)
            .map(|c| {
                for (i, &x) in c.iter().rev().enumerate() {
                    b[i] = x;
                }
                T::from_le(&b[..es])
            })
            .collect()
    } else {
        bytes.chunks_exact(es).map(T::from_le).collect()
    }
}

/// Builds the pyramid entry: one pass over level 0's planes (two for wide
/// types' statistics), each pair averaged into level 1, which the streaming
/// OME-Zarr writer takes down the levels; written to a folder beside the
/// entry and renamed into place when complete.
fn build<T: Pixel>(
    layout: &RawLayout,
    mmap: &memmap2::Mmap,
    levels: &[Level],
    coarsest: usize,
    entry: &Path,
    progress: Progress,
) -> Result<()> {
    let map: &[u8] = mmap;
    let part = entry.with_extension(format!("part{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&part);
    std::fs::create_dir_all(&part).map_err(|e| {
        Error::file(&part, format!("cannot be made in the cache folder ({e}): set VOXRAY_CACHE_DIR to a writable folder"))
    })?;
    let [nx, ny, nz] = layout.dims;
    // Level 0's ranges and statistics, from each plane the first time it is read.
    struct Feed {
        fed: usize,
        ranges: RangeBuilder,
        stats: StatsBuilder,
    }
    impl Feed {
        fn plane<T: Pixel>(
            &mut self,
            z: usize,
            p: &[T],
            nz: usize,
            progress: Progress,
        ) -> Result<()> {
            if z == self.fed {
                let (ranges, stats) = (&mut self.ranges, &mut self.stats);
                let (r, ()) = rayon::join(|| ranges.plane(p), || stats.add(p));
                r?;
                self.fed += 1;
                progress(self.fed as u64, nz as u64);
            }
            Ok(())
        }
    }
    let mut feed = Feed {
        fed: 0,
        ranges: RangeBuilder::new(layout.dims),
        stats: StatsBuilder::new(T::TYPE),
    };
    if levels.len() > 1 {
        let l1 = levels[1];
        let options = zarr::WriteOptions {
            coarsest,
            ..zarr::WriteOptions::default()
        };
        zarr::write_planes_of::<T>(
            &part.join("pyramid.ome.zarr"),
            &layout.name,
            l1.dims,
            l1.spacing,
            layout.orientation,
            &options,
            &mut |z1, out| {
                let (a, b) = if nz > 1 {
                    (2 * z1, (2 * z1 + 1 < nz).then_some(2 * z1 + 1))
                } else {
                    (z1, None)
                };
                let pa = plane_of::<T>(layout, map, a);
                let pb = b.map(|b| plane_of::<T>(layout, map, b));
                // Level 0's ranges and statistics beside the halving (two cores or more).
                let (fed, half) = rayon::join(
                    || -> Result<()> {
                        feed.plane(a, &pa, nz, progress)?;
                        if let (Some(b), Some(p)) = (b, &pb) {
                            feed.plane(b, p, nz, progress)?;
                        }
                        Ok(())
                    },
                    || zarr::halve_planes(&pa, pb.as_deref(), [nx, ny]),
                );
                fed?;
                out.copy_from_slice(&half);
                release_before(layout, mmap, a);
                Ok(())
            },
            &|_, _| {},
        )?;
    }
    for z in feed.fed..nz {
        let p = plane_of::<T>(layout, map, z);
        feed.plane(z, &p, nz, progress)?;
        release_before(layout, mmap, z);
    }
    let Feed {
        ranges, mut stats, ..
    } = feed;
    if stats.needs_second_pass() {
        stats.first_pass_done();
        for z in 0..nz {
            stats.add(&plane_of::<T>(layout, map, z));
            release_before(layout, mmap, z);
        }
    }
    let write = |name: &str, bytes: &[u8]| {
        let p = part.join(name);
        std::fs::write(&p, bytes).map_err(|e| Error::io(&p, e))
    };
    write("0.ranges", &ranges.finish()?.to_bytes())?;
    for k in 1..levels.len() {
        let from = part
            .join("pyramid.ome.zarr")
            .join(zarr::RANGES_DIR)
            .join(format!("{}.ranges", k - 1));
        if let Ok(b) = std::fs::read(&from) {
            write(&format!("{k}.ranges"), &b)?;
        }
    }
    let ((lo, hi), t) = stats.finish();
    write(
        "statistics.json",
        serde_json::json!({"value_range": [lo, hi], "threshold": t})
            .to_string()
            .as_bytes(),
    )?;
    write(DONE, &levels_key(layout, levels))?;
    // Into place; a run that finished first has put an equal one there.
    let _ = std::fs::remove_dir_all(entry);
    if let Some(parent) = entry.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    if std::fs::rename(&part, entry).is_err() {
        let _ = std::fs::remove_dir_all(&part);
    }
    Ok(())
}

impl BrickSource for MappedSource {
    fn name(&self) -> &str {
        &self.layout.name
    }
    fn scalar_type(&self) -> ScalarType {
        self.layout.scalar_type
    }
    fn levels(&self) -> &[Level] {
        &self.levels
    }
    fn read_box(&self, level: usize, origin: [usize; 3], dims: [usize; 3]) -> Result<VoxelData> {
        let l = self
            .levels
            .get(level)
            .ok_or_else(|| Error::invalid(format!("{}: no level {level}", self.layout.name)))?;
        if (0..3).any(|a| origin[a] + dims[a] > l.dims[a]) {
            return Err(Error::invalid(format!(
                "{}: a box of {dims:?} voxels at {origin:?} does not lie inside level {level} ({:?})",
                self.layout.name, l.dims
            )));
        }
        if level > 0 {
            let z = self
                .pyramid
                .as_ref()
                .expect("levels past 0 come from the pyramid");
            return z.read_box(level - 1, origin, dims);
        }
        fn rows<T: Pixel>(s: &MappedSource, o: [usize; 3], d: [usize; 3]) -> VoxelData {
            let [nx, ny, _] = s.layout.dims;
            let es = T::TYPE.size();
            let mut out: Vec<T> = Vec::with_capacity(d[0] * d[1] * d[2]);
            for z in o[2]..o[2] + d[2] {
                for y in o[1]..o[1] + d[1] {
                    let start = s.layout.offset as usize + ((z * ny + y) * nx + o[0]) * es;
                    out.extend(convert::<T>(
                        &s.map[start..start + d[0] * es],
                        es,
                        s.layout.big_endian,
                    ));
                }
            }
            T::into_data(out)
        }
        Ok(for_type!(self.layout.scalar_type, T => rows::<T>(self, origin, dims)))
    }
    fn statistics(&self) -> Option<((f64, f64), f64)> {
        Some(self.statistics)
    }
    fn orientation(&self) -> Option<crate::volume::Orientation> {
        self.layout.orientation
    }
    fn ranges(&self, level: usize) -> Option<Arc<Ranges>> {
        self.ranges.get(level)
    }
    fn keep_ranges(&self, level: usize, ranges: Arc<Ranges>) {
        self.ranges.keep(level, ranges)
    }
}

/// The fuzzer's entry point: the first byte picks how the rest is named
/// (`.nrrd`, `.nii`, `.mha`), which is written into a folder of this
/// process's own, its raw layout worked out and checked against its length,
/// and every plane of level 0 read through the map: no header can make it
/// read past the file or allocate more than the file's voxels.
pub fn fuzz_mapped(data: &[u8]) -> Result<usize> {
    let Some((&pick, rest)) = data.split_first() else {
        return Ok(0);
    };
    let ext = ["nrrd", "nii", "mha"][pick as usize % 3];
    let dir = std::env::temp_dir().join(format!("voxray-fuzz-mapped-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let path = dir.join(format!("input.{ext}"));
    let read = || -> Result<usize> {
        std::fs::write(&path, rest).map_err(|e| Error::io(&path, e))?;
        let Some((layout, map)) = map_raw(&path, &ReadOptions::default())? else {
            return Ok(0);
        };
        fn planes<T: Pixel>(layout: &RawLayout, map: &[u8]) -> usize {
            (0..layout.dims[2])
                .map(|z| plane_of::<T>(layout, map, z).len())
                .sum()
        }
        Ok(for_type!(layout.scalar_type, T => planes::<T>(&layout, &map)))
    };
    let out = read();
    // The folder goes with the input (the map is dropped by then).
    let _ = std::fs::remove_dir_all(&dir);
    out
}
