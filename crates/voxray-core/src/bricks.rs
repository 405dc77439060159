//! Bricks: a volume read in fixed-size cubes of cells, from any level of a
//! resolution pyramid, through a cache with a memory budget. What lets the
//! renderers draw a volume bigger than memory, or than one texture.
//!
//! **Grid.** Level `l`'s cells (the cubes between eight voxel centres) are cut
//! into bricks of `edge`³ cells (`BRICK`, 64, by default; any multiple of the
//! skipping blocks' 8). A brick stores its cells' corners plus an apron of
//! one voxel each way (`APRON_LO`, `APRON_HI`), `edge + 3` voxels a side (a
//! brick at a low face of the volume starts at its first voxel instead).
//! Trilinear sampling reads the cell's eight corners, and the gradient the
//! neighbouring cells on each side, so a sample whose cell lies in a brick
//! reads only that brick, and a bricked renderer gives the dense renderer's
//! bytes; the skipping blocks' ranges (their cells and a one-voxel apron) are
//! made from the bricks too. Apron voxels past the volume's faces repeat the face (the
//! samplers clamp there and never read them).
//!
//! **Levels.** Level 0 is the volume; level `l + 1` halves every axis of more
//! than one voxel (`Volume::halved`: 2×2×2 averages), doubling its spacing and
//! placing its first voxel at the centre of the two it averages (OME-Zarr's
//! convention, which `formats::zarr::write` writes). `Level::offset` is that
//! position in level 0's world frame.
//!
//! **Sources and cache.** A `BrickSource` reads boxes of voxels from a level:
//! a dense volume in memory (`VolumeSource`, which builds its coarser levels
//! when first asked), or an OME-Zarr image on disk (`ZarrSource`, only the
//! chunks a brick meets). `BrickCache` keeps the bricks last used within a
//! byte budget and drops the least recently used past it.

use crate::blocks::{Blocks, Ranges};
use crate::error::{Error, Result};
use crate::volume::{Scalar, ScalarType, Volume, VoxelData};
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, OnceLock};

/// Cells per brick edge, by default.
pub const BRICK: usize = 64;
/// Voxels a brick stores below its first cell along each axis.
pub const APRON_LO: usize = 1;
/// Voxels a brick stores past its last cell's upper corner along each axis.
pub const APRON_HI: usize = 1;

/// One level of a pyramid: its grid and where it lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Level {
    /// Voxels per axis.
    pub dims: [usize; 3],
    /// Voxel spacing per axis (world units).
    pub spacing: [f64; 3],
    /// Where voxel (0, 0, 0) lies in level 0's world frame (0 for level 0).
    pub offset: [f64; 3],
}

impl Level {
    /// Level 0 of a volume.
    pub fn of(volume: &Volume) -> Level {
        Level {
            dims: volume.dims,
            spacing: volume.spacing,
            offset: [0.0; 3],
        }
    }
    /// The next coarser level (`Volume::halved`'s grid).
    pub fn halved(&self) -> Level {
        let mut next = *self;
        for a in 0..3 {
            if self.dims[a] > 1 {
                next.dims[a] = self.dims[a].div_ceil(2);
                next.spacing[a] = self.spacing[a] * 2.0;
                next.offset[a] = self.offset[a] + 0.5 * self.spacing[a];
            }
        }
        next
    }
    /// The smallest spacing: the length of one unit step at this level.
    pub fn unit(&self) -> f64 {
        self.spacing.iter().copied().fold(f64::INFINITY, f64::min)
    }
    /// The box from its first to its last voxel centre (`Volume::box_size`):
    /// level 0's is the box every level's rays are cast through.
    pub fn box_size(&self) -> crate::Vec3 {
        let s = [0, 1, 2].map(|a| ((self.dims[a] - 1) as f64 * self.spacing[a]) as f32);
        crate::Vec3::new(s[0], s[1], s[2])
    }
    /// `spacing` as a `Vec3` (f32).
    pub fn spacing_vec(&self) -> crate::Vec3 {
        let s = self.spacing.map(|v| v as f32);
        crate::Vec3::new(s[0], s[1], s[2])
    }
    /// `offset` as a `Vec3` (f32).
    pub fn offset_vec(&self) -> crate::Vec3 {
        let o = self.offset.map(|v| v as f32);
        crate::Vec3::new(o[0], o[1], o[2])
    }
    /// Voxels in the level.
    pub fn voxels(&self) -> u64 {
        self.dims.iter().map(|&d| d as u64).product()
    }
}

/// Level 0 and the coarser levels below it, halving until the longest axis
/// is at most `coarsest` voxels (or an axis would fall below the 2 voxels a
/// renderer needs).
pub fn pyramid(level0: Level, coarsest: usize) -> Vec<Level> {
    let mut levels = vec![level0];
    loop {
        let last = *levels.last().unwrap();
        if last.dims.iter().copied().max().unwrap_or(1) <= coarsest.max(2) {
            return levels;
        }
        let next = last.halved();
        if next.dims == last.dims || next.dims.iter().any(|&d| d < 2) {
            return levels;
        }
        levels.push(next);
    }
}

/// The bricks of one level: `edge`³ cells each, `count` per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BrickGrid {
    /// The level's voxels per axis.
    pub dims: [usize; 3],
    /// Cells per brick edge.
    pub edge: usize,
    /// Bricks per axis.
    pub count: [usize; 3],
}

