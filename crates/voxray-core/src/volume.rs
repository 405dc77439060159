//! The volume: a regular grid of scalar samples in data units.

use crate::error::{Error, Result};
use crate::math::Vec3;
use rayon::prelude::*;

/// The scalar types voxray reads, named as NRRD names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScalarType {
    /// Signed 8-bit integer (`int8`).
    I8,
    /// Unsigned 8-bit integer (`uint8`).
    U8,
    /// Signed 16-bit integer (`int16`).
    I16,
    /// Unsigned 16-bit integer (`uint16`).
    U16,
    /// Signed 32-bit integer (`int32`).
    I32,
    /// Unsigned 32-bit integer (`uint32`).
    U32,
    /// 32-bit float (`float`).
    F32,
    /// 64-bit float (`double`).
    F64,
}

impl ScalarType {
    /// Every scalar type, in the order of the variants.
    pub const ALL: [ScalarType; 8] = [
        ScalarType::I8,
        ScalarType::U8,
        ScalarType::I16,
        ScalarType::U16,
        ScalarType::I32,
        ScalarType::U32,
        ScalarType::F32,
        ScalarType::F64,
    ];
    /// Bytes per voxel.
    pub fn size(self) -> usize {
        match self {
            ScalarType::I8 | ScalarType::U8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::F64 => 8,
        }
    }
    /// The NRRD type name (`uint8`, `int16`, `float`, ...).
    pub fn nrrd_name(self) -> &'static str {
        match self {
            ScalarType::I8 => "int8",
            ScalarType::U8 => "uint8",
            ScalarType::I16 => "int16",
            ScalarType::U16 => "uint16",
            ScalarType::I32 => "int32",
            ScalarType::U32 => "uint32",
            ScalarType::F32 => "float",
            ScalarType::F64 => "double",
        }
    }
    /// The short name used by the raw reader's `--type` flag.
    pub fn short_name(self) -> &'static str {
        match self {
            ScalarType::I8 => "i8",
            ScalarType::U8 => "u8",
            ScalarType::I16 => "i16",
            ScalarType::U16 => "u16",
            ScalarType::I32 => "i32",
            ScalarType::U32 => "u32",
            ScalarType::F32 => "f32",
            ScalarType::F64 => "f64",
        }
    }
    /// Parses a short name (`u8`) or any NRRD spelling (`uchar`, `unsigned short`, `float`).
    pub fn parse(name: &str) -> Option<ScalarType> {
        let n = name.trim().to_ascii_lowercase();
        let n = n.split_whitespace().collect::<Vec<_>>().join(" ");
        Some(match n.as_str() {
            "i8" | "int8" | "int8_t" | "signed char" | "char" => ScalarType::I8,
            "u8" | "uint8" | "uint8_t" | "uchar" | "unsigned char" => ScalarType::U8,
            "i16" | "int16" | "int16_t" | "short" | "short int" | "signed short"
            | "signed short int" => ScalarType::I16,
            "u16" | "uint16" | "uint16_t" | "ushort" | "unsigned short" | "unsigned short int" => {
                ScalarType::U16
            }
            "i32" | "int32" | "int32_t" | "int" | "signed int" => ScalarType::I32,
            "u32" | "uint32" | "uint32_t" | "uint" | "unsigned int" => ScalarType::U32,
            "f32" | "float" | "float32" => ScalarType::F32,
            "f64" | "double" | "float64" => ScalarType::F64,
            _ => return None,
        })
    }
    /// True for the floating-point types (whose voxels may be NaN or infinite).
    pub fn is_float(self) -> bool {
        matches!(self, ScalarType::F32 | ScalarType::F64)
    }
}

impl std::fmt::Display for ScalarType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.nrrd_name())
    }
}

/// Memory someone else owns that a volume can read its voxels from without
/// copying them (a numpy array, a memory map): it must keep the memory alive
/// and unchanged while any `Voxels` refers to it.
pub trait VoxelSource<T>: Send + Sync {
    /// The voxels, x fastest, then y, then z; the same memory on every call.
    fn voxels(&self) -> &[T];
}

/// The voxels of one type: owned, or borrowed from a `VoxelSource` (shared
/// by reference count, so cloning a volume never copies borrowed voxels).
/// Reads as a slice (`Deref<Target = [T]>`).
pub struct Voxels<T: 'static>(Store<T>);

enum Store<T: 'static> {
    Owned(Vec<T>),
    Borrowed(std::sync::Arc<dyn VoxelSource<T>>),
}

