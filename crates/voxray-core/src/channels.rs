//! Several volumes of one grid in one ray: up to `MAX_CHANNELS` channels
//! (intensities with their own transfer function and window, or one label
//! volume), sampled at the same points and mixed per sample, so that depth
//! order is right (drawing one volume after another is not).
//!
//! The mixing rule (both renderers): composite takes each channel's table
//! entry at the sample, opacity-corrected for the step as one volume's
//! are, and adds them: α = Σ αᵢ and premultiplied colour Σ αᵢ·cᵢ; where
//! Σ αᵢ passes 1 every αᵢ is scaled by 1 / Σ αᵢ (the sample is opaque, its
//! colour the opacity-weighted mean). A channel whose entry is transparent
//! adds exactly nothing, so channels of disjoint support give each one's
//! own picture. MIP and MinIP take each channel's extremum along the ray
//! and add the colours their tables give them (clamped to 1).
//!
//! A label volume holds integers; its distinct non-zero values become
//! indices 1..=`MAX_LABELS` into a table of one colour and opacity per label
//! (0 is no label), sampled with the nearest voxel (labels do not
//! interpolate) and looked up by index; a hidden label has opacity 0.

use crate::blocks::Blocks;
use crate::error::{Error, Result};
use crate::math::WindowMap;
use crate::tf::{ColorPoint, OpacityPoint, TransferFunction, TABLE_SIZE};
use crate::volume::{Scalar, Volume, VoxelData};
use crate::Mode;

/// The most channels one frame mixes (the renderer's volume among them).
pub const MAX_CHANNELS: usize = 4;
/// The most distinct labels a label volume may hold.
pub const MAX_LABELS: usize = 255;

/// The colours of the default transfer functions of channels 1, 2 and 3
/// (a ramp from transparent black), after the usual fluorescence colours.
pub const CHANNEL_COLORS: [[f32; 3]; 3] = [[0.1, 1.0, 0.2], [1.0, 0.2, 1.0], [0.1, 0.9, 1.0]];

/// What a channel's values are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChannelKind {
    /// Intensities: trilinear samples through a transfer function.
    Intensity,
    /// Label indices: nearest samples through the label table.
    Labels,
}

/// A label volume: each voxel the index of its label (0: none), with the
/// label value each index stands for.
#[derive(Clone, Debug)]
pub struct LabelVolume {
    /// Indices 0..=`labels.len()`, as 8-bit voxels.
    pub volume: Volume,
    /// `labels[i − 1]` is index i's label value, increasing.
    pub labels: Vec<i64>,
}

impl LabelVolume {
    /// The label volume of `volume`'s integer values (0 is no label).
    /// Errors name the volume: a value that is not a whole number, or more
    /// than `MAX_LABELS` distinct labels.
    pub fn from_volume(volume: &Volume) -> Result<LabelVolume> {
        crate::settings::check_volume(volume)?;
        let name = &volume.name;
        // The distinct values, found in one pass with a sorted vector kept small.
        let mut labels: Vec<i64> = Vec::new();
        let mut bad = None;
        crate::with_voxels!(&volume.data, v => {
            for s in v.iter() {
                let x = s.to_f64();
                if x == 0.0 {
                    continue;
                }
                if !(x.is_finite() && x.fract() == 0.0 && x.abs() < 9.0e15) {
                    bad = Some(x);
                    break;
                }
                let l = x as i64;
                if let Err(at) = labels.binary_search(&l) {
                    if labels.len() == MAX_LABELS {
                        return Err(Error::invalid(format!(
                            "{name}: a label volume holds at most {MAX_LABELS} distinct labels besides 0, this one more"
                        )));
                    }
                    labels.insert(at, l);
                }
            }
        });
        if let Some(x) = bad {
            return Err(Error::invalid(format!(
                "{name}: a label volume holds whole numbers, found {x}"
            )));
        }
        let mut index = Vec::new();
        index
            .try_reserve_exact(volume.data.len())
            .map_err(|_| Error::invalid(format!("{name}: no memory for its label indices")))?;
        crate::with_voxels!(&volume.data, v => {
            for s in v.iter() {
                let x = s.to_f64();
                index.push(if x == 0.0 { 0 } else { labels.binary_search(&(x as i64)).map_or(0, |i| i as u8 + 1) });
            }
        });
        let mut out = Volume::new(name.clone(), volume.dims, volume.spacing, VoxelData::U8(index.into()))?;
        out.orientation = volume.orientation.clone();
        Ok(LabelVolume { volume: out, labels })
    }
}