impl BrickGrid {
    /// Errors unless every axis has 2 or more voxels and `edge` is a
    /// multiple of the skipping blocks' edge from 8 to 1024.
    pub fn new(dims: [usize; 3], edge: usize) -> Result<BrickGrid> {
        let block = crate::blocks::BLOCK;
        if edge < block || edge > 1024 || edge % block != 0 {
            return Err(Error::invalid(format!(
                "brick size {edge}: it must be a multiple of {block} from {block} to 1024"
            )));
        }
        if dims.iter().any(|&d| d < 2) {
            return Err(Error::invalid(format!(
                "cannot cut {}×{}×{} voxels into bricks: each axis needs at least 2",
                dims[0], dims[1], dims[2]
            )));
        }
        Ok(BrickGrid {
            dims,
            edge,
            count: dims.map(|d| (d - 1).div_ceil(edge)),
        })
    }
    /// Voxels a brick stores per axis: its cells' voxels and the apron.
    pub fn side(&self) -> usize {
        self.edge + APRON_LO + APRON_HI + 1
    }
    /// Voxels a brick stores.
    pub fn stored(&self) -> usize {
        self.side().pow(3)
    }
    /// How many bricks there are.
    pub fn len(&self) -> usize {
        self.count[0] * self.count[1] * self.count[2]
    }
    /// Whether there are none (never, for a grid `new` accepted).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The linear index of brick `b` (x fastest).
    pub fn id(&self, b: [usize; 3]) -> usize {
        b[0] + self.count[0] * (b[1] + self.count[1] * b[2])
    }
    /// The brick coordinates of linear index `id`.
    pub fn coords(&self, id: usize) -> [usize; 3] {
        [
            id % self.count[0],
            id / self.count[0] % self.count[1],
            id / (self.count[0] * self.count[1]),
        ]
    }
    /// The level voxel stored first by brick `b`: one before its first cell,
    /// except at the volume's low faces, where no cell before the first is
    /// ever read (the gradient there is one-sided). Never negative, so that a
    /// point less its brick's origin is exact in f32 (the wide samplers rely
    /// on it).
    pub fn origin(&self, b: [usize; 3]) -> [i64; 3] {
        b.map(|c| ((c * self.edge) as i64 - APRON_LO as i64).max(0))
    }
}

/// One brick's voxels (`BrickGrid::side`³, x fastest) and their range.
#[derive(Debug)]
pub struct Brick {
    /// The stored voxels: the cells', the apron's, faces repeated past the volume.
    pub data: VoxelData,
    /// The smallest and largest value it stores.
    pub range: (f64, f64),
}

impl Brick {
    /// The memory it holds.
    pub fn bytes(&self) -> usize {
        self.data.len() * self.data.scalar_type().size()
    }
}

/// Reads boxes of voxels from the levels of a volume.
pub trait BrickSource: Send + Sync {
    /// The volume's name.
    fn name(&self) -> &str;
    /// The voxel type (the same at every level).
    fn scalar_type(&self) -> ScalarType;
    /// The levels, finest first.
    fn levels(&self) -> &[Level];
    /// The voxels `origin .. origin + dims` of level `level` (inside it), x fastest.
    fn read_box(&self, level: usize, origin: [usize; 3], dims: [usize; 3]) -> Result<VoxelData>;
    /// A whole level as a dense volume, read through `read_box` (for the
    /// small coarse levels: statistics, previews).
    fn read_level(&self, level: usize) -> Result<Volume> {
        let l = self.levels()[level];
        let data = self.read_box(level, [0; 3], l.dims)?;
        Volume::new(self.name(), l.dims, l.spacing, data)
    }
    /// Level 0 in memory, where the source holds it.
    fn dense(&self) -> Option<&Volume> {
        None
    }
    /// Level 0's placement in patient space, where the file gives it.
    fn orientation(&self) -> Option<crate::volume::Orientation> {
        self.dense().and_then(|v| v.orientation)
    }
    /// Level 0's value range and Otsu threshold (`Volume::value_range`,
    /// `Volume::threshold`) where known without reading it whole.
    fn statistics(&self) -> Option<((f64, f64), f64)> {
        self.dense().map(|v| (v.value_range(), v.threshold()))
    }
    /// Level `level`'s value ranges by group of blocks where known without
    /// reading its bricks: stored with the file, or kept from an earlier
    /// frame or run (`keep_ranges`). With them a frame reads only the bricks
    /// its settings can need.
    fn ranges(&self, level: usize) -> Option<Arc<Ranges>> {
        let _ = level;
        None
    }
    /// Keeps the ranges a frame found by reading level `level` whole (in
    /// memory, and in the cache folder where the source has one).
    fn keep_ranges(&self, level: usize, ranges: Arc<Ranges>) {
        let _ = (level, ranges);
    }
}

/// Where a source finds its levels' value ranges: in memory once known,
/// else `<level>.ranges` in the file's own folder of them (written with the
/// file, `formats::zarr::RANGES_DIR`), else in its cache folder entry. A
/// file there that does not parse is passed over (ranges are derived data:
/// the level is then read whole and its ranges written again).
pub struct RangeStore {
    dims: Vec<[usize; 3]>,
    held: Vec<OnceLock<Arc<Ranges>>>,
    stored: Option<std::path::PathBuf>,
    cache: Option<std::path::PathBuf>,
}

impl RangeStore {
    /// For `levels`, with the file's folder of ranges and the cache entry (either may be absent).
    pub fn new(
        levels: &[Level],
        stored: Option<std::path::PathBuf>,
        cache: Option<std::path::PathBuf>,
    ) -> RangeStore {
        RangeStore {
            dims: levels.iter().map(|l| l.dims).collect(),
            held: levels.iter().map(|_| OnceLock::new()).collect(),
            stored,
            cache,
        }
    }
    /// Level `level`'s ranges, if known.
    pub fn get(&self, level: usize) -> Option<Arc<Ranges>> {
        let slot = self.held.get(level)?;
        if let Some(r) = slot.get() {
            return Some(r.clone());
        }
        let name = format!("{level}.ranges");
        let found = [&self.stored, &self.cache]
            .into_iter()
            .flatten()
            .find_map(|dir| {
                let path = dir.join(&name);
                let bytes = std::fs::read(&path).ok()?;
                Ranges::from_bytes(&path, &bytes, self.dims[level]).ok()
            })?;
        Some(slot.get_or_init(|| Arc::new(found)).clone())
    }
    /// Keeps `ranges` for level `level`, writing them to the cache entry
    /// (best effort: a cache that cannot be written only costs a later run
    /// the reading).
    pub fn keep(&self, level: usize, ranges: Arc<Ranges>) {
        let Some(slot) = self.held.get(level) else {
            return;
        };
        if ranges.check(self.dims[level]).is_err() || slot.get().is_some() {
            return;
        }
        if let Some(dir) = &self.cache {
            let _ = crate::cache::write_atomic(
                &dir.join(format!("{level}.ranges")),
                &ranges.to_bytes(),
            );
        }
        let _ = slot.set(ranges);
    }
}