impl<T> Voxels<T> {
    /// Voxels read from memory someone else owns, not copied.
    pub fn borrowed(source: std::sync::Arc<dyn VoxelSource<T>>) -> Self {
        Voxels(Store::Borrowed(source))
    }
    /// Whether the voxels are the volume's own (not borrowed).
    pub fn is_owned(&self) -> bool {
        matches!(self.0, Store::Owned(_))
    }
}

impl<T: Clone> Voxels<T> {
    /// The voxels as a vector: moved when owned, copied when borrowed.
    pub fn into_vec(self) -> Vec<T> {
        match self.0 {
            Store::Owned(v) => v,
            Store::Borrowed(s) => s.voxels().to_vec(),
        }
    }
}

impl<T> From<Vec<T>> for Voxels<T> {
    fn from(v: Vec<T>) -> Self {
        Voxels(Store::Owned(v))
    }
}

impl<T> std::ops::Deref for Voxels<T> {
    type Target = [T];
    #[inline(always)]
    fn deref(&self) -> &[T] {
        match &self.0 {
            Store::Owned(v) => v,
            Store::Borrowed(s) => s.voxels(),
        }
    }
}

impl<T: Clone> Clone for Voxels<T> {
    fn clone(&self) -> Self {
        Voxels(match &self.0 {
            Store::Owned(v) => Store::Owned(v.clone()),
            Store::Borrowed(s) => Store::Borrowed(s.clone()),
        })
    }
}

impl<T: PartialEq> PartialEq for Voxels<T> {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl<T: std::fmt::Debug> std::fmt::Debug for Voxels<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let how = if self.is_owned() { "owned" } else { "borrowed" };
        write!(f, "{} {how} voxels", self.len())?;
        if self.len() <= 16 {
            write!(f, " {:?}", &**self)?;
        }
        Ok(())
    }
}

/// The voxels, in their stored type, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
pub enum VoxelData {
    /// Signed 8-bit voxels.
    I8(Voxels<i8>),
    /// Unsigned 8-bit voxels.
    U8(Voxels<u8>),
    /// Signed 16-bit voxels.
    I16(Voxels<i16>),
    /// Unsigned 16-bit voxels.
    U16(Voxels<u16>),
    /// Signed 32-bit voxels.
    I32(Voxels<i32>),
    /// Unsigned 32-bit voxels.
    U32(Voxels<u32>),
    /// 32-bit float voxels.
    F32(Voxels<f32>),
    /// 64-bit float voxels.
    F64(Voxels<f64>),
}

/// Calls `$body` with `$v` bound to the typed voxel slice, whatever the type.
#[macro_export]
macro_rules! with_voxels {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            $crate::VoxelData::I8($v) => $body,
            $crate::VoxelData::U8($v) => $body,
            $crate::VoxelData::I16($v) => $body,
            $crate::VoxelData::U16($v) => $body,
            $crate::VoxelData::I32($v) => $body,
            $crate::VoxelData::U32($v) => $body,
            $crate::VoxelData::F32($v) => $body,
            $crate::VoxelData::F64($v) => $body,
        }
    };
}

/// A stored scalar that the renderers read as f32 (data units).
pub trait Scalar: Copy + Send + Sync + 'static {
    /// The value as f32 (rounded for 32-bit integers beyond 2^24 and for f64).
    fn to_f32(self) -> f32;
    /// The value as f64 (exact for every stored type).
    fn to_f64(self) -> f64;
    /// Appends the value's little-endian bytes to `out`.
    fn write_le(self, out: &mut Vec<u8>);
}

macro_rules! impl_scalar {
    ($($t:ty),*) => {$(
        impl Scalar for $t {
            #[inline(always)]
            fn to_f32(self) -> f32 { self as f32 }
            #[inline(always)]
            fn to_f64(self) -> f64 { self as f64 }
            fn write_le(self, out: &mut Vec<u8>) { out.extend_from_slice(&self.to_le_bytes()) }
        }
    )*};
}
impl_scalar!(i8, u8, i16, u16, i32, u32, f32, f64);

