//! Picking: what lies under a point of the picture. The ray through it is
//! sampled as a frame samples it (the same segments from the clipped entry,
//! the same sampler and transfer function), and one sample stands for the
//! pixel: in composite the first at which the accumulated opacity reaches
//! one half, in MIP / MinIP the largest / smallest within the clip range, in
//! iso the surface (the isovalue's crossing, found as the frame finds it:
//! between the samples on either side, by bisection), in X-ray the
//! point where the line integral reaches half its total.

use crate::cubic::Cubic;
use crate::sampler::{Grid, Sampler};
use crate::CpuRenderer;
use std::ops::Deref;
use voxray_core::math::{table_lookup, RaySegments, WindowMap};
use voxray_core::{with_voxels, Camera, Mode, RenderSettings, Resolved, Result, Vec3, Volume};

/// The point that stands for a pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pick {
    /// Distance along the ray (world units).
    pub t: f32,
    /// World position: voxel (i, j, k) at (i·sx, j·sy, k·sz).
    pub position: Vec3,
    /// The position in voxel coordinates (fractional).
    pub index: [f32; 3],
    /// The voxel nearest to it.
    pub voxel: [usize; 3],
    /// The value there, read as the frame reads it (trilinear or nearest).
    pub value: f32,
    /// The position in the patient's LPS coordinates, where the file said
    /// where the volume lies.
    pub patient: Option<[f64; 3]>,
}

impl<V: Deref<Target = Volume>> CpuRenderer<V> {
    /// What lies under the point (`x`, `y`) of a `width`×`height` frame
    /// (pixels from the top left, fractions allowed: pixel (i, j)'s centre is
    /// (i + 0.5, j + 0.5)) rendered with `settings` through `camera`; None
    /// where the ray misses the (cut) volume or nothing there is picked.
    #[allow(clippy::too_many_arguments)]
    pub fn pick(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        x: f32,
        y: f32,
        width: u32,
        height: u32,
    ) -> Result<Option<Pick>> {
        let r = settings.resolve_frame(self.volume(), camera, width, height)?;
        let (o, d) = camera.ray_at(x, y, width as f32, height as f32);
        let Some((t0, t1)) = r.clip.ray(o, d) else {
            return Ok(None);
        };
        let v = self.volume();
        let dims = v.dims;
        let unit = v.unit_step() as f32;
        let seg = RaySegments::new(t0, t1, r.step * unit, 0.5, r.max_samples);
        // One sampler for the walk and the value at the point found.
        let found = with_voxels!(&v.data, vox => {
            if r.cubic {
                let cubic = Cubic::new(Grid::<_, true>::new(vox, dims)?, dims);
                choose(&cubic, &r, v, &seg, o, d)
            } else if r.linear {
                choose(&Grid::<_, true>::new(vox, dims)?, &r, v, &seg, o, d)
            } else {
                choose(&Grid::<_, false>::new(vox, dims)?, &r, v, &seg, o, d)
            }
        });
        let Some((t, value)) = found else { return Ok(None) };
        let position = o + d * t;
        let index = at_index(v, position);
        let voxel = [0, 1, 2].map(|a| (index[a].round().max(0.0) as usize).min(dims[a] - 1));
        let patient = v.orientation.as_ref().map(|or| {
            let mut p = or.origin;
            for (a, dir) in or.directions.iter().enumerate() {
                for (pc, dc) in p.iter_mut().zip(dir) {
                    *pc += index[a] as f64 * v.spacing[a] * dc;
                }
            }
            p
        });
        Ok(Some(Pick {
            t,
            position,
            index,
            voxel,
            value,
            patient,
        }))
    }
}

/// World → voxel coordinates.
fn at_index(v: &Volume, p: Vec3) -> [f32; 3] {
    let s = v.spacing_vec();
    [p.x / s.x, p.y / s.y, p.z / s.z]
}

/// The distance of the sample that stands for the ray, and the value there.
fn choose<S: Sampler>(
    sampler: &S,
    r: &Resolved,
    v: &Volume,
    seg: &RaySegments,
    o: Vec3,
    d: Vec3,
) -> Option<(f32, f32)> {
    let sample = |t: f32| sampler.sample(Vec3::from_array(at_index(v, o + d * t)));
    distance(r, seg, &sample).map(|t| (t, sample(t)))
}