/// Reads brick `id` of `grid` (level `level` of `source`).
pub fn load_brick(
    source: &dyn BrickSource,
    level: usize,
    grid: &BrickGrid,
    id: usize,
) -> Result<Brick> {
    let b = grid.coords(id);
    let origin = grid.origin(b);
    let side = grid.side();
    // The part of the stored box inside the level.
    let lo = [0, 1, 2].map(|a| origin[a].max(0) as usize);
    let hi = [0, 1, 2].map(|a| ((origin[a] + side as i64) as usize).min(grid.dims[a]));
    let size = [0, 1, 2].map(|a| hi[a] - lo[a]);
    let read = source.read_box(level, lo, size)?;
    if read.len() != size[0] * size[1] * size[2] {
        return Err(Error::invalid(format!(
            "{}: level {level} gave {} voxels for a box of {}×{}×{}",
            source.name(),
            read.len(),
            size[0],
            size[1],
            size[2]
        )));
    }
    // Stored voxel s reads level voxel clamp(origin + s) (faces repeated).
    let map = |a: usize| -> Vec<usize> {
        (0..side)
            .map(|s| (origin[a] + s as i64).clamp(lo[a] as i64, hi[a] as i64 - 1) as usize - lo[a])
            .collect()
    };
    let (mx, my, mz) = (map(0), map(1), map(2));
    fn fill<T: Scalar>(
        v: &[T],
        size: [usize; 3],
        mx: &[usize],
        my: &[usize],
        mz: &[usize],
    ) -> (Vec<T>, (f64, f64)) {
        let mut out = Vec::with_capacity(mx.len() * my.len() * mz.len());
        for &z in mz {
            for &y in my {
                let row = (z * size[1] + y) * size[0];
                out.extend(mx.iter().map(|&x| v[row + x]));
            }
        }
        let range = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                let x = x.to_f64();
                (lo.min(x), hi.max(x))
            });
        (out, range)
    }
    macro_rules! brick {
        ($($variant:ident),*) => {
            match &read {
                $(VoxelData::$variant(v) => {
                    let (out, range) = fill(v, size, &mx, &my, &mz);
                    Brick { data: VoxelData::$variant(out.into()), range }
                })*
            }
        };
    }
    Ok(brick!(I8, U8, I16, U16, I32, U32, F32, F64))
}

/// A dense volume in memory as a brick source; its coarser levels are built
/// (`Volume::halved`) the first time they are read.
pub struct VolumeSource {
    levels: Vec<Level>,
    volumes: Vec<OnceLock<Arc<Volume>>>,
    ranges: RangeStore,
}

impl VolumeSource {
    /// The source of `volume`, with levels down to `coarsest` voxels along
    /// the longest axis.
    pub fn new(volume: Arc<Volume>, coarsest: usize) -> VolumeSource {
        let levels = pyramid(Level::of(&volume), coarsest);
        let volumes: Vec<OnceLock<Arc<Volume>>> = levels.iter().map(|_| OnceLock::new()).collect();
        let _ = volumes[0].set(volume);
        let ranges = RangeStore::new(&levels, None, None);
        VolumeSource {
            levels,
            volumes,
            ranges,
        }
    }
    /// Level `l` as a volume (built from level `l − 1` when first asked).
    pub fn level(&self, l: usize) -> Result<Arc<Volume>> {
        if let Some(v) = self.volumes[l].get() {
            return Ok(v.clone());
        }
        let finer = self.level(l - 1)?;
        let v = Arc::new(finer.halved()?);
        Ok(self.volumes[l].get_or_init(|| v).clone())
    }
}

impl BrickSource for VolumeSource {
    fn name(&self) -> &str {
        &self.volumes[0].get().expect("level 0 is set in new").name
    }
    fn scalar_type(&self) -> ScalarType {
        self.volumes[0]
            .get()
            .expect("level 0 is set in new")
            .scalar_type()
    }
    fn levels(&self) -> &[Level] {
        &self.levels
    }
    fn read_box(&self, level: usize, origin: [usize; 3], dims: [usize; 3]) -> Result<VoxelData> {
        let v = self.level(level)?;
        if (0..3).any(|a| origin[a] + dims[a] > v.dims[a]) {
            return Err(Error::invalid(format!(
                "{}: a box of {dims:?} voxels at {origin:?} does not lie inside level {level} ({:?})",
                v.name, v.dims
            )));
        }
        Ok(copy_box(&v.data, v.dims, origin, dims))
    }
    fn read_level(&self, level: usize) -> Result<Volume> {
        Ok((*self.level(level)?).clone())
    }
    fn dense(&self) -> Option<&Volume> {
        self.volumes[0].get().map(|v| &**v)
    }
    fn ranges(&self, level: usize) -> Option<Arc<Ranges>> {
        self.ranges.get(level)
    }
    fn keep_ranges(&self, level: usize, ranges: Arc<Ranges>) {
        self.ranges.keep(level, ranges)
    }
}