impl VoxelData {
    /// The stored type.
    pub fn scalar_type(&self) -> ScalarType {
        match self {
            VoxelData::I8(_) => ScalarType::I8,
            VoxelData::U8(_) => ScalarType::U8,
            VoxelData::I16(_) => ScalarType::I16,
            VoxelData::U16(_) => ScalarType::U16,
            VoxelData::I32(_) => ScalarType::I32,
            VoxelData::U32(_) => ScalarType::U32,
            VoxelData::F32(_) => ScalarType::F32,
            VoxelData::F64(_) => ScalarType::F64,
        }
    }
    /// Number of voxels.
    pub fn len(&self) -> usize {
        with_voxels!(self, v => v.len())
    }
    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Value of voxel `i` (linear index) in data units.
    pub fn get_f64(&self, i: usize) -> f64 {
        with_voxels!(self, v => v[i].to_f64())
    }
    /// The voxels as little-endian bytes, x fastest (what `voxels_sha256` hashes).
    pub fn to_le_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.len() * self.scalar_type().size());
        with_voxels!(self, v => v.iter().for_each(|x| x.write_le(&mut out)));
        out
    }
    /// Writes the voxels' little-endian bytes to `w` a few MiB at a time (a
    /// writer never holds a second copy of the volume).
    pub fn write_le_to(&self, w: &mut dyn std::io::Write) -> std::io::Result<()> {
        let mut buf = Vec::new();
        with_voxels!(self, v => {
            for chunk in v.chunks(1 << 20) {
                buf.clear();
                chunk.iter().for_each(|x| x.write_le(&mut buf));
                w.write_all(&buf)?;
            }
        });
        Ok(())
    }
    /// Builds typed voxels from raw bytes of the given type and endianness.
    /// `bytes.len()` must be `count × size` (checked by the callers against the header).
    pub fn from_bytes(ty: ScalarType, bytes: &[u8], big_endian: bool) -> VoxelData {
        // One memcpy into an aligned typed buffer, then a byte swap in place where
        // the file's order is not the machine's: this runs at memory speed.
        fn typed<T: bytemuck::Pod + Send>(bytes: &[u8], swap: bool, f: fn(&mut T)) -> Vec<T> {
            let n = bytes.len() / std::mem::size_of::<T>();
            let mut out: Vec<T> = crate::mem::zeroed_vec(n);
            bytemuck::cast_slice_mut::<T, u8>(&mut out)
                .copy_from_slice(&bytes[..n * std::mem::size_of::<T>()]);
            if swap {
                use rayon::prelude::*;
                out.par_chunks_mut(1 << 16)
                    .for_each(|c| c.iter_mut().for_each(f));
            }
            out
        }
        let swap = big_endian != cfg!(target_endian = "big");
        match ty {
            ScalarType::I8 => VoxelData::I8(bytemuck::cast_slice::<u8, i8>(bytes).to_vec().into()),
            ScalarType::U8 => VoxelData::U8(bytes.to_vec().into()),
            ScalarType::I16 => {
                VoxelData::I16(typed(bytes, swap, |v: &mut i16| *v = v.swap_bytes()).into())
            }
            ScalarType::U16 => {
                VoxelData::U16(typed(bytes, swap, |v: &mut u16| *v = v.swap_bytes()).into())
            }
            ScalarType::I32 => {
                VoxelData::I32(typed(bytes, swap, |v: &mut i32| *v = v.swap_bytes()).into())
            }
            ScalarType::U32 => {
                VoxelData::U32(typed(bytes, swap, |v: &mut u32| *v = v.swap_bytes()).into())
            }
            ScalarType::F32 => VoxelData::F32(
                typed(bytes, swap, |v: &mut f32| {
                    *v = f32::from_bits(v.to_bits().swap_bytes())
                })
                .into(),
            ),
            ScalarType::F64 => VoxelData::F64(
                typed(bytes, swap, |v: &mut f64| {
                    *v = f64::from_bits(v.to_bits().swap_bytes())
                })
                .into(),
            ),
        }
    }

    /// Like [`VoxelData::from_bytes`], taking the buffer: 8-bit data keeps it
    /// (no copy), wider types are converted as there.
    pub fn from_byte_vec(ty: ScalarType, bytes: Vec<u8>, big_endian: bool) -> VoxelData {
        match ty {
            ScalarType::U8 => VoxelData::U8(bytes.into()),
            ScalarType::I8 => VoxelData::I8(bytemuck::allocation::cast_vec::<u8, i8>(bytes).into()),
            _ => VoxelData::from_bytes(ty, &bytes, big_endian),
        }
    }
}

/// The longest axis a volume may have: positions along a ray are f32, which
/// keep a quarter-voxel resolution up to 2^21 (and cell indices stay far from
/// i32's limit). Readers refuse longer axes with an error naming them.
pub const MAX_AXIS: usize = 1 << 21;

