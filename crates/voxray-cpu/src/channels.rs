//! Several channels in one ray (`voxray_core::channels`): the packed
//! four-channel grid, sampled once per sample for every channel, and the
//! composite and MIP/MinIP ops that mix them. raycast.wgsl's
//! `sample_channels`, `visit_channels` and `finish` mirror these.

use voxray_core::channels::{ChannelKind, Channels, ResolvedChannel};
use voxray_core::math::window_unit;
use voxray_core::{Mode, Vec3};

use crate::sampler::Point;
use crate::{lookup, RayContext, RayOp};
use voxray_core::math::RaySegments;

/// The packed channels as a sampler: trilinear per lane, nearest for a
/// label lane, clamped to the grid.
pub(crate) struct ChannelGrid<'a> {
    data: &'a [[f32; 4]],
    dims: [usize; 3],
    /// Lanes in use.
    pub(crate) count: usize,
    /// Per lane: read the nearest voxel (labels).
    nearest: [bool; 4],
}

impl<'a> ChannelGrid<'a> {
    pub(crate) fn new(c: &'a Channels) -> ChannelGrid<'a> {
        let mut nearest = [false; 4];
        for (i, k) in c.kinds.iter().enumerate() {
            nearest[i] = *k == ChannelKind::Labels;
        }
        ChannelGrid {
            data: &c.data,
            dims: c.dims,
            count: c.count,
            nearest,
        }
    }

    #[inline(always)]
    fn voxel(&self, x: usize, y: usize, z: usize) -> [f32; 4] {
        self.data[x + self.dims[0] * (y + self.dims[1] * z)]
    }

    /// Every channel's value at `p` (voxel-index coordinates).
    #[inline]
    pub(crate) fn sample(&self, p: Vec3) -> [f32; 4] {
        let d = self.dims;
        let m = [0, 1, 2].map(|a| (d[a] - 1) as f32);
        let c = [p.x.clamp(0.0, m[0]), p.y.clamp(0.0, m[1]), p.z.clamp(0.0, m[2])];
        // The cell's lower corner: floor(min(x, n − 1.5)) on [0, n − 1].
        let i = [0, 1, 2].map(|a| c[a].min(d[a] as f32 - 1.5) as usize);
        let f = [0, 1, 2].map(|a| c[a] - i[a] as f32);
        let (x, y, z) = (i[0], i[1], i[2]);
        let c000 = self.voxel(x, y, z);
        let c100 = self.voxel(x + 1, y, z);
        let c010 = self.voxel(x, y + 1, z);
        let c110 = self.voxel(x + 1, y + 1, z);
        let c001 = self.voxel(x, y, z + 1);
        let c101 = self.voxel(x + 1, y, z + 1);
        let c011 = self.voxel(x, y + 1, z + 1);
        let c111 = self.voxel(x + 1, y + 1, z + 1);
        let mut out = [0.0f32; 4];
        let near = if self.nearest.iter().any(|&n| n) {
            let n = [0, 1, 2].map(|a| ((c[a] + 0.5) as usize).min(d[a] - 1));
            self.voxel(n[0], n[1], n[2])
        } else {
            [0.0; 4]
        };
        for l in 0..4 {
            let c00 = c000[l] + (c100[l] - c000[l]) * f[0];
            let c10 = c010[l] + (c110[l] - c010[l]) * f[0];
            let c01 = c001[l] + (c101[l] - c001[l]) * f[0];
            let c11 = c011[l] + (c111[l] - c011[l]) * f[0];
            let c0 = c00 + (c10 - c00) * f[1];
            let c1 = c01 + (c11 - c01) * f[1];
            out[l] = if self.nearest[l] { near[l] } else { c0 + (c1 - c0) * f[2] };
        }
        out
    }

    /// Every channel's gradient at `p`, in data units per world unit:
    /// central differences one voxel either side.
    #[inline]
    pub(crate) fn gradient(&self, p: Vec3, inv_spacing: Vec3) -> [Vec3; 4] {
        let (dx, dy, dz) = (Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, 1.0));
        let (xa, xb) = (self.sample(p + dx), self.sample(p - dx));
        let (ya, yb) = (self.sample(p + dy), self.sample(p - dy));
        let (za, zb) = (self.sample(p + dz), self.sample(p - dz));
        std::array::from_fn(|l| {
            Vec3::new(
                (xa[l] - xb[l]) * (0.5 * inv_spacing.x),
                (ya[l] - yb[l]) * (0.5 * inv_spacing.y),
                (za[l] - zb[l]) * (0.5 * inv_spacing.z),
            )
        })
    }
}

/// Composite of several channels, mixed per sample (`voxray_core::channels`).
pub(crate) struct ChannelsCompositeOp<'c, 'a, S> {
    pub(crate) ctx: &'c RayContext<'a, S>,
    pub(crate) grid: &'c ChannelGrid<'a>,
    pub(crate) seg: &'c RaySegments,
    pub(crate) d: Vec3,
    pub(crate) rgb: [f32; 3],
    pub(crate) trans: f32,
    pub(crate) keep: f32,
    /// Samples `k < cap.1` are lit with `cap.0` (the cap).
    pub(crate) cap: (Vec3, u32),
}