/// The box `origin .. origin + size` of a dense grid of `dims` (which must hold it).
pub fn copy_box(data: &VoxelData, dims: [usize; 3], origin: [usize; 3], size: [usize; 3]) -> VoxelData {
    fn rows<T: Scalar>(v: &[T], dims: [usize; 3], o: [usize; 3], s: [usize; 3]) -> Vec<T> {
        let mut out = Vec::with_capacity(s[0] * s[1] * s[2]);
        for z in o[2]..o[2] + s[2] {
            for y in o[1]..o[1] + s[1] {
                let row = (z * dims[1] + y) * dims[0] + o[0];
                out.extend_from_slice(&v[row..row + s[0]]);
            }
        }
        out
    }
    macro_rules! boxed {
        ($($variant:ident),*) => {
            match data {
                $(VoxelData::$variant(v) => VoxelData::$variant(rows(v, dims, origin, size).into()),)*
            }
        };
    }
    boxed!(I8, U8, I16, U16, I32, U32, F32, F64)
}

/// An OME-Zarr image on disk as a brick source: each brick reads only the
/// chunks it meets.
#[cfg(feature = "zarr")]
pub struct ZarrSource {
    image: crate::formats::zarr::ZarrImage,
    levels: Vec<Level>,
    ranges: RangeStore,
}

#[cfg(feature = "zarr")]
impl ZarrSource {
    /// Opens the image at `path` (metadata only). Its levels are the file's;
    /// each level's offset is its translation less level 0's.
    pub fn open(
        path: &std::path::Path,
        options: &crate::formats::ReadOptions,
    ) -> Result<ZarrSource> {
        let image = crate::formats::zarr::ZarrImage::open(path, options)?;
        let t0 = image.translation(0);
        let levels = (0..image.level_count())
            .map(|l| {
                let t = image.translation(l);
                Level {
                    dims: image.dims(l),
                    spacing: image.spacing(l),
                    offset: [t[0] - t0[0], t[1] - t0[1], t[2] - t0[2]],
                }
            })
            .take_while(|l| l.dims.iter().all(|&d| d >= 2))
            .collect::<Vec<_>>();
        let stamp = ["zarr.json", ".zattrs"]
            .map(|f| path.join(f))
            .into_iter()
            .find(|p| p.is_file())
            .unwrap_or_else(|| path.to_path_buf());
        let ranges = RangeStore::new(
            &levels,
            Some(path.join(crate::formats::zarr::RANGES_DIR)),
            crate::cache::entry("ranges", path, &stamp),
        );
        Ok(ZarrSource {
            image,
            levels,
            ranges,
        })
    }
}

#[cfg(feature = "zarr")]
impl BrickSource for ZarrSource {
    fn name(&self) -> &str {
        self.image.name()
    }
    fn scalar_type(&self) -> ScalarType {
        self.image.scalar_type()
    }
    fn levels(&self) -> &[Level] {
        &self.levels
    }
    fn read_box(&self, level: usize, origin: [usize; 3], dims: [usize; 3]) -> Result<VoxelData> {
        self.image.read_box(level, origin, dims)
    }
    fn statistics(&self) -> Option<((f64, f64), f64)> {
        self.image.statistics()
    }
    fn orientation(&self) -> Option<crate::volume::Orientation> {
        self.image.orientation()
    }
    fn ranges(&self, level: usize) -> Option<Arc<Ranges>> {
        self.ranges.get(level)
    }
    fn keep_ranges(&self, level: usize, ranges: Arc<Ranges>) {
        self.ranges.keep(level, ranges)
    }
}

/// Which brick: level and linear index.
pub type BrickKey = (usize, usize);

/// The bricks last used, within a memory budget: a brick asked for is read
/// once and kept until bricks used more recently need its room.
pub struct BrickCache {
    budget: usize,
    inner: Mutex<CacheInner>,
}

#[derive(Default)]
struct CacheInner {
    bricks: HashMap<BrickKey, (Arc<Brick>, u64)>,
    /// Last use → key, oldest first.
    order: BTreeMap<u64, BrickKey>,
    clock: u64,
    bytes: usize,
    loads: u64,
    evictions: u64,
}

/// What a cache holds and has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Bricks held.
    pub bricks: usize,
    /// Their bytes.
    pub bytes: usize,
    /// Bricks read from their source so far.
    pub loads: u64,
    /// Bricks dropped to stay within the budget so far.
    pub evictions: u64,
}

impl BrickCache {
    /// A cache that holds at most `budget` bytes of bricks (one brick more,
    /// if a single brick is larger than the budget).
    pub fn new(budget: usize) -> BrickCache {
        BrickCache {
            budget,
            inner: Mutex::new(CacheInner::default()),
        }
    }
    /// The budget in bytes.
    pub fn budget(&self) -> usize {
        self.budget
    }
    /// Brick `key` of `grid`, read from `source` unless held.
    pub fn get(
        &self,
        source: &dyn BrickSource,
        grid: &BrickGrid,
        key: BrickKey,
    ) -> Result<Arc<Brick>> {
        if let Some(b) = self.touch(key) {
            return Ok(b);
        }
        // Read outside the lock, so that threads read bricks side by side
        // (two that want the same brick both read it; one copy is kept).
        let brick = Arc::new(load_brick(source, key.0, grid, key.1)?);
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        c.loads += 1;
        if let Some((held, _)) = c.bricks.get(&key) {
            return Ok(held.clone());
        }
        c.clock += 1;
        let stamp = c.clock;
        c.bytes += brick.bytes();
        c.bricks.insert(key, (brick.clone(), stamp));
        c.order.insert(stamp, key);
        while c.bytes > self.budget && c.bricks.len() > 1 {
            let (&oldest, &k) = c.order.iter().next().expect("order lists every brick");
            c.order.remove(&oldest);
            if let Some((b, _)) = c.bricks.remove(&k) {
                c.bytes -= b.bytes();
                c.evictions += 1;
            }
        }
        Ok(brick)
    }
    /// The brick if held, marked as just used.
    pub fn touch(&self, key: BrickKey) -> Option<Arc<Brick>> {
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        c.clock += 1;
        let stamp = c.clock;
        let (brick, old) = {
            let (b, s) = c.bricks.get_mut(&key)?;
            let old = std::mem::replace(s, stamp);
            (b.clone(), old)
        };
        c.order.remove(&old);
        c.order.insert(stamp, key);
        Some(brick)
    }
    /// What it holds and has done.
    pub fn stats(&self) -> CacheStats {
        let c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        CacheStats {
            bricks: c.bricks.len(),
            bytes: c.bytes,
            loads: c.loads,
            evictions: c.evictions,
        }
    }
}