/// Where the voxels sit in the patient's (or the scanner's) space: LPS
/// coordinates (x to the patient's left, y to posterior, z to superior), as
/// ITK, DICOM and 3D Slicer use them. Voxel (i, j, k) sits at
/// `origin + i·sx·directions[0] + j·sy·directions[1] + k·sz·directions[2]`.
/// Rendering happens in the box frame (voxel (i, j, k) at (i·sx, j·sy, k·sz));
/// the orientation places the camera (`--view anterior`, ...) and is kept by
/// `voxray convert`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orientation {
    /// Where voxel (0, 0, 0) sits, in LPS, in the spacing's units (mm in medical files).
    pub origin: [f64; 3],
    /// Unit vector of each index axis (i, j, k) in LPS.
    pub directions: [[f64; 3]; 3],
}

impl Orientation {
    /// Finite, with unit direction cosines (what `Volume::with_orientation`
    /// requires); the error names `name`.
    pub fn check(&self, name: &str) -> Result<()> {
        let o = self;
        if !o
            .origin
            .iter()
            .chain(o.directions.iter().flatten())
            .all(|v| v.is_finite())
        {
            return Err(Error::invalid(format!(
                "{name}: the orientation has a non-finite origin or direction: {o:?}"
            )));
        }
        let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if o.directions.iter().any(|d| (len(*d) - 1.0).abs() > 1e-3) {
            return Err(Error::invalid(format!(
                "{name}: direction cosines must be unit vectors, got {:?}",
                o.directions
            )));
        }
        Ok(())
    }
}

/// The patient direction a unit vector points to most: "L", "P", "S" and
/// their opposites "R", "A", "I" (as DICOM names them), with the others that
/// take part in an oblique vector, largest first (for example "LP").
pub fn lps_name(d: [f64; 3]) -> String {
    let mut axes: Vec<(f64, char)> = (0..3)
        .map(|a| {
            let c = if d[a] >= 0.0 {
                ['L', 'P', 'S'][a]
            } else {
                ['R', 'A', 'I'][a]
            };
            (d[a].abs(), c)
        })
        .filter(|(m, _)| *m > 1e-3)
        .collect();
    axes.sort_by(|a, b| b.0.total_cmp(&a.0));
    axes.iter().map(|(_, c)| *c).collect()
}