/// The default colour of label `value`: hues a golden angle apart, so
/// neighbouring labels differ, the same for the same value everywhere.
pub fn label_color(value: i64) -> [f32; 3] {
    let h = (value as f64 * 0.618_033_988_75).rem_euclid(1.0) * 6.0;
    let (s, v) = (0.65, 0.95);
    let i = h.floor();
    let f = h - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let rgb = match i as u32 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [rgb.0 as f32, rgb.1 as f32, rgb.2 as f32]
}

/// One channel's data, before it is packed.
pub enum Channel {
    /// An intensity volume.
    Intensity(Volume),
    /// A label volume.
    Labels(LabelVolume),
}

/// The channels a renderer holds, on one grid: channel 0 is the
/// renderer's own volume. Their values are packed four to a voxel, which
/// both renderers sample at once (one trilinear fetch gives every channel).
pub struct Channels {
    /// Voxels per axis (the renderer's volume's).
    pub dims: [usize; 3],
    /// Channels held, 1 to `MAX_CHANNELS`.
    pub count: usize,
    /// Per voxel (x fastest), each channel's value; lanes past `count` hold 0.
    pub data: Vec<[f32; 4]>,
    /// Per channel.
    pub kinds: Vec<ChannelKind>,
    /// Per channel, the name errors and panels give.
    pub names: Vec<String>,
    /// Per channel: value range and Otsu threshold, for the default windows.
    pub stats: Vec<(f64, f64, f64)>,
    /// Per channel: the label values of a label channel (empty otherwise).
    pub labels: Vec<Vec<i64>>,
    /// Per channel: its empty-space blocks (the same cells for all).
    pub blocks: Vec<Blocks>,
}

impl Channels {
    /// `main` (channel 0) and `extra` on its grid. Errors name the channel
    /// whose grid differs, or say there are too many.
    pub fn new(main: &Volume, extra: Vec<Channel>) -> Result<Channels> {
        crate::settings::check_volume(main)?;
        if extra.len() + 1 > MAX_CHANNELS {
            return Err(Error::invalid(format!(
                "at most {MAX_CHANNELS} channels render together, got {}",
                extra.len() + 1
            )));
        }
        let mut vols: Vec<(&Volume, ChannelKind, Vec<i64>)> = vec![(main, ChannelKind::Intensity, Vec::new())];
        for c in &extra {
            vols.push(match c {
                Channel::Intensity(v) => (v, ChannelKind::Intensity, Vec::new()),
                Channel::Labels(l) => (&l.volume, ChannelKind::Labels, l.labels.clone()),
            });
        }
        if vols.iter().filter(|v| v.1 == ChannelKind::Labels).count() > 1 {
            return Err(Error::invalid("at most one label volume renders at a time"));
        }
        for (v, _, _) in &vols[1..] {
            crate::settings::check_volume(v)?;
            if v.dims != main.dims {
                let ([a, b, c], [x, y, z]) = (v.dims, main.dims);
                return Err(Error::invalid(format!(
                    "{}: {a}×{b}×{c} voxels, but {} has {x}×{y}×{z}: channels must share one grid",
                    v.name, main.name
                )));
            }
            let off = (0..3).any(|i| ((v.spacing[i] - main.spacing[i]) / main.spacing[i]).abs() > 1e-4);
            if off {
                let (s, m) = (v.spacing, main.spacing);
                return Err(Error::invalid(format!(
                    "{}: spacing {}×{}×{}, but {} has {}×{}×{}: channels must share one grid",
                    v.name, s[0], s[1], s[2], main.name, m[0], m[1], m[2]
                )));
            }
        }
        let n = main.data.len();
        let mut data: Vec<[f32; 4]> = Vec::new();
        data.try_reserve_exact(n).map_err(|_| {
            Error::invalid(format!(
                "{}: no memory for {} channels of {n} voxels ({} bytes)",
                main.name,
                vols.len(),
                n * 16
            ))
        })?;
        data.resize(n, [0.0; 4]);
        for (c, (v, _, _)) in vols.iter().enumerate() {
            crate::with_voxels!(&v.data, src => {
                for (d, s) in data.iter_mut().zip(src.iter()) {
                    d[c] = s.to_f32();
                }
            });
        }
        let mut blocks = Vec::new();
        for (v, _, _) in &vols {
            blocks.push(Blocks::new(v)?);
        }
        Ok(Channels {
            dims: main.dims,
            count: vols.len(),
            kinds: vols.iter().map(|v| v.1).collect(),
            names: vols.iter().map(|v| v.0.name.clone()).collect(),
            stats: vols
                .iter()
                .map(|(v, _, _)| {
                    let (lo, hi) = v.value_range();
                    (lo, hi, v.threshold())
                })
                .collect(),
            labels: vols.into_iter().map(|v| v.2).collect(),
            blocks,
            data,
        })
    }
}