/// The distance of the sample that stands for the ray, by the mode's rule.
fn distance(r: &Resolved, seg: &RaySegments, sample: &dyn Fn(f32) -> f32) -> Option<f32> {
    let ts = (0..seg.count).map(|k| seg.t(k));
    match r.mode {
        Mode::Composite => {
            let (lo, hi) = r.window?;
            let map = WindowMap::new(lo, hi);
            let mut trans = 1.0f32;
            for (k, t) in ts.enumerate() {
                let x = sample(t);
                if !map.contains(x) {
                    continue;
                }
                let mut a = table_lookup(&r.table, map.coord(x))[3];
                if k as u32 + 1 == seg.count && r.opacity_correction {
                    a = 1.0 - (1.0 - a).powf(seg.last / seg.dt);
                }
                trans *= 1.0 - a.clamp(0.0, 1.0);
                if trans <= 0.5 {
                    return Some(t);
                }
            }
            None
        }
        Mode::Mip | Mode::Minip => {
            let (lo, hi) = r.clip_range;
            let sign = if r.mode == Mode::Mip { 1.0 } else { -1.0 };
            let mut best: Option<(f32, f32)> = None;
            for t in ts {
                let x = sample(t);
                if !(x >= lo && x <= hi) {
                    continue;
                }
                // The first of equal extremes, as the frame keeps it.
                if best.is_none_or(|(b, _)| sign * x > sign * b) {
                    best = Some((x, t));
                }
            }
            best.map(|(_, t)| t)
        }
        Mode::Iso => {
            // The first change of side of the isovalue, refined by bisection
            // as the frame refines it.
            let iso = r.iso_value;
            let mut prev: Option<(f32, bool)> = None;
            for t in ts {
                let above = sample(t) >= iso;
                if let Some((tp, was)) = prev {
                    if was != above {
                        let (mut a, mut b) = (tp, t);
                        for _ in 0..10 {
                            let m = 0.5 * (a + b);
                            if (sample(m) >= iso) == was {
                                a = m;
                            } else {
                                b = m;
                            }
                        }
                        return Some(0.5 * (a + b));
                    }
                }
                prev = Some((t, above));
            }
            None
        }
        Mode::Xray => {
            let values: Vec<(f32, f32)> = (0..seg.count)
                .map(|k| (seg.t(k), sample(seg.t(k)) * seg.length(k)))
                .collect();
            let total: f32 = values.iter().map(|(_, w)| w).sum();
            if !(total > 0.0) {
                return None;
            }
            let mut sum = 0.0;
            for (t, w) in values {
                sum += w;
                if sum >= 0.5 * total {
                    return Some(t);
                }
            }
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use voxray_core::{synth, Projection, View};

    fn ortho(v: &Volume) -> Camera {
        let view = View {
            projection: Projection::Orthographic,
            ..View::default()
        };
        Camera::orbit(v.box_size(), &view, 1.0).unwrap()
    }

    #[test]
    fn picks_the_surface_the_maximum_and_half_the_integral() {
        // A ramp along z (value = z index): seen along z, the MIP is the far
        // (high z) or near end, the isosurface at 10 is the plane z = 10,
        // and half the X-ray integral of z over [0, 30] lies at z = 30/√2.
        let v = synth::ramp([11, 11, 31], 2, 1.0, 0.0).unwrap();
        let r = CpuRenderer::new(&v).unwrap();
        let cam = ortho(&v);
        let (w, h) = (32, 32);
        let at = |mode: Mode| {
            let s = RenderSettings {
                mode,
                iso_value: Some(10.0),
                window: (mode == Mode::Xray).then_some((0.0, 1000.0)),
                // MinIP's default range starts at the volume's threshold.
                clip_range: (mode == Mode::Minip).then_some((0.0, 30.0)),
                step: 0.25,
                ..RenderSettings::default()
            };
            r.pick(&s, &cam, 16.0, 16.0, w, h).unwrap().expect("a pick")
        };
        let iso = at(Mode::Iso);
        assert!((iso.position.z - 10.0).abs() < 1e-3 && (iso.value - 10.0).abs() < 1e-3, "{iso:?}");
        assert_eq!(iso.voxel, [5, 5, 10]);
        let mip = at(Mode::Mip);
        assert!(mip.value > 29.8, "{mip:?}");
        let minip = at(Mode::Minip);
        assert!(minip.value < 0.2, "{minip:?}");
        let xray = at(Mode::Xray);
        assert!((xray.position.z - 30.0 / 2f32.sqrt()).abs() < 0.3, "{xray:?}");
        // Composite through a flat 50 % opacity per step: the first sample
        // reaches one half.
        let mut s = RenderSettings {
            window: Some((0.0, 30.0)),
            ..RenderSettings::default()
        };
        s.transfer_function = Some(voxray_core::TransferFunction {
            name: "half".into(),
            colors: vec![],
            opacity: vec![
                voxray_core::tf::OpacityPoint::new(0.0, 0.5),
                voxray_core::tf::OpacityPoint::new(1.0, 0.5),
            ],
        });
        s.opacity_correction = false;
        let c = r.pick(&s, &cam, 16.0, 16.0, w, h).unwrap().unwrap();
        let near = [c.position.z, 30.0 - c.position.z].into_iter().fold(f32::INFINITY, f32::min);
        assert!(near < 0.5, "the first sample from whichever end the camera looks from: {c:?}");
        // A ray past the box, or cut away, picks nothing.
        assert!(r.pick(&s, &cam, 0.0, 0.0, w, h).unwrap().is_none());
        let cut = RenderSettings {
            clip_planes: vec![[1.0, 0.0, 0.0, -1.0]],
            ..s.clone()
        };
        assert!(r.pick(&cut, &cam, 16.0, 16.0, w, h).unwrap().is_none());
        assert!(r.pick(&s, &cam, 16.0, 16.0, w, h).unwrap().unwrap().patient.is_none());
    }
}