/// The default memory budget: half the machine's available memory (Linux's
/// `MemAvailable`), else 4 GiB.
pub fn default_budget() -> usize {
    #[cfg(target_os = "linux")]
    if let Ok(text) = std::fs::read_to_string("/proc/meminfo") {
        if let Some(kb) = text
            .lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<usize>().ok())
        {
            return kb.saturating_mul(1024) / 2;
        }
    }
    4 << 30
}

/// A size in bytes from `4G`, `512M`, `64k`, `1.5GiB` or a plain number:
/// the `--memory-budget` option's form.
pub fn parse_bytes(text: &str) -> Result<usize> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tb" | "tib" => 1024f64.powi(4),
        _ => f64::NAN,
    };
    match num.parse::<f64>() {
        Ok(n) if scale.is_finite() && n.is_finite() && n * scale >= 1.0 && n * scale < 1e18 => {
            Ok((n * scale) as usize)
        }
        _ => Err(Error::invalid(format!(
            "--memory-budget {text}: give a size such as 512M, 4G or a number of bytes"
        ))),
    }
}

/// The level rule both renderers follow: the coarsest level whose voxels
/// (its smallest spacing) are at most `footprint / quality`, so that one
/// voxel covers about one pixel at quality 1 (2: two voxels a pixel, finer);
/// level 0 when even it is coarser than that.
pub fn level_for_footprint(levels: &[Level], footprint: f64, quality: f64) -> usize {
    let limit = footprint / quality.max(1e-6);
    (0..levels.len())
        .rev()
        .find(|&l| levels[l].unit() <= limit * (1.0 + 1e-9))
        .unwrap_or(0)
}

/// Most bands one frame draws (the GPU's uniforms hold this many).
pub const MAX_BANDS: usize = 4;

/// The depth that stands for "no limit", in f32 as the ray code and the
/// GPU's uniforms hold it (a band's near −NO_DEPTH, far NO_DEPTH).
pub const NO_DEPTH: f32 = 3.0e38;

/// A stretch of view depth (distance from the eye along the camera's
/// forward axis) whose samples a frame takes from one level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// The level its samples come from.
    pub level: usize,
    /// Where it begins.
    pub near: f32,
    /// Where it ends (the next band's `near`).
    pub far: f32,
}

/// The bands of a frame, near to far: the level rule (`level_for_footprint`)
/// applied at each depth, since a pixel's footprint grows with its depth in
/// a perspective view (at depth z it is z × 2 tan(fov/2) / height), so that
/// each part of the volume is drawn from the coarsest level that still has
/// about `quality` voxels a pixel there, and no level finer than `finest`.
/// The bands meet end to end and cover every depth (the first from
/// −NO_DEPTH, the last to NO_DEPTH); only those the box's depth range meets
/// are kept, at most MAX_BANDS (the last then reaches the far end, finer
/// than the rule asks there). An orthographic view has one footprint: one band.
pub fn plan_bands(
    levels: &[Level],
    camera: &crate::Camera,
    height: u32,
    quality: f64,
    finest: usize,
) -> Vec<Band> {
    let finest = finest.min(levels.len().saturating_sub(1));
    let one = |level| {
        vec![Band {
            level,
            near: -NO_DEPTH,
            far: NO_DEPTH,
        }]
    };
    let per_unit = 2.0 * camera.half_height as f64 / height.max(1) as f64;
    if camera.projection == crate::camera::Projection::Orthographic {
        return one(level_for_footprint(levels, per_unit, quality).max(finest));
    }
    let size = levels[0].box_size();
    let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..8 {
        let c = crate::Vec3::new(
            if i & 1 != 0 { size.x } else { 0.0 },
            if i & 2 != 0 { size.y } else { 0.0 },
            if i & 4 != 0 { size.z } else { 0.0 },
        );
        let z = (c - camera.eye).dot(camera.forward) as f64;
        zmin = zmin.min(z);
        zmax = zmax.max(z);
    }
    // Level l is the rule's from the depth where its voxel is a pixel's
    // footprint over the quality.
    let start = |l: usize| levels[l].unit() * quality.max(1e-6) / per_unit.max(1e-30);
    let mut bands: Vec<Band> = Vec::new();
    for l in finest..levels.len() {
        let near = if l == finest {
            f64::NEG_INFINITY
        } else {
            start(l)
        };
        let far = if l + 1 < levels.len() {
            start(l + 1)
        } else {
            f64::INFINITY
        };
        if far <= near || far <= zmin || near >= zmax {
            continue;
        }
        bands.push(Band {
            level: l,
            near: near.clamp(-NO_DEPTH as f64, NO_DEPTH as f64) as f32,
            far: far.clamp(-NO_DEPTH as f64, NO_DEPTH as f64) as f32,
        });
    }
    if bands.is_empty() {
        // The box lies behind the eye: no ray meets it.
        return one(finest);
    }
    bands.truncate(MAX_BANDS);
    bands[0].near = -NO_DEPTH;
    bands.last_mut().expect("not empty").far = NO_DEPTH;
    bands
}