impl Default for Orientation {
    fn default() -> Self {
        Orientation {
            origin: [0.0; 3],
            directions: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }
}

/// A scalar volume on a regular grid.
///
/// Voxel (i, j, k) sits at the point (i·sx, j·sy, k·sz): the volume's box
/// spans from the first to the last voxel centre, so its physical size is
/// (dims − 1) × spacing (the VTK convention).
#[derive(Clone, Debug)]
pub struct Volume {
    /// A short name for messages and titles (the file stem).
    pub name: String,
    /// Voxels along x, y and z, each 1 to `MAX_AXIS`.
    pub dims: [usize; 3],
    /// Distance between voxel centres along x, y and z, in physical units (mm in
    /// medical files); finite and positive.
    pub spacing: [f64; 3],
    /// The voxels. Their statistics (`value_range`, `threshold`) are made
    /// from them on first use and kept: after changing them, call
    /// `forget_statistics`.
    pub data: VoxelData,
    /// The value range and threshold, made on first use (reading a volume
    /// does not wait for them).
    stats: std::sync::OnceLock<Stats>,
    /// Where the volume sits in patient space; None when the file does not say.
    pub orientation: Option<Orientation>,
    /// What the reader has to say beside the voxels (other DICOM series,
    /// the level read from a pyramid, ...), as `voxray info` lists it.
    pub notes: Vec<(String, String)>,
}

impl Volume {
    /// Builds a volume, checking what every renderer relies on: each axis has
    /// 1 to `MAX_AXIS` voxels, the voxel count matches `dims` (computed
    /// without overflow), and the spacing is finite and positive.
    pub fn new(
        name: impl Into<String>,
        dims: [usize; 3],
        spacing: [f64; 3],
        data: VoxelData,
    ) -> Result<Volume> {
        let name = name.into();
        check_dims(&name, dims)?;
        let count = dims[0] * dims[1] * dims[2]; // cannot overflow: each ≤ 2^21 on a 64-bit target
        if count != data.len() {
            return Err(Error::invalid(format!(
                "{name}: {}×{}×{} voxels need {count} values, got {}",
                dims[0],
                dims[1],
                dims[2],
                data.len()
            )));
        }
        if let Some(p) = spacing_problem(spacing) {
            return Err(Error::invalid(format!("{name}: {p}")));
        }
        Ok(Volume {
            name,
            dims,
            spacing,
            data,
            stats: std::sync::OnceLock::new(),
            orientation: None,
            notes: Vec::new(),
        })
    }
    /// The same volume placed in patient space.
    pub fn with_orientation(mut self, orientation: Orientation) -> Result<Volume> {
        orientation.check(&self.name)?;
        self.orientation = Some(orientation);
        Ok(self)
    }
    /// A volume of f32 voxels with voxel (i, j, k) = `f(i, j, k)`, checked as `new` checks.
    pub fn from_f32(
        name: &str,
        dims: [usize; 3],
        spacing: [f64; 3],
        f: impl Fn(usize, usize, usize) -> f32,
    ) -> Result<Volume> {
        check_dims(name, dims)?;
        let mut v = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    v.push(f(i, j, k));
                }
            }
        }
        Volume::new(name, dims, spacing, VoxelData::F32(v.into()))
    }
    /// The voxels' stored type.
    pub fn scalar_type(&self) -> ScalarType {
        self.data.scalar_type()
    }
    /// Number of voxels: the product of `dims`.
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }
    /// Linear index of voxel (i, j, k) in `data` (x fastest).
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }
    /// Value of voxel (i, j, k), in data units.
    pub fn value(&self, i: usize, j: usize, k: usize) -> f64 {
        self.data.get_f64(self.index(i, j, k))
    }
    /// Physical size of the box: (dims − 1) × spacing.
    pub fn physical_size(&self) -> [f64; 3] {
        [0, 1, 2].map(|a| (self.dims[a].saturating_sub(1)) as f64 * self.spacing[a])
    }
    /// `physical_size` as a `Vec3`: the box from the origin that rays are cast through.
    pub fn box_size(&self) -> Vec3 {
        let s = self.physical_size();
        Vec3::new(s[0] as f32, s[1] as f32, s[2] as f32)
    }
    /// `spacing` as a `Vec3` (f32).
    pub fn spacing_vec(&self) -> Vec3 {
        Vec3::new(
            self.spacing[0] as f32,
            self.spacing[1] as f32,
            self.spacing[2] as f32,
        )
    }
    /// The length of one unit step: the smallest spacing.
    pub fn unit_step(&self) -> f64 {
        self.spacing[0].min(self.spacing[1]).min(self.spacing[2])
    }
    /// A histogram of `bins` equal bins over the value range (finite values only).
    pub fn histogram(&self, bins: usize) -> Vec<u64> {
        histogram(&self.data, self.value_range(), bins)
    }
    /// The smallest and largest finite voxel value, in data units ((0, 0)
    /// when there is none).
    pub fn value_range(&self) -> (f64, f64) {
        self.statistics().range
    }
    /// The value that best separates background from object (Otsu's
    /// threshold over a 256-bin histogram of the value range), in data
    /// units: where the default isovalue, and the default windows of
    /// composite and MinIP, start.
    pub fn threshold(&self) -> f64 {
        self.statistics().threshold
    }
    /// The next level of a resolution pyramid (OME-Zarr's and the bricked
    /// renderers'): halves every axis longer than one voxel, averaging each 2×2×2 block (the
    /// voxels that exist at odd edges); integers are rounded to nearest.
    pub fn halved(&self) -> Result<Volume> {
        let v = self;
        let [nx, ny, nz] = v.dims;
        let half = |n: usize| if n > 1 { n.div_ceil(2) } else { 1 };
        let (mx, my, mz) = (half(nx), half(ny), half(nz));
        let f = |n: usize| if n > 1 { 2 } else { 1 };
        let (fx, fy, fz) = (f(nx), f(ny), f(nz));
        let mut sums = vec![0f64; mx * my * mz];
        let mut counts = vec![0u8; mx * my * mz];
        crate::with_voxels!(&v.data, d => {
            for k in 0..nz {
                for j in 0..ny {
                    let row = nx * (j + ny * k);
                    let orow = mx * (j / fy + my * (k / fz));
                    for i in 0..nx {
                        let o = orow + i / fx;
                        sums[o] += Scalar::to_f64(d[row + i]);
                        counts[o] += 1;
                    }
                }
            }
        });
        let mean = sums
            .iter()
            .zip(counts.iter())
            .map(|(s, &c)| s / c.max(1) as f64);
        macro_rules! ints {
            ($t:ty, $variant:ident) => {
                VoxelData::$variant(
                    mean.map(|m| m.round().clamp(<$t>::MIN as f64, <$t>::MAX as f64) as $t)
                        .collect::<Vec<_>>()
                        .into(),
                )
            };
        }
        let data = match v.scalar_type() {
            ScalarType::I8 => ints!(i8, I8),
            ScalarType::U8 => ints!(u8, U8),
            ScalarType::I16 => ints!(i16, I16),
            ScalarType::U16 => ints!(u16, U16),
            ScalarType::I32 => ints!(i32, I32),
            ScalarType::U32 => ints!(u32, U32),
            ScalarType::F32 => VoxelData::F32(mean.map(|m| m as f32).collect::<Vec<_>>().into()),
            ScalarType::F64 => VoxelData::F64(mean.collect::<Vec<_>>().into()),
        };
        let spacing = [
            v.spacing[0] * fx as f64,
            v.spacing[1] * fy as f64,
            v.spacing[2] * fz as f64,
        ];
        Volume::new(v.name.clone(), [mx, my, mz], spacing, data)
    }
    /// The same voxels with another volume's statistics (value range and
    /// threshold): for a coarse level standing in for the whole volume,
    /// whose defaults and sliders must be the whole volume's.
    pub fn with_statistics(self, range: (f64, f64), threshold: f64) -> Volume {
        let stats = std::sync::OnceLock::new();
        let _ = stats.set(Stats { range, threshold });
        Volume { stats, ..self }
    }
    /// Drops the statistics made from `data`, for after it was changed.
    pub fn forget_statistics(&mut self) {
        self.stats = std::sync::OnceLock::new();
    }
    fn statistics(&self) -> Stats {
        *self.stats.get_or_init(|| Stats::of(&self.data))
    }
}