impl<S: crate::Sampler> RayOp for ChannelsCompositeOp<'_, '_, S> {
    const STATIC: bool = true;
    const MASKED: bool = true;
    #[inline(always)]
    fn skippable(&self, b: usize) -> bool {
        self.ctx.transparent[b]
    }
    fn visit(&mut self, k: u32, p: Point) -> bool {
        let r = self.ctx.r;
        let q = p.vec3();
        let v = self.grid.sample(q);
        let (mut a, mut col) = ([0.0f32; 4], [[0.0f32; 3]; 4]);
        let mut sum = 0.0f32;
        let mut gradients: Option<[Vec3; 4]> = None;
        for (c, rc) in r.channels.iter().enumerate() {
            let Some(e) = entry(rc, v[c]) else { continue };
            let mut ac = e[3];
            if !(ac > 0.0) {
                continue;
            }
            if k + 1 == self.seg.count && r.opacity_correction {
                // The last, shorter segment, as one volume's.
                ac = 1.0 - (1.0 - ac).powf(self.seg.last / self.seg.dt);
            }
            let mut rgb = [e[0], e[1], e[2]];
            // Labels are drawn flat: a label field has no gradient to light by.
            if r.shade && rc.kind == ChannelKind::Intensity {
                let n = if k < self.cap.1 {
                    self.cap.0
                } else {
                    gradients.get_or_insert_with(|| self.grid.gradient(q, self.ctx.inv_spacing))[c]
                };
                rgb = r.phong.shade(rgb, n, self.d);
            }
            a[c] = ac;
            col[c] = rgb;
            sum += ac;
        }
        if !(sum > 0.0) {
            return true;
        }
        // Past full opacity the sample is opaque, its colour the weighted mean.
        let scale = if sum > 1.0 { 1.0 / sum } else { 1.0 };
        for c in 0..self.grid.count {
            if a[c] > 0.0 {
                let w = self.trans * (a[c] * scale);
                self.rgb[0] += w * col[c][0];
                self.rgb[1] += w * col[c][1];
                self.rgb[2] += w * col[c][2];
            }
        }
        self.trans *= 1.0 - sum.min(1.0);
        self.trans > self.keep
    }
}

/// A channel's table entry at value `v`, or None where it draws nothing
/// (not visible, outside its window).
#[inline(always)]
fn entry(rc: &ResolvedChannel, v: f32) -> Option<[f32; 4]> {
    if !rc.visible {
        return None;
    }
    match rc.kind {
        ChannelKind::Labels => Some(rc.label_entry(v)),
        ChannelKind::Intensity => {
            if !(v >= rc.window.0 && v <= rc.window.1) {
                return None;
            }
            Some(lookup(&rc.table, rc.map.coord(v)))
        }
    }
}

/// MIP or MinIP of several channels: each one's extremum.
pub(crate) struct ChannelsExtremumOp<'c> {
    pub(crate) grid: &'c ChannelGrid<'c>,
    pub(crate) channels: &'c [ResolvedChannel],
    pub(crate) max_mode: bool,
    pub(crate) best: [f32; 4],
}

impl RayOp for ChannelsExtremumOp<'_> {
    const STATIC: bool = true;
    fn skippable(&self, _b: usize) -> bool {
        false
    }
    fn visit(&mut self, _k: u32, p: Point) -> bool {
        let v = self.grid.sample(p.vec3());
        for (c, rc) in self.channels.iter().enumerate() {
            let x = v[c];
            if x >= rc.clip_range.0
                && x <= rc.clip_range.1
                && (if self.max_mode { x > self.best[c] } else { x < self.best[c] })
            {
                self.best[c] = x;
            }
        }
        true
    }
}

/// The pixel of a MIP or MinIP ray over several channels: the colours of
/// the visible channels' extrema added (a channel with no sample in its
/// range shows the bottom of its window), clamped to 1, opaque.
pub(crate) fn extremum_pixel(channels: &[ResolvedChannel], best: &[f32; 4]) -> [f32; 4] {
    let mut rgb = [0.0f32; 3];
    for (c, rc) in channels.iter().enumerate() {
        if !rc.visible {
            continue;
        }
        let t = if best[c].is_finite() {
            window_unit(best[c], rc.window.0, rc.window.1)
        } else {
            0.0
        };
        let col = rc.value_color(t);
        for i in 0..3 {
            rgb[i] += col[i];
        }
    }
    [rgb[0].min(1.0), rgb[1].min(1.0), rgb[2].min(1.0), 1.0]
}

/// The starting extremum per channel: none yet.
pub(crate) fn no_extremum(mode: Mode) -> [f32; 4] {
    [if mode == Mode::Mip { f32::NEG_INFINITY } else { f32::INFINITY }; 4]
}
