//! Volumes made from formulas: the exact test scenes (constant box, sphere,
//! ramp, slab) and the Marschner–Lobb benchmark volume.

use crate::error::{Error, Result};
use crate::volume::{Volume, VoxelData};

/// Every voxel `value`.
pub fn constant(dims: [usize; 3], spacing: [f64; 3], value: f32) -> Result<Volume> {
    Volume::from_f32("constant", dims, spacing, |_, _, _| value)
}

/// The signed distance to a sphere surface, positive inside: `radius − |p − centre|`
/// in physical units. The isosurface at 0 is the sphere; trilinear
/// interpolation of a distance field is nearly exact, so tests can check the
/// silhouette to a fraction of a voxel.
pub fn sphere_distance(dims: [usize; 3], spacing: [f64; 3], radius: f32) -> Result<Volume> {
    crate::volume::check_dims("sphere", dims)?;
    let c = [0, 1, 2].map(|a| (dims[a] - 1) as f64 * spacing[a] * 0.5);
    Volume::from_f32("sphere", dims, spacing, |i, j, k| {
        let p = [
            i as f64 * spacing[0] - c[0],
            j as f64 * spacing[1] - c[1],
            k as f64 * spacing[2] - c[2],
        ];
        radius - (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() as f32
    })
}

/// Cubes of 200 on 0 (uint8), each an empty-space-skipping block's cells
/// (`blocks::BLOCK` a side; the last of an axis takes the voxels left), set
/// where a hash of the block's coordinates says, about one block in `one_in`
/// (a power of two): opacity right past a transparent block's apron, and
/// skipping radii from 1 up (sparser cubes, wider radii), for the tests that
/// hold the skipping walks to the walk without.
pub fn block_cubes(dims: [usize; 3], spacing: [f64; 3], one_in: u32) -> Result<Volume> {
    crate::volume::check_dims("block cubes", dims)?;
    if !one_in.is_power_of_two() || one_in < 2 {
        return Err(Error::invalid(format!(
            "block cubes: one in {one_in} blocks set; give a power of two from 2"
        )));
    }
    let shift = 32 - one_in.trailing_zeros();
    let nb = crate::blocks::block_count(dims);
    let set = |b: [usize; 3]| {
        let h = (b[0] as u32).wrapping_mul(73_856_093)
            ^ (b[1] as u32).wrapping_mul(19_349_663)
            ^ (b[2] as u32).wrapping_mul(83_492_791);
        h.wrapping_mul(2_654_435_761) >> shift == 0
    };
    let mut v = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let b = [i, j, k];
                let b = [0, 1, 2].map(|a| (b[a] / crate::blocks::BLOCK).min(nb[a] - 1));
                v.push(if set(b) { 200u8 } else { 0 });
            }
        }
    }
    Volume::new("block_cubes", dims, spacing, VoxelData::U8(v.into()))
}

/// A linear ramp along `axis`: the voxel index along that axis times `slope`, plus `offset`.
pub fn ramp(dims: [usize; 3], axis: usize, slope: f32, offset: f32) -> Result<Volume> {
    Volume::from_f32("ramp", dims, [1.0; 3], |i, j, k| {
        [i, j, k][axis] as f32 * slope + offset
    })
}

/// The Marschner–Lobb test signal (fM = 6, α = 0.25) on [−1, 1]³ as uint8,
/// value = round(255·ρ), x fastest: byte for byte the volume of
/// `shared/bench/peers/volgen.py` (same linspace, same round-half-even).
/// `n` is the edge in voxels: 2 to 2048 (an 8 GiB volume).
pub fn marschner_lobb(n: usize) -> Result<Volume> {
    let planes = MarschnerLobb::new(n)?;
    let mut v = vec![0u8; n * n * n];
    for (k, plane) in v.chunks_exact_mut(n * n).enumerate() {
        planes.plane(k, plane);
    }
    Volume::new(
        format!("marschner_lobb_{n}"),
        [n, n, n],
        [1.0; 3],
        VoxelData::U8(v.into()),
    )
}

/// `marschner_lobb(n)` one z plane at a time, for volumes written without
/// being held whole (`formats::zarr::write_planes`): the same bytes.
pub struct MarschnerLobb {
    n: usize,
    /// cos(2π fM cos(π r / 2)) of each (x, y).
    radial: Vec<f64>,
}

impl MarschnerLobb {
    /// The field at `n`³ voxels (2 to 2048).
    pub fn new(n: usize) -> Result<MarschnerLobb> {
        if !(2..=2048).contains(&n) {
            return Err(Error::invalid(format!(
                "the Marschner–Lobb volume's edge must be 2 to 2048 voxels, got {n}"
            )));
        }
        let pi = std::f64::consts::PI;
        let mut radial = vec![0.0f64; n * n];
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (Self::coord(n, i), Self::coord(n, j));
                let r = (x * x + y * y).sqrt();
                radial[i + n * j] = (2.0 * pi * 6.0 * (pi * r / 2.0).cos()).cos();
            }
        }
        Ok(MarschnerLobb { n, radial })
    }
    /// numpy's linspace(−1, 1, n) at i.
    fn coord(n: usize, i: usize) -> f64 {
        if i + 1 == n {
            1.0
        } else {
            i as f64 * (2.0 / (n as f64 - 1.0)) - 1.0
        }
    }
    /// Plane `k` (x fastest) into `out` (n² bytes).
    pub fn plane(&self, k: usize, out: &mut [u8]) {
        let alpha = 0.25f64;
        let sz = (std::f64::consts::PI * Self::coord(self.n, k) / 2.0).sin();
        for (o, rr) in out.iter_mut().zip(&self.radial) {
            let rho = (1.0 - sz + alpha * (1.0 + rr)) / (2.0 * (1.0 + alpha));
            *o = (rho * 255.0).round_ties_even().clamp(0.0, 255.0) as u8;
        }
    }
}