/// Equal volumes: the same name, grid, voxels, orientation and notes (the
/// statistics follow from the voxels).
impl PartialEq for Volume {
    fn eq(&self, o: &Volume) -> bool {
        self.name == o.name
            && self.dims == o.dims
            && self.spacing == o.spacing
            && self.data == o.data
            && self.orientation == o.orientation
            && self.notes == o.notes
    }
}

/// What the defaults are made from: the value range and Otsu's threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Stats {
    range: (f64, f64),
    threshold: f64,
}

/// Voxels a parallel pass takes at a time.
const CHUNK: usize = 1 << 20;

/// The value range and Otsu threshold (`Volume::value_range`,
/// `Volume::threshold`) of integer voxels given as counts: `counts[i]`
/// voxels hold the value `i − offset`. What a writer that never holds the
/// volume whole (`formats::zarr::write_planes`) finds them from.
pub fn statistics_of_counts(counts: &[u64], offset: i64) -> ((f64, f64), f64) {
    let lo = counts.iter().position(|&c| c > 0);
    let hi = counts.iter().rposition(|&c| c > 0);
    let range = match (lo, hi) {
        (Some(lo), Some(hi)) => ((lo as i64 - offset) as f64, (hi as i64 - offset) as f64),
        _ => (0.0, 0.0),
    };
    let mut h = vec![0u64; 256];
    let scale = bin_scale(range, 256);
    for (i, &c) in counts.iter().enumerate().filter(|(_, &c)| c > 0) {
        h[bin((i as i64 - offset) as f64, range.0, scale, 256)] += c;
    }
    (range, otsu(&h, range))
}

impl Stats {
    fn of(data: &VoxelData) -> Stats {
        // 8- and 16-bit voxels: one pass counting every value, from which the
        // range and the 256-bin histogram follow exactly as the general path
        // would bin them.
        macro_rules! exact {
            ($v:expr, $t:ty) => {{
                let offset = -(<$t>::MIN as i64);
                let n = (<$t>::MAX as i64 + offset + 1) as usize;
                let counts = $v
                    .par_chunks(CHUNK)
                    .map(|c| {
                        let mut h = vec![0u64; n];
                        for &x in c {
                            h[(x as i64 + offset) as usize] += 1;
                        }
                        h
                    })
                    .reduce(|| vec![0u64; n], add_counts);
                let (range, threshold) = statistics_of_counts(&counts, offset);
                Stats { range, threshold }
            }};
        }
        match data {
            VoxelData::U8(v) => exact!(v, u8),
            VoxelData::I8(v) => exact!(v, i8),
            VoxelData::U16(v) => exact!(v, u16),
            VoxelData::I16(v) => exact!(v, i16),
            _ => {
                let range = finite_range(data).unwrap_or((0.0, 0.0));
                Stats {
                    range,
                    threshold: otsu(&histogram(data, range, 256), range),
                }
            }
        }
    }
}

fn add_counts(mut a: Vec<u64>, b: Vec<u64>) -> Vec<u64> {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
    a
}

fn bin_scale(range: (f64, f64), bins: usize) -> f64 {
    let (lo, hi) = range;
    if hi > lo {
        bins as f64 / (hi - lo)
    } else {
        0.0
    }
}

/// The bin of value `x` (finite) among `bins` over a range from `lo`.
#[inline(always)]
fn bin(x: f64, lo: f64, scale: f64, bins: usize) -> usize {
    (((x - lo) * scale) as usize).min(bins - 1)
}