/// The stretch `[ta, tb]` of a ray's `[t0, t1]` (inside the box) that lies in
/// `band`, for a ray from the eye whose direction's component along the
/// view axis is `cos` (perspective; an orthographic frame has one band and
/// passes cos = 1 with it). Empty where `tb <= ta`. The GPU's `band_span`
/// mirrors it.
#[inline(always)]
pub fn band_span(t0: f32, t1: f32, band: &Band, cos: f32) -> (f32, f32) {
    let ta = if band.near <= -NO_DEPTH {
        t0
    } else {
        t0.max(band.near / cos)
    };
    let tb = if band.far >= NO_DEPTH {
        t1
    } else {
        t1.min(band.far / cos)
    };
    (ta, tb)
}

/// Which bricks of level `l` (`level`, laid out by `grid`) lie, with one
/// voxel of margin each way, at depths of `plan`'s bands of that level:
/// those its stretches of rays can sample.
pub fn bricks_in_bands(
    level: &Level,
    grid: &BrickGrid,
    camera: &crate::Camera,
    plan: &[Band],
    l: usize,
) -> Vec<bool> {
    let ranges: Vec<(f32, f32)> = plan
        .iter()
        .filter(|b| b.level == l)
        .map(|b| (b.near, b.far))
        .collect();
    let (sp, off) = (level.spacing_vec(), level.offset_vec());
    (0..grid.len())
        .map(|id| {
            let c = grid.coords(id);
            let lo = [0, 1, 2].map(|a| (c[a] * grid.edge) as f32 - 1.0);
            let hi = [0, 1, 2].map(|a| ((c[a] + 1) * grid.edge) as f32 + 1.0);
            let (mut zmin, mut zmax) = (f32::INFINITY, f32::NEG_INFINITY);
            for i in 0..8 {
                let pick = |a: usize| if i & (1 << a) != 0 { hi[a] } else { lo[a] };
                let w = crate::Vec3::new(
                    off.x + pick(0) * sp.x,
                    off.y + pick(1) * sp.y,
                    off.z + pick(2) * sp.z,
                );
                let z = (w - camera.eye).dot(camera.forward);
                zmin = zmin.min(z);
                zmax = zmax.max(z);
            }
            ranges.iter().any(|&(n, f)| zmax >= n && zmin <= f)
        })
        .collect()
}

/// The distinct levels of `bands`, finest first.
pub fn band_levels(bands: &[Band]) -> Vec<usize> {
    let mut l: Vec<usize> = bands.iter().map(|b| b.level).collect();
    l.sort_unstable();
    l.dedup();
    l
}

/// The bands a frame of `camera` at `height` pixels draws under `choice`:
/// one band of the fixed level, or the rule's bands (`plan_bands`) with
/// the finest level raised while `fits` says the plan does not fit (its
/// `Err` says why, and is the error when no plan fits).
pub fn choose_plan(
    name: &str,
    levels: &[Level],
    choice: LevelChoice,
    camera: &crate::Camera,
    height: u32,
    fits: impl Fn(&[Band]) -> std::result::Result<(), String>,
) -> Result<Vec<Band>> {
    match choice {
        LevelChoice::Fixed(l) => {
            if l >= levels.len() {
                return Err(Error::invalid(format!(
                    "--level {l}: {name} has levels 0 to {}",
                    levels.len() - 1
                )));
            }
            let plan = vec![Band {
                level: l,
                near: -NO_DEPTH,
                far: NO_DEPTH,
            }];
            fits(&plan).map_err(|why| Error::invalid(format!("--level {l}: {why}")))?;
            Ok(plan)
        }
        LevelChoice::Auto { quality } => {
            if !(quality.is_finite() && quality > 0.0) {
                return Err(Error::invalid(format!(
                    "--level-quality {quality}: it must be a positive number"
                )));
            }
            let mut why = String::new();
            let mut tried: Option<Vec<Band>> = None;
            for finest in 0..levels.len() {
                let plan = plan_bands(levels, camera, height, quality, finest);
                if tried.as_ref() == Some(&plan) {
                    continue;
                }
                match fits(&plan) {
                    Ok(()) => return Ok(plan),
                    Err(w) => why = w,
                }
                tried = Some(plan);
            }
            Err(Error::invalid(format!(
                "{name}: not even its coarsest level fits: {why}"
            )))
        }
    }
}

/// Which level a frame draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LevelChoice {
    /// The level rule (`level_for_footprint`) at this quality, then coarser
    /// while the level does not fit (the memory budget, a GPU's pool).
    Auto {
        /// Voxels per pixel wanted (1: about one).
        quality: f64,
    },
    /// This level (an error if it does not fit).
    Fixed(usize),
}

impl Default for LevelChoice {
    fn default() -> Self {
        LevelChoice::Auto { quality: 1.0 }
    }
}

/// What the bricked renderers cannot do yet, refused before a frame:
/// pre-integration (its table is built for one step, and a bricked frame's
/// bands each have their own) and cubic interpolation (its fetches reach
/// two voxels, past a brick's one-voxel apron).
pub fn check_settings(settings: &crate::RenderSettings) -> crate::Result<()> {
    if settings.preintegrated && settings.mode == crate::Mode::Composite {
        return Err(crate::Error::invalid(
            "pre-integration (--preintegrated) is not available for bricked volumes yet: render without it, or the volume whole",
        ));
    }
    if !settings.channels.is_empty() {
        return Err(crate::Error::invalid(
            "several channels are not available for bricked volumes yet: render the volume whole",
        ));
    }
    if settings.cap {
        return Err(crate::Error::invalid(
            "capping the cut (--cap) is not available for bricked volumes yet: render without it, or the volume whole",
        ));
    }
    if settings.interpolation == crate::Interpolation::Cubic {
        return Err(crate::Error::invalid(
            "cubic interpolation (--interp cubic) is not available for bricked volumes yet: use --interp linear, or render the volume whole",
        ));
    }
    Ok(())
}