/// How one channel beyond the first is drawn (`RenderSettings::channels`,
/// in the order the renderer holds them). Every field optional.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelSettings {
    /// Whether the channel takes part.
    pub visible: bool,
    /// Intensity: its transfer function (default a ramp from transparent
    /// black to its colour in `CHANNEL_COLORS`).
    pub transfer_function: Option<TransferFunction>,
    /// Intensity: its window, in its data units (defaults as the first
    /// channel's: from its threshold to its maximum in composite, its range in MIP).
    pub window: Option<(f32, f32)>,
    /// Labels: the opacity of each label per unit step.
    pub label_opacity: f32,
    /// Labels: the label values not drawn.
    pub hidden_labels: Vec<i64>,
}

impl Default for ChannelSettings {
    fn default() -> Self {
        ChannelSettings {
            visible: true,
            transfer_function: None,
            window: None,
            label_opacity: 0.5,
            hidden_labels: Vec::new(),
        }
    }
}

impl ChannelSettings {
    /// Checks what does not depend on the channel's data; `i` is its
    /// number (1 for the first beyond the renderer's volume).
    pub fn validate(&self, i: usize) -> Result<()> {
        if let Some((lo, hi)) = self.window {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(Error::invalid(format!(
                    "channel {i}: the window must be MIN:MAX with MIN ≤ MAX, got {lo}:{hi}"
                )));
            }
        }
        if !(0.0..=1.0).contains(&self.label_opacity) {
            return Err(Error::invalid(format!(
                "channel {i}: the label opacity must be in [0, 1], got {}",
                self.label_opacity
            )));
        }
        Ok(())
    }
}

/// The default transfer function of channel `i` (1 to 3).
pub fn default_tf(i: usize) -> TransferFunction {
    let rgb = CHANNEL_COLORS[(i.max(1) - 1) % CHANNEL_COLORS.len()];
    TransferFunction {
        name: format!("channel {i}"),
        colors: vec![ColorPoint { x: 0.0, rgb: [0.0; 3] }, ColorPoint { x: 1.0, rgb }],
        opacity: vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(1.0, 1.0)],
    }
}

/// One channel resolved for a frame: what each sample of it reads.
#[derive(Clone, Debug)]
pub struct ResolvedChannel {
    /// Intensities or labels.
    pub kind: ChannelKind,
    /// Whether it takes part.
    pub visible: bool,
    /// Its window (labels: 0..255, the index itself).
    pub window: (f32, f32),
    /// `WindowMap` of the window.
    pub map: WindowMap,
    /// Composite: α with the exponent and the step's correction, as the
    /// first channel's; labels: entry i is label index i's. MIP, MinIP:
    /// the colours the extremum is shown through.
    pub table: [[f32; 4]; TABLE_SIZE],
    /// MIP, MinIP: colour through `table` (else grey).
    pub colorize: bool,
    /// MIP, MinIP: only samples in this range take part.
    pub clip_range: (f32, f32),
}

impl ResolvedChannel {
    /// A label sample's table entry: the entry of its index (a whole number
    /// from nearest sampling), not an interpolation between two labels.
    #[inline(always)]
    pub fn label_entry(&self, v: f32) -> [f32; 4] {
        self.table[(v.max(0.0) as usize).min(TABLE_SIZE - 1)]
    }

    /// MIP, MinIP: the colour of windowed value t in [0, 1].
    #[inline]
    pub fn value_color(&self, t: f32) -> [f32; 3] {
        if self.colorize {
            let c = crate::math::table_lookup(&self.table, t * 255.0);
            [c[0], c[1], c[2]]
        } else {
            [t, t, t]
        }
    }
}

