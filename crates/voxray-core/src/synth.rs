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
    if !(2..=2048).contains(&n) {
        return Err(Error::invalid(format!(
            "the Marschner–Lobb volume's edge must be 2 to 2048 voxels, got {n}"
        )));
    }
    let (fm, alpha) = (6.0f64, 0.25f64);
    let step = 2.0 / (n as f64 - 1.0);
    let coord = |i: usize| {
        if i + 1 == n {
            1.0
        } else {
            i as f64 * step - 1.0
        }
    };
    let pi = std::f64::consts::PI;
    let mut radial = vec![0.0f64; n * n];
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (coord(i), coord(j));
            let r = (x * x + y * y).sqrt();
            radial[i + n * j] = (2.0 * pi * fm * (pi * r / 2.0).cos()).cos();
        }
    }
    let mut v = Vec::with_capacity(n * n * n);
    for k in 0..n {
        let z = coord(k);
        let sz = (pi * z / 2.0).sin();
        for rr in &radial {
            let rho = (1.0 - sz + alpha * (1.0 + rr)) / (2.0 * (1.0 + alpha));
            v.push((rho * 255.0).round_ties_even().clamp(0.0, 255.0) as u8);
        }
    }
    Volume::new(
        format!("marschner_lobb_{n}"),
        [n, n, n],
        [1.0; 3],
        VoxelData::U8(v.into()),
    )
}