/// The settings a frame of level `level` renders with: the step scaled by
/// the level's voxel size over level 0's, so that the level samples at its
/// own resolution while the opacity correction and the X-ray sum count the
/// step in level 0's unit steps (a slab keeps its opacity at every level).
pub fn level_settings(
    settings: &crate::RenderSettings,
    levels: &[Level],
    level: usize,
) -> crate::RenderSettings {
    let scale = (levels[level].unit() / levels[0].unit()) as f32;
    crate::RenderSettings {
        step: settings.step * scale,
        ..settings.clone()
    }
}

/// Whether the bricks of the levels of `plan` fit `budget` bytes together
/// (else why not).
pub fn plan_fits_budget(
    levels: &[Level],
    plan: &[Band],
    edge: usize,
    scalar: ScalarType,
    budget: u64,
) -> std::result::Result<(), String> {
    let used = band_levels(plan);
    let need: u64 = used
        .iter()
        .map(|&l| level_bytes(&levels[l], edge, scalar))
        .fold(0u64, |a, b| a.saturating_add(b));
    if need > budget {
        let names: Vec<String> = used.iter().map(|l| l.to_string()).collect();
        return Err(format!(
            "the bricks of level{} {} take {} MiB, more than the memory budget of {} MiB",
            if used.len() > 1 { "s" } else { "" },
            names.join(", "),
            need >> 20,
            budget >> 20
        ));
    }
    Ok(())
}

/// The bytes a level's bricks take.
pub fn level_bytes(level: &Level, edge: usize, scalar: ScalarType) -> u64 {
    match BrickGrid::new(level.dims, edge) {
        Ok(g) => g.len() as u64 * g.stored() as u64 * scalar.size() as u64,
        Err(_) => u64::MAX,
    }
}

/// What settings resolve against for a bricked volume: level 0's grid, and
/// level 0's statistics where the source knows them (a volume in memory, an
/// OME-Zarr image voxray wrote), else the coarsest level's.
pub fn facts_of(source: &dyn BrickSource) -> Result<crate::VolumeFacts> {
    let levels = source.levels();
    let Some(l0) = levels.first().copied() else {
        return Err(Error::invalid(format!(
            "{}: no levels to render",
            source.name()
        )));
    };
    let (value_range, threshold) = match source.statistics() {
        Some(s) => s,
        None => {
            let coarse = source.read_level(levels.len() - 1)?;
            (coarse.value_range(), coarse.threshold())
        }
    };
    Ok(crate::VolumeFacts {
        name: source.name().to_string(),
        dims: l0.dims,
        spacing: l0.spacing,
        value_range,
        threshold,
    })
}

/// Which bricks of a level a frame can read a sample of that matters: all of
/// them, except (with empty-space skipping) those whose every block the
/// frame's rays jump over whatever they hold (`Blocks` and the mode's rule:
/// all zero for X-ray, outside the clip range for MIP and MinIP, fully
/// transparent for composite; none for iso, whose verdicts depend on the
/// ray). A sample that still falls in a brick left out (a ray's last samples
/// at the far face are taken without skipping) can read any value of the
/// brick's range with the same result: the renderers read its smallest.
pub fn needed_bricks(
    grid: &BrickGrid,
    blocks: &crate::blocks::Blocks,
    r: &crate::Resolved,
) -> Vec<bool> {
    use crate::Mode;
    if !r.empty_space_skipping || r.mode == Mode::Iso {
        return vec![true; grid.len()];
    }
    let transparent = match (r.mode, r.window) {
        (Mode::Composite, Some(w)) => blocks.transparent_mask(&r.table, w),
        (Mode::Composite, None) => return vec![true; grid.len()],
        _ => Vec::new(),
    };
    let (lo, hi) = r.clip_range;
    let skipped = |b: usize| match r.mode {
        Mode::Xray => blocks.zero[b],
        Mode::Mip | Mode::Minip => blocks.min[b].max(lo) > blocks.max[b].min(hi),
        Mode::Composite => transparent[b],
        Mode::Iso => false,
    };
    let per = grid.edge / crate::blocks::BLOCK;
    (0..grid.len())
        .map(|id| {
            let c = grid.coords(id);
            let range = |a: usize| c[a] * per..((c[a] + 1) * per).min(blocks.count[a]);
            range(2).any(|z| {
                range(1).any(|y| {
                    range(0).any(|x| !skipped(x + blocks.count[0] * (y + blocks.count[1] * z)))
                })
            })
        })
        .collect()
}

/// What a frame reads of one level (`frame_level`).
pub struct LevelFrame {
    /// Each brick, or None where the frame's settings skip it whatever it
    /// holds (known from the level's stored ranges, so it was not read).
    pub held: Vec<Option<Arc<Brick>>>,
    /// The level's skipping blocks: exact in the bricks read, their group's
    /// stored range elsewhere.
    pub blocks: Arc<Blocks>,
    /// Per brick, the value a sample in it reads when the brick is left out
    /// (the smallest of its range: any value of it gives the same picture).
    pub fill: Vec<f32>,
}

/// Each level's skipping blocks and the bricks they were made from, kept
/// between frames (they are a small fraction of the bricks): made again
/// only when a frame needs a brick they took from the stored ranges.
#[derive(Default)]
pub struct LevelBlocks(Mutex<HashMap<usize, LevelEntry>>);

#[derive(Clone)]
struct LevelEntry {
    /// From the stored ranges alone.
    coarse: Option<Arc<Blocks>>,
    /// The bricks read for `blocks` (exact there), and the fills.
    made: Option<(Vec<bool>, Arc<Blocks>, Arc<Vec<f32>>)>,
}