/// The channels of a frame: channel 0 from `r` (the first channel's
/// settings, resolved), the others from `settings.channels` (missing ones
/// take the defaults). Errors name what cannot be mixed.
pub fn resolve(
    settings: &crate::RenderSettings,
    r: &crate::Resolved,
    channels: &Channels,
) -> Result<Vec<ResolvedChannel>> {
    if channels.count < 2 {
        return Ok(Vec::new());
    }
    let extra = channels.count - 1;
    if settings.channels.len() > extra {
        return Err(Error::invalid(format!(
            "the settings describe {} channels beyond the first, the renderer holds {extra}",
            settings.channels.len()
        )));
    }
    // Every channel beyond the first hidden: the first alone, in any mode.
    if settings.channels.len() == extra && settings.channels.iter().all(|c| !c.visible) {
        return Ok(Vec::new());
    }
    let mode = settings.mode;
    if !matches!(mode, Mode::Composite | Mode::Mip | Mode::Minip) {
        return Err(Error::invalid(format!(
            "several channels mix in --mode composite, mip and minip; --mode {} draws one volume",
            mode.name()
        )));
    }
    if settings.preintegrated && mode == Mode::Composite {
        return Err(Error::invalid(
            "pre-integration (--preintegrated) takes one channel: render several without it",
        ));
    }
    if settings.interpolation == crate::Interpolation::Cubic {
        return Err(Error::invalid(
            "cubic interpolation (--interp cubic) takes one channel: use --interp linear with several",
        ));
    }
    let shown = |i: usize| settings.channels.get(i - 1).is_none_or(|c| c.visible);
    let labels_shown = (1..channels.count).any(|i| channels.kinds[i] == ChannelKind::Labels && shown(i));
    if mode != Mode::Composite && labels_shown {
        return Err(Error::invalid(format!(
            "a label volume is drawn in --mode composite, not --mode {}",
            mode.name()
        )));
    }
    let (lo0, hi0) = r.window.unwrap_or((0.0, 1.0));
    let mut out = vec![ResolvedChannel {
        kind: ChannelKind::Intensity,
        visible: true,
        window: (lo0, hi0),
        map: WindowMap::new(lo0, hi0),
        table: r.table,
        colorize: r.colorize,
        clip_range: r.clip_range,
    }];
    let default = ChannelSettings::default();
    for i in 1..channels.count {
        let cs = settings.channels.get(i - 1).unwrap_or(&default);
        cs.validate(i)?;
        let (vmin, vmax, threshold) = channels.stats[i];
        let f = |v: f64| v.clamp(f32::MIN as f64, f32::MAX as f64) as f32;
        let (vmin, vmax) = (f(vmin), f(vmax));
        let threshold = f(threshold).clamp(vmin, vmax);
        let correct = |table: &mut [[f32; 4]; TABLE_SIZE]| {
            if mode == Mode::Composite {
                for e in table.iter_mut() {
                    e[3] = e[3].powf(settings.alpha_exponent);
                    if settings.opacity_correction {
                        e[3] = crate::math::correct_opacity(e[3], settings.step);
                    }
                }
            }
        };
        let rc = match channels.kinds[i] {
            ChannelKind::Labels => {
                let mut table = [[0.0f32; 4]; TABLE_SIZE];
                for (k, &label) in channels.labels[i].iter().enumerate() {
                    if !cs.hidden_labels.contains(&label) {
                        let c = label_color(label);
                        table[k + 1] = [c[0], c[1], c[2], cs.label_opacity];
                    }
                }
                correct(&mut table);
                ResolvedChannel {
                    kind: ChannelKind::Labels,
                    visible: cs.visible,
                    window: (0.0, 255.0),
                    map: WindowMap::new(0.0, 255.0),
                    table,
                    colorize: true,
                    clip_range: (f32::NEG_INFINITY, f32::INFINITY),
                }
            }
            ChannelKind::Intensity => {
                let tf_used = cs.transfer_function.clone().unwrap_or_else(|| default_tf(i));
                let mut table = tf_used.bake();
                if table.iter().flatten().any(|v| !(0.0..=1.0).contains(v)) {
                    return Err(Error::invalid(format!(
                        "channel {i}: transfer function '{}' has colours or opacities outside [0, 1] (or not numbers)",
                        tf_used.name
                    )));
                }
                correct(&mut table);
                let window = cs.window.unwrap_or(match mode {
                    Mode::Composite => (threshold, vmax),
                    _ => (vmin, vmax),
                });
                ResolvedChannel {
                    kind: ChannelKind::Intensity,
                    visible: cs.visible,
                    window,
                    map: WindowMap::new(window.0, window.1),
                    table,
                    colorize: true,
                    clip_range: match mode {
                        Mode::Minip => (threshold, f32::INFINITY),
                        _ => (f32::NEG_INFINITY, f32::INFINITY),
                    },
                }
            }
        };
        out.push(rc);
    }
    Ok(out)
}