/// What is wrong with `dims`, if anything: each axis holds 1 to `MAX_AXIS` voxels.
pub fn dims_problem(dims: [usize; 3]) -> Option<String> {
    (0..3)
        .find(|&a| dims[a] == 0 || dims[a] > MAX_AXIS)
        .map(|a| {
            format!(
                "{}×{}×{} voxels: the {} axis must hold 1 to {MAX_AXIS} voxels",
                dims[0],
                dims[1],
                dims[2],
                ["x", "y", "z"][a]
            )
        })
}

/// What is wrong with `spacing`, if anything: finite and positive along each axis.
pub fn spacing_problem(spacing: [f64; 3]) -> Option<String> {
    (0..3)
        .find(|&a| !(spacing[a].is_finite() && spacing[a] > 0.0 && spacing[a] < 1e12))
        .map(|a| {
            format!(
                "spacing along {} must be a positive number, got {}",
                ["x", "y", "z"][a],
                spacing[a]
            )
        })
}

/// `dims_problem` as an error naming the volume.
pub fn check_dims(name: &str, dims: [usize; 3]) -> Result<()> {
    match dims_problem(dims) {
        Some(p) => Err(Error::invalid(format!("{name}: {p}"))),
        None => Ok(()),
    }
}

/// The smallest and largest finite value of `data` (None without one), as
/// `Volume::value_range` finds them: what a volume held in parts (a
/// cluster's chunks) combines into the whole one's.
pub fn finite_range(data: &VoxelData) -> Option<(f64, f64)> {
    let range = with_voxels!(data, v => v
        .par_chunks(CHUNK)
        .map(|c| {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for x in c {
                let x = x.to_f64();
                if x.is_finite() {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            (lo, hi)
        })
        .reduce(|| (f64::INFINITY, f64::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1))));
    (range.0 <= range.1).then_some(range)
}

/// A histogram of `bins` equal bins over `range` (finite values only), in
/// parallel: the threshold's; summed over a volume's parts, the whole one's.
pub fn histogram(data: &VoxelData, range: (f64, f64), bins: usize) -> Vec<u64> {
    let bins = bins.max(1);
    let scale = bin_scale(range, bins);
    with_voxels!(data, v => v
        .par_chunks(CHUNK)
        .map(|c| {
            let mut h = vec![0u64; bins];
            for x in c {
                let x = x.to_f64();
                if x.is_finite() {
                    h[bin(x, range.0, scale, bins)] += 1;
                }
            }
            h
        })
        .reduce(|| vec![0u64; bins], add_counts))
}

/// Otsu's threshold: the bin boundary that maximises the between-class
/// variance of the histogram `h` over `range`, in data units. A constant
/// volume gives its value.
pub fn otsu(h: &[u64], range: (f64, f64)) -> f64 {
    let (lo, hi) = range;
    let n = h.len();
    let total: f64 = h.iter().map(|&c| c as f64).sum();
    if !(hi > lo) || total == 0.0 || n < 2 {
        return lo;
    }
    let sum_all: f64 = h
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut sum0) = (0.0f64, 0.0f64);
    let (mut best, mut best_k) = (-1.0f64, 1usize);
    // Class 0 holds bins 0..k, class 1 bins k..n.
    for k in 1..n {
        w0 += h[k - 1] as f64;
        sum0 += (k - 1) as f64 * h[k - 1] as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_k = k;
        }
    }
    lo + (hi - lo) * best_k as f64 / n as f64
}

/// `Volume::value_range` and `Volume::threshold` found plane by plane, for
/// a volume never held whole (a memory-mapped file's pyramid, a streaming
/// conversion): the same numbers. 8- and 16-bit voxels need one pass
/// (every value counted); wider types two (`second_pass`: the range first,
/// then the 256-bin histogram over it).
pub struct StatsBuilder {
    offset: i64,
    /// 8/16-bit: counts by value, four lanes of them one after another; wide
    /// types: the histogram (second pass).
    counts: Vec<u64>,
    range: (f64, f64),
    second: bool,
    wide: bool,
}