impl LevelBlocks {
    fn entry(&self, level: usize) -> LevelEntry {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&level)
            .cloned()
            .unwrap_or(LevelEntry {
                coarse: None,
                made: None,
            })
    }
    fn store(&self, level: usize, e: LevelEntry) {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(level, e);
    }
}

/// The bricks of level `level` (laid out by `grid`) that a frame with
/// settings `r` can read a sample of that matters, from `cache` or read
/// from `source` in parallel (`progress(done, total)` in bricks), with the
/// level's blocks. Where the source knows the level's ranges
/// (`BrickSource::ranges`) the bricks its settings skip are not read;
/// otherwise every brick is read and the ranges found are kept
/// (`keep_ranges`), so that later frames and runs read only what they need.
pub fn frame_level(
    cache: &BrickCache,
    source: &dyn BrickSource,
    level: usize,
    grid: &BrickGrid,
    r: &crate::Resolved,
    made: &LevelBlocks,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<LevelFrame> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let scalar = source.scalar_type();
    let mut entry = made.entry(level);
    let ranges = source.ranges(level);
    let wanted = match &ranges {
        Some(ranges) => {
            let coarse = match &entry.coarse {
                Some(c) => c.clone(),
                None => {
                    ranges.check(grid.dims)?;
                    let c = Arc::new(Blocks::from_ranges(scalar, ranges)?);
                    entry.coarse = Some(c.clone());
                    c
                }
            };
            needed_bricks(grid, &coarse, r)
        }
        None => vec![true; grid.len()],
    };
    let total = wanted.iter().filter(|&&w| w).count();
    let done = AtomicUsize::new(0);
    let held = (0..grid.len())
        .into_par_iter()
        .map(|id| {
            if !wanted[id] {
                return Ok(None);
            }
            let b = cache.get(source, grid, (level, id))?;
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok(Some(b))
        })
        .collect::<Result<Vec<_>>>()?;
    let reuse = entry.made.as_ref().filter(|(mask, _, _)| {
        mask.len() == wanted.len() && wanted.iter().zip(mask).all(|(&w, &m)| !w || m)
    });
    let (blocks, fills) = match reuse {
        Some((_, b, f)) => (b.clone(), f.clone()),
        None => {
            let blocks = Arc::new(Blocks::from_some_bricks(
                grid,
                scalar,
                &held,
                ranges.as_deref(),
            )?);
            if ranges.is_none() {
                source.keep_ranges(level, Arc::new(Ranges::from_blocks(grid.dims, &blocks)?));
            }
            let fills = Arc::new(brick_minima(grid, &blocks));
            entry.made = Some((wanted.clone(), blocks.clone(), fills.clone()));
            (blocks, fills)
        }
    };
    made.store(level, entry);
    let fill = held
        .iter()
        .zip(fills.iter())
        .map(|(b, &f)| b.as_ref().map_or(f, |b| b.range.0 as f32))
        .collect();
    Ok(LevelFrame { held, blocks, fill })
}

/// Per brick of `grid`, the smallest of its blocks' minima.
fn brick_minima(grid: &BrickGrid, blocks: &Blocks) -> Vec<f32> {
    let per = grid.edge / crate::blocks::BLOCK;
    let c = blocks.count;
    (0..grid.len())
        .map(|id| {
            let b = grid.coords(id);
            let range = |a: usize| b[a] * per..((b[a] + 1) * per).min(c[a]);
            let mut lo = f32::INFINITY;
            for z in range(2) {
                for y in range(1) {
                    for x in range(0) {
                        lo = lo.min(blocks.min[x + c[0] * (y + c[1] * z)]);
                    }
                }
            }
            lo
        })
        .collect()
}

impl LevelFrame {
    /// Every brick, a constant stand-in (its fill value; one shared per
    /// value) where one was left out: for a sampler that wants them all.
    /// A sample there reads a value the frame's settings skip, as the
    /// brick's own would be, so the picture is the same.
    pub fn with_stand_ins(&self, grid: &BrickGrid, scalar: ScalarType) -> Vec<Arc<Brick>> {
        let mut shared: HashMap<u32, Arc<Brick>> = HashMap::new();
        self.held
            .iter()
            .zip(&self.fill)
            .map(|(b, &f)| match b {
                Some(b) => b.clone(),
                None => shared
                    .entry(f.to_bits())
                    .or_insert_with(|| Arc::new(constant_brick(grid.stored(), scalar, f)))
                    .clone(),
            })
            .collect()
    }
}

/// `n` voxels of the stored type nearest `value` within its range, rounded
/// up for integers (the fill is a range's bottom, widened down for types
/// whose f32 view rounds: rounding up stays inside the range).
fn constant_brick(n: usize, scalar: ScalarType, value: f32) -> Brick {
    let v = value as f64;
    macro_rules! ints {
        ($t:ty, $variant:ident) => {{
            let x = v.ceil().clamp(<$t>::MIN as f64, <$t>::MAX as f64) as $t;
            (VoxelData::$variant(vec![x; n].into()), x as f64)
        }};
    }
    let (data, x) = match scalar {
        ScalarType::I8 => ints!(i8, I8),
        ScalarType::U8 => ints!(u8, U8),
        ScalarType::I16 => ints!(i16, I16),
        ScalarType::U16 => ints!(u16, U16),
        ScalarType::I32 => ints!(i32, I32),
        ScalarType::U32 => ints!(u32, U32),
        ScalarType::F32 => (VoxelData::F32(vec![value; n].into()), v),
        ScalarType::F64 => (VoxelData::F64(vec![v; n].into()), v),
    };
    Brick {
        data,
        range: (x, x),
    }
}