/// Per block, whether no channel can draw anything there (composite): the
/// blocks every visible channel finds transparent under its table.
pub fn transparent_mask(channels: &Channels, resolved: &[ResolvedChannel]) -> Vec<bool> {
    let mut mask = vec![true; channels.blocks[0].min.len()];
    for (c, rc) in resolved.iter().enumerate() {
        if !rc.visible {
            continue;
        }
        let blocks = &channels.blocks[c];
        let m = match rc.kind {
            ChannelKind::Intensity => blocks.transparent_mask(&rc.table, rc.window),
            // Labels read one entry, their index's (no interpolation between
            // entries, so no margin): transparent where every index the block
            // holds has opacity 0.
            ChannelKind::Labels => blocks
                .min
                .iter()
                .zip(&blocks.max)
                .map(|(&lo, &hi)| {
                    let (lo, hi) = (lo.max(0.0).floor() as usize, (hi.max(0.0).ceil() as usize).min(TABLE_SIZE - 1));
                    (lo..=hi).all(|i| rc.table[i][3] <= 0.0)
                })
                .collect(),
        };
        for (a, b) in mask.iter_mut().zip(m) {
            *a &= b;
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vol(name: &str, dims: [usize; 3], values: Vec<f32>) -> Volume {
        Volume::new(name, dims, [1.0; 3], VoxelData::F32(values.into())).unwrap()
    }

    #[test]
    fn labels_become_indices_in_value_order() {
        let v = vol("seg", [2, 2, 2], vec![0.0, 7.0, 3.0, 3.0, 0.0, 1000.0, 7.0, 0.0]);
        let l = LabelVolume::from_volume(&v).unwrap();
        assert_eq!(l.labels, vec![3, 7, 1000]);
        let VoxelData::U8(i) = &l.volume.data else { panic!() };
        assert_eq!(i.to_vec(), vec![0, 2, 1, 1, 0, 3, 2, 0]);
        let e = LabelVolume::from_volume(&vol("half", [2, 2, 2], vec![0.5; 8])).unwrap_err();
        assert!(e.to_string().contains("half") && e.to_string().contains("whole numbers"), "{e}");
        let many: Vec<f32> = (0..300).map(|i| i as f32).collect();
        let e = LabelVolume::from_volume(&vol("many", [10, 10, 3], many)).unwrap_err();
        assert!(e.to_string().contains("at most 255"), "{e}");
    }

    #[test]
    fn channels_must_share_the_grid_and_pack_per_voxel() {
        let a = vol("a", [2, 2, 2], (0..8).map(|i| i as f32).collect());
        let b = vol("b", [2, 2, 2], (0..8).map(|i| 10.0 * i as f32).collect());
        let c = Channels::new(&a, vec![Channel::Intensity(b)]).unwrap();
        assert_eq!(c.count, 2);
        assert_eq!(c.data[3], [3.0, 30.0, 0.0, 0.0]);
        let odd = vol("odd", [2, 2, 3], vec![0.0; 12]);
        let e = Channels::new(&a, vec![Channel::Intensity(odd)]).err().unwrap();
        assert!(e.to_string().contains("odd") && e.to_string().contains("one grid"), "{e}");
        let five = (0..4).map(|_| Channel::Intensity(a.clone())).collect();
        assert!(Channels::new(&a, five).is_err());
    }

    #[test]
    fn label_colours_differ_and_repeat() {
        assert_eq!(label_color(5), label_color(5));
        assert_ne!(label_color(1), label_color(2));
        assert!(label_color(12345).iter().all(|c| (0.0..=1.0).contains(c)));
    }
}