impl StatsBuilder {
    /// For voxels of type `ty`.
    pub fn new(ty: ScalarType) -> StatsBuilder {
        let exact = |min: i64, max: i64| (-min, (max - min + 1) as usize);
        let (offset, n, wide) = match ty {
            ScalarType::U8 => (0, 256, false),
            ScalarType::I8 => (128, 256, false),
            ScalarType::U16 => (0, 65536, false),
            ScalarType::I16 => {
                let (o, n) = exact(i16::MIN as i64, i16::MAX as i64);
                (o, n, false)
            }
            _ => (0, 0, true),
        };
        StatsBuilder {
            offset,
            counts: vec![0; 4 * n],
            range: (f64::INFINITY, f64::NEG_INFINITY),
            second: false,
            wide,
        }
    }
    /// Whether the planes must be given again after `first_pass_done`.
    pub fn needs_second_pass(&self) -> bool {
        self.wide
    }
    /// Ends the first pass (wide types: the histogram's range is now known).
    pub fn first_pass_done(&mut self) {
        if self.wide {
            if self.range.0 > self.range.1 {
                self.range = (0.0, 0.0);
            }
            self.counts = vec![0; 256];
            self.second = true;
        }
    }
    /// Some voxels, in either pass.
    pub fn add<T: Scalar>(&mut self, voxels: &[T]) {
        if !self.wide {
            // Four histograms, one per lane: runs of equal values (most
            // volumes) would otherwise wait on one counter's last increment.
            let n = self.counts.len() / 4;
            let (c0, rest) = self.counts.split_at_mut(n);
            let (c1, rest) = rest.split_at_mut(n);
            let (c2, c3) = rest.split_at_mut(n);
            let at = |x: T| (x.to_f64() as i64 + self.offset) as usize;
            let mut quads = voxels.chunks_exact(4);
            for q in &mut quads {
                c0[at(q[0])] += 1;
                c1[at(q[1])] += 1;
                c2[at(q[2])] += 1;
                c3[at(q[3])] += 1;
            }
            for &x in quads.remainder() {
                c0[at(x)] += 1;
            }
        } else if !self.second {
            for &x in voxels {
                let x = x.to_f64();
                if x.is_finite() {
                    self.range.0 = self.range.0.min(x);
                    self.range.1 = self.range.1.max(x);
                }
            }
        } else {
            let scale = bin_scale(self.range, 256);
            for &x in voxels {
                let x = x.to_f64();
                if x.is_finite() {
                    self.counts[bin(x, self.range.0, scale, 256)] += 1;
                }
            }
        }
    }
    /// The value range and threshold.
    pub fn finish(self) -> ((f64, f64), f64) {
        if self.wide {
            (self.range, otsu(&self.counts, self.range))
        } else {
            let n = self.counts.len() / 4;
            let counts: Vec<u64> = (0..n)
                .map(|i| (0..4).map(|l| self.counts[l * n + i]).sum())
                .collect();
            statistics_of_counts(&counts, self.offset)
        }
    }
}

/// A stored voxel type in generic code over planes: its type, and the value
/// a 2×2×2 average rounds to (`Volume::halved`'s rule: integers to nearest,
/// clamped to the type; floats as computed).
pub trait Pixel: Scalar + PartialEq {
    /// The type.
    const TYPE: ScalarType;
    /// The voxel an average `m` gives.
    fn from_mean(m: f64) -> Self;
    /// A vector of them as voxel data.
    fn into_data(v: Vec<Self>) -> VoxelData;
    /// A value from little-endian bytes (`size()` of them).
    fn from_le(b: &[u8]) -> Self;
}

macro_rules! pixel_int {
    ($($t:ty => $variant:ident),*) => {$(
        impl Pixel for $t {
            const TYPE: ScalarType = ScalarType::$variant;
            fn from_mean(m: f64) -> Self {
                m.round().clamp(<$t>::MIN as f64, <$t>::MAX as f64) as $t
            }
            fn into_data(v: Vec<Self>) -> VoxelData {
                VoxelData::$variant(v.into())
            }
            fn from_le(b: &[u8]) -> Self {
                <$t>::from_le_bytes(b.try_into().expect("the type's size"))
            }
        }
    )*};
}
pixel_int!(i8 => I8, u8 => U8, i16 => I16, u16 => U16, i32 => I32, u32 => U32);

impl Pixel for f32 {
    const TYPE: ScalarType = ScalarType::F32;
    fn from_mean(m: f64) -> Self {
        m as f32
    }
    fn into_data(v: Vec<Self>) -> VoxelData {
        VoxelData::F32(v.into())
    }
    fn from_le(b: &[u8]) -> Self {
        f32::from_le_bytes(b.try_into().expect("4 bytes"))
    }
}

impl Pixel for f64 {
    const TYPE: ScalarType = ScalarType::F64;
    fn from_mean(m: f64) -> Self {
        m
    }
    fn into_data(v: Vec<Self>) -> VoxelData {
        VoxelData::F64(v.into())
    }
    fn from_le(b: &[u8]) -> Self {
        f64::from_le_bytes(b.try_into().expect("8 bytes"))
    }
}
