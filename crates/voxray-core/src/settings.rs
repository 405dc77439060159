//! Render settings: one type drives every renderer. `resolve` turns the
//! user's settings into what a renderer needs (defaults filled in from the
//! volume, the transfer function baked with alpha exponent and opacity
//! correction), so each renderer applies the same rules.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::math::Phong;
use crate::tf::{self, TransferFunction};
use crate::volume::Volume;

/// What a ray computes from its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Line integral of the samples (Riemann sum), windowed to grey.
    Xray,
    /// Maximum intensity projection.
    Mip,
    /// Minimum intensity projection.
    Minip,
    /// Front-to-back alpha compositing through the transfer function.
    Composite,
    /// First crossing of the isovalue, Phong shaded.
    Iso,
}

impl Mode {
    /// Every mode, in the order of the variants (as `--mode` lists them).
    pub const ALL: [Mode; 5] = [
        Mode::Xray,
        Mode::Mip,
        Mode::Minip,
        Mode::Composite,
        Mode::Iso,
    ];
    /// The lower-case name, as `--mode` and serde spell it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Xray => "xray",
            Mode::Mip => "mip",
            Mode::Minip => "minip",
            Mode::Composite => "composite",
            Mode::Iso => "iso",
        }
    }
    /// The mode named `s`, in any case and with its aliases (`x-ray`, `dvr`,
    /// `isosurface`, ...); None for any other word.
    pub fn parse(s: &str) -> Option<Mode> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xray" | "x-ray" => Mode::Xray,
            "mip" => Mode::Mip,
            "minip" => Mode::Minip,
            "composite" | "compositing" | "dvr" => Mode::Composite,
            "iso" | "isosurface" => Mode::Iso,
            _ => return None,
        })
    }
}

/// How a sample between voxel centres is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// The value of the voxel whose centre is nearest (ties round up).
    Nearest,
    /// Trilinear interpolation of the cell's eight voxels.
    Linear,
    /// The cubic B-spline of the 4×4×4 voxels around the sample, as eight
    /// trilinear fetches (`bspline`): smooth (it does not pass through the
    /// voxel values), for samples and shading gradients.
    Cubic,
}

impl Interpolation {
    /// The lower-case name, as `--interp` and serde spell it.
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::Nearest => "nearest",
            Interpolation::Linear => "linear",
            Interpolation::Cubic => "cubic",
        }
    }
}

/// Everything a renderer needs besides the volume and the camera. Serde
/// (JSON and the like): the field names below, enums in lower case, every
/// field optional (missing ones take `Default`'s values).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSettings {
    /// What each ray computes (default composite).
    pub mode: Mode,
    /// How samples are read between voxel centres (default linear).
    pub interpolation: Interpolation,
    /// Step along the ray in voxel units (1 = the smallest spacing).
    pub step: f32,
    /// Value window in data units. xray: the line-integral range shown as
    /// black..white (default 0..the image's maximum); mip/minip: the value range
    /// shown (default the data range); composite: the active value interval
    /// that the transfer function spans (outside it samples are transparent;
    /// default from the volume's threshold to its maximum, so the background
    /// is transparent).
    pub window: Option<(f32, f32)>,
    /// mip/minip: only samples in this range take part (default: all for
    /// mip; for minip those at or above the volume's threshold, so the
    /// background is not every ray's minimum).
    pub clip_range: Option<(f32, f32)>,
    /// Colour and opacity. None: grey (xray, mip, minip show grey; composite
    /// uses the "grey" preset).
    pub transfer_function: Option<TransferFunction>,
    /// α' = 1 − (1 − α)^step; off applies the table's α per sample as is.
    pub opacity_correction: bool,
    /// α^X before correction: above 1 makes the volume more transparent.
    pub alpha_exponent: f32,
    /// Stop a ray once its accumulated opacity reaches this (1 = never).
    pub early_termination: f32,
    /// Composite: gradient Phong shading.
    pub shade: bool,
    /// Composite: look each segment between two samples up in a
    /// pre-integrated table (`preint`) instead of taking each sample alone,
    /// so thin features of the transfer function show at coarse steps.
    /// Other modes ignore it.
    pub preintegrated: bool,
    /// The Phong terms for shaded composite and for iso.
    pub phong: Phong,
    /// Iso: the isovalue in data units (default the volume's Otsu threshold).
    pub iso_value: Option<f32>,
    /// Iso: surface colour (default the transfer function's colour at the
    /// isovalue, or light grey without a transfer function).
    pub iso_color: Option<[f32; 3]>,
    /// The colour the image is composited over, RGB 0..1 (default black).
    pub background: [f32; 3],
    /// Seed for jittering each ray's first sample; None = no jitter.
    pub jitter: Option<u64>,
    /// Jump over space that cannot change the picture. The image is the same
    /// either way; off exists to test that.
    pub empty_space_skipping: bool,
    /// Clip planes, at most `MAX_CLIP_PLANES`: each `[nx, ny, nz, d]` keeps
    /// the half-space n·x < d, x in world coordinates (voxel (i, j, k) at
    /// (i·sx, j·sy, k·sz)). Rays enter and leave where the planes cut them,
    /// so the cut is exact (no staircase).
    pub clip_planes: Vec<[f32; 4]>,
    /// The crop box in voxel indices, `[[x0, x1], [y0, y1], [z0, z1]]`
    /// (fractions allowed, within 0..=n−1 per axis); None: the whole volume.
    pub crop: Option<[[f32; 2]; 3]>,
    /// Cap the cut: where a ray enters through a clip plane or a crop face
    /// (not the volume's own face), light what lies there with that
    /// surface's normal, so the cut face looks solid. Iso: a ray that
    /// enters at or above the isovalue hits the cut face itself. Shaded
    /// composite: the first sample and those within `math::CAP_DEPTH` of the cut are lit
    /// with its normal instead of the gradient. Other modes ignore it.
    pub cap: bool,
    /// How the channels beyond the renderer's own volume are drawn, in the
    /// order it holds them (`channels`); missing ones take the defaults.
    /// The first channel is drawn with the settings above.
    pub channels: Vec<crate::channels::ChannelSettings>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            mode: Mode::Composite,
            interpolation: Interpolation::Linear,
            step: 0.5,
            window: None,
            clip_range: None,
            transfer_function: None,
            opacity_correction: true,
            alpha_exponent: 1.0,
            early_termination: 0.99,
            shade: false,
            preintegrated: false,
            phong: Phong::default(),
            iso_value: None,
            iso_color: None,
            background: [0.0; 3],
            jitter: None,
            empty_space_skipping: true,
            clip_planes: Vec::new(),
            crop: None,
            cap: false,
            channels: Vec::new(),
        }
    }
}

/// The most clip planes a frame may have (`RenderSettings::clip_planes`).
pub const MAX_CLIP_PLANES: usize = 6;

/// What is wrong with a clip plane `[nx, ny, nz, d]`, if anything: the one
/// rule `validate` and the front ends' parsers (`--clip-plane`) apply.
pub fn clip_plane_problem(p: &[f32; 4]) -> Option<&'static str> {
    if !p.iter().all(|v| v.is_finite()) {
        Some("needs finite numbers")
    } else if p[..3].iter().all(|v| *v == 0.0) {
        Some("needs a normal that is not zero")
    } else {
        None
    }
}

/// The first axis ("x", "y" or "z") of a crop box whose range is not
/// 0 ≤ LO < HI (finite), with that range: the rule `validate` and the front
/// ends' parsers (`--crop`) apply. Whether HI lies within the volume is
/// `resolve`'s to check.
pub fn crop_problem(c: &[[f32; 2]; 3]) -> Option<(&'static str, [f32; 2])> {
    ["x", "y", "z"]
        .into_iter()
        .zip(*c)
        .find(|(_, [lo, hi])| !(lo.is_finite() && hi.is_finite() && *lo >= 0.0 && lo < hi))
}

/// Settings resolved against a volume: what a renderer reads.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// What each ray computes.
    pub mode: Mode,
    /// Trilinear interpolation (also true for cubic, whose fetches are
    /// trilinear); false reads the nearest voxel.
    pub linear: bool,
    /// The cubic B-spline (`bspline`) over trilinear fetches.
    pub cubic: bool,
    /// Step along the ray in voxel units (times `Volume::unit_step` in world units).
    pub step: f32,
    /// The window; for xray None means "0 to the image's maximum", found by the renderer.
    pub window: Option<(f32, f32)>,
    /// mip/minip: only samples in this range take part (infinite ends when open).
    pub clip_range: (f32, f32),
    /// Baked table. For composite, α has the exponent and the step's opacity
    /// correction applied per entry; the renderer corrects only the last,
    /// shorter segment of each ray further.
    pub table: [[f32; 4]; tf::TABLE_SIZE],
    /// xray/mip/minip: colour the windowed value through the table (a
    /// transfer function was given) rather than grey.
    pub colorize: bool,
    /// Whether the table's α was opacity-corrected for the step; then the last,
    /// shorter segment of each ray is corrected for its own length.
    pub opacity_correction: bool,
    /// Stop a ray once its accumulated opacity reaches this (1 = never).
    pub early_termination: f32,
    /// Composite: gradient Phong shading.
    pub shade: bool,
    /// Composite with `RenderSettings::preintegrated`: the segment table
    /// for this transfer function and step (the renderers then look up each
    /// segment's two ends rather than `table` at each sample).
    pub preintegrated: Option<std::sync::Arc<crate::preint::Preintegrated>>,
    /// The Phong terms for shaded composite and for iso.
    pub phong: Phong,
    /// Iso: the isovalue in data units.
    pub iso_value: f32,
    /// Iso: the surface colour, RGB 0..1.
    pub iso_color: [f32; 3],
    /// The colour the image is composited over, RGB 0..1.
    pub background: [f32; 3],
    /// The jitter seed folded to 32 bits (`math::fold_seed`); None = no jitter.
    pub jitter_seed: Option<u32>,
    /// Jump over blocks that cannot change the picture (`blocks`).
    pub empty_space_skipping: bool,
    /// No ray takes more samples than this: the box diagonal over the step, plus 2.
    pub max_samples: u32,
    /// Where rays take samples: the crop box (the volume's box without one)
    /// and the clip planes, in world coordinates.
    pub clip: crate::math::Clip,
    /// Light the cut surfaces (`RenderSettings::cap`): iso and shaded composite.
    pub cap: bool,
    /// Several channels (`channels::resolve`, filled in by a renderer that
    /// holds them): each channel's window and table; empty for one volume.
    pub channels: Vec<crate::channels::ResolvedChannel>,
}

impl RenderSettings {
    /// The default settings in `mode`.
    pub fn new(mode: Mode) -> Self {
        RenderSettings {
            mode,
            ..Default::default()
        }
    }

    /// Checks every setting that does not depend on the volume (what
    /// `resolve` checks first; the gallery's presets are checked with it
    /// as they are read). Errors name the option and the value.
    pub fn validate(&self) -> Result<()> {
        if !(self.step.is_finite() && (MIN_STEP..=MAX_STEP).contains(&self.step)) {
            return Err(Error::invalid(format!(
                "step size must be a number from {MIN_STEP} to {MAX_STEP} voxels, got {}",
                self.step
            )));
        }
        let check_range = |what: &str, r: Option<(f32, f32)>| -> Result<()> {
            match r {
                Some((lo, hi)) if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
                    Err(Error::invalid(format!(
                        "{what} must be MIN:MAX with MIN ≤ MAX, got {lo}:{hi}"
                    )))
                }
                _ => Ok(()),
            }
        };
        check_range("window", self.window)?;
        check_range("clip range", self.clip_range)?;
        if !(self.alpha_exponent.is_finite()
            && self.alpha_exponent > 0.0
            && self.alpha_exponent <= 1000.0)
        {
            return Err(Error::invalid(format!(
                "alpha exponent must be above 0 (and at most 1000), got {}",
                self.alpha_exponent
            )));
        }
        if !(self.early_termination > 0.0 && self.early_termination <= 1.0) {
            return Err(Error::invalid(format!(
                "early termination must be in (0, 1], got {}",
                self.early_termination
            )));
        }
        if let Some(iso) = self.iso_value {
            if !iso.is_finite() {
                return Err(Error::invalid(format!(
                    "isovalue must be a finite number, got {iso}"
                )));
            }
        }
        let unit_color = |what: &str, c: [f32; 3]| -> Result<()> {
            if c.iter().all(|v| (0.0..=1.0).contains(v)) {
                Ok(())
            } else {
                Err(Error::invalid(format!(
                    "{what} components must be in [0, 1], got {},{},{}",
                    c[0], c[1], c[2]
                )))
            }
        };
        if let Some(c) = self.iso_color {
            unit_color("iso colour", c)?;
        }
        unit_color("background", self.background)?;
        if self.clip_planes.len() > MAX_CLIP_PLANES {
            return Err(Error::invalid(format!(
                "clip planes: at most {MAX_CLIP_PLANES}, got {}",
                self.clip_planes.len()
            )));
        }
        for p in &self.clip_planes {
            if let Some(why) = clip_plane_problem(p) {
                return Err(Error::invalid(format!(
                    "clip plane {},{},{},{}: {why} (nx,ny,nz,d keeps n·x < d)",
                    p[0], p[1], p[2], p[3]
                )));
            }
        }
        if let Some(c) = &self.crop {
            if let Some((axis, [lo, hi])) = crop_problem(c) {
                return Err(Error::invalid(format!(
                    "crop: the {axis} range must be LO:HI with 0 ≤ LO < HI (voxel indices), got {lo}:{hi}"
                )));
            }
        }
        if self.channels.len() + 1 > crate::channels::MAX_CHANNELS {
            return Err(Error::invalid(format!(
                "channels: at most {} render together, the settings describe {}",
                crate::channels::MAX_CHANNELS,
                self.channels.len() + 1
            )));
        }
        for (i, c) in self.channels.iter().enumerate() {
            c.validate(i + 1)?;
        }
        let p = self.phong;
        for (what, v, max) in [
            ("ambient", p.ambient, 10.0),
            ("diffuse", p.diffuse, 10.0),
            ("specular", p.specular, 10.0),
            ("shininess", p.shininess, 10_000.0),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(Error::invalid(format!(
                    "{what} must be a number from 0 to {max}, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// Validates the settings against `volume` and resolves them: the one
    /// place where every setting is checked. Errors name the option and the value.
    pub fn resolve(&self, volume: &Volume) -> Result<Resolved> {
        check_volume(volume)?;
        self.resolve_facts(&VolumeFacts::of(volume))
    }

    /// `resolve` from what it needs to know of a volume, for a renderer
    /// that does not hold the volume whole (a bricked one).
    pub fn resolve_facts(&self, volume: &VolumeFacts) -> Result<Resolved> {
        check_grid(&volume.name, volume.dims, volume.spacing)?;
        self.validate()?;
        // The longest ray crosses the box's diagonal: a cap on the samples of
        // every ray, which both renderers apply, so no input can make a walk
        // unbounded (a NaN direction reads as an endless ray).
        let dt = self.step as f64 * volume.spacing.iter().copied().fold(f64::INFINITY, f64::min);
        let size = [0, 1, 2].map(|a| (volume.dims[a] - 1) as f64 * volume.spacing[a]);
        let diagonal = (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
        let max_samples = (diagonal / dt).ceil() + 2.0;
        if max_samples > MAX_SAMPLES_PER_RAY as f64 {
            return Err(Error::invalid(format!(
                "step size {} is too small for {}: a ray could take {max_samples:.0} samples (at most {MAX_SAMPLES_PER_RAY})",
                self.step, volume.name
            )));
        }
        let max_samples = max_samples as u32;
        let clip = self.clip_for(volume)?;
        // In f32, as the renderers sample: a float64 volume's range may lie past
        // f32's, which would make the default window infinite.
        let f32_of = |v: f64| v.clamp(f32::MIN as f64, f32::MAX as f64) as f32;
        let (vmin, vmax) = (f32_of(volume.value_range.0), f32_of(volume.value_range.1));
        // Defaults that show the object (ARCHITECTURE.md, "Defaults"): the
        // volume's Otsu threshold separates background from object.
        let threshold = f32_of(volume.threshold).clamp(vmin, vmax);
        let window = match (self.window, self.mode) {
            (Some(w), _) => Some(w),
            (None, Mode::Xray) => None,
            // The background below the threshold is transparent.
            (None, Mode::Composite) => Some((threshold, vmax)),
            (None, _) => Some((vmin, vmax)),
        };
        let tf_used = self
            .transfer_function
            .clone()
            .unwrap_or_else(|| tf::preset("grey").unwrap());
        if let Some(x) = tf_used
            .colors
            .iter()
            .map(|c| c.x)
            .chain(tf_used.opacity.iter().map(|p| p.x))
            .find(|x| !x.is_finite())
        {
            return Err(Error::invalid(format!(
                "transfer function '{}' has a point at {x}: positions must be numbers",
                tf_used.name
            )));
        }
        let mut table = tf_used.bake();
        if table.iter().flatten().any(|v| !(0.0..=1.0).contains(v)) {
            return Err(Error::invalid(format!(
                "transfer function '{}' has colours or opacities outside [0, 1] (or not numbers)",
                tf_used.name
            )));
        }
        let mut preintegrated = None;
        if self.mode == Mode::Composite {
            for e in table.iter_mut() {
                e[3] = e[3].powf(self.alpha_exponent);
            }
            if self.preintegrated {
                // Without opacity correction the table's α is a step's, as
                // it is for a sample: a segment is one unit long.
                let length = if self.opacity_correction { self.step } else { 1.0 };
                preintegrated = Some(crate::preint::Preintegrated::cached(&table, length));
            }
            if self.opacity_correction {
                for e in table.iter_mut() {
                    e[3] = crate::math::correct_opacity(e[3], self.step);
                }
            }
        }
        let iso_value = self.iso_value.unwrap_or(threshold);
        // The transfer function's colour at the isovalue when one is given,
        // else a light grey (the grey ramp would paint a surface at the
        // threshold nearly black).
        let iso_color = self
            .iso_color
            .unwrap_or_else(|| match &self.transfer_function {
                Some(tf) => {
                    let (lo, hi) = window.unwrap_or((vmin, vmax));
                    let c = crate::math::table_lookup(
                        &tf.bake(),
                        crate::math::WindowMap::new(lo, hi).coord(iso_value),
                    );
                    [c[0], c[1], c[2]]
                }
                None => DEFAULT_ISO_COLOR,
            });
        // MinIP: the background (below the threshold) would be the minimum of
        // every ray; by default only the object's samples take part.
        let clip_range = match (self.clip_range, self.mode) {
            (Some(c), _) => c,
            (None, Mode::Minip) => (threshold, f32::INFINITY),
            (None, _) => (f32::NEG_INFINITY, f32::INFINITY),
        };
        Ok(Resolved {
            mode: self.mode,
            linear: self.interpolation != Interpolation::Nearest,
            cubic: self.interpolation == Interpolation::Cubic,
            step: self.step,
            window,
            clip_range,
            table,
            colorize: self.transfer_function.is_some(),
            opacity_correction: self.opacity_correction,
            early_termination: self.early_termination,
            shade: self.shade,
            preintegrated,
            phong: self.phong,
            iso_value,
            iso_color,
            background: self.background,
            jitter_seed: self.jitter.map(crate::math::fold_seed),
            empty_space_skipping: self.empty_space_skipping,
            max_samples,
            clip,
            cap: self.cap && (self.mode == Mode::Iso || (self.mode == Mode::Composite && self.shade)),
            channels: Vec::new(),
        })
    }

    /// The crop box in world coordinates and the clip planes, checked
    /// against the volume's grid (a crop reaches at most voxel n − 1).
    fn clip_for(&self, volume: &VolumeFacts) -> Result<crate::math::Clip> {
        // The box exactly as `Volume::box_size` computes it, so that an
        // uncropped volume's rays enter and leave where they always did.
        let size = [0, 1, 2].map(|a| (volume.dims[a].saturating_sub(1)) as f64 * volume.spacing[a]);
        let mut lo = [0.0f32; 3];
        let mut hi = size.map(|v| v as f32);
        let mut cut_faces = 0;
        if let Some(c) = self.crop {
            for a in 0..3 {
                let last = volume.dims[a] as f32 - 1.0;
                let [l, h] = c[a];
                if h > last {
                    return Err(Error::invalid(format!(
                        "crop: the {} range {l}:{h} reaches past {}'s last voxel, {last}",
                        ["x", "y", "z"][a],
                        volume.name
                    )));
                }
                lo[a] = (l as f64 * volume.spacing[a]) as f32;
                hi[a] = (h as f64 * volume.spacing[a]) as f32;
                // A crop face inside the volume's box cuts it (the cap lights it).
                cut_faces |= ((l > 0.0) as u32) << (2 * a);
                cut_faces |= ((h < last) as u32) << (2 * a + 1);
            }
        }
        Ok(crate::math::Clip {
            lo: crate::math::Vec3::from_array(lo),
            hi: crate::math::Vec3::from_array(hi),
            planes: self.clip_planes.clone(),
            cut_faces,
        })
    }

    /// `resolve` for one frame: the settings, the camera and the image size,
    /// all checked. What every renderer calls before it casts a ray.
    pub fn resolve_frame(
        &self,
        volume: &Volume,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Resolved> {
        check_image_size(width, height)?;
        camera.validate()?;
        self.resolve(volume)
    }
}

/// What resolving settings needs to know of a volume: its grid, for the
/// step and the longest ray, and its statistics, for the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeFacts {
    /// The name errors give.
    pub name: String,
    /// Voxels per axis.
    pub dims: [usize; 3],
    /// Voxel spacing.
    pub spacing: [f64; 3],
    /// The smallest and largest value (`Volume::value_range`).
    pub value_range: (f64, f64),
    /// Otsu's threshold (`Volume::threshold`).
    pub threshold: f64,
}

impl VolumeFacts {
    /// A volume's facts.
    pub fn of(volume: &Volume) -> VolumeFacts {
        VolumeFacts {
            name: volume.name.clone(),
            dims: volume.dims,
            spacing: volume.spacing,
            value_range: volume.value_range(),
            threshold: volume.threshold(),
        }
    }
}

/// The isosurface colour when neither a colour nor a transfer function is given.
pub const DEFAULT_ISO_COLOR: [f32; 3] = [0.85, 0.85, 0.85];

/// The smallest step size, in voxels: finer steps change no picture.
pub const MIN_STEP: f32 = 0.01;
/// The largest step size, in voxels.
pub const MAX_STEP: f32 = 1000.0;
/// No ray takes more samples than this, whatever the volume and step.
pub const MAX_SAMPLES_PER_RAY: u32 = 1 << 24;
/// The largest image side, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// An image is 1×1 to `MAX_IMAGE_SIDE`×`MAX_IMAGE_SIDE` pixels.
pub fn check_image_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(Error::invalid(format!(
            "image size must be between 1x1 and {MAX_IMAGE_SIDE}x{MAX_IMAGE_SIDE}, got {width}x{height}"
        )));
    }
    Ok(())
}

/// What the renderers rely on of a volume whose fields anyone may set: at
/// least 2 and at most `MAX_AXIS` voxels per axis, exactly as many values as
/// the dimensions say, and a finite, positive spacing.
pub fn check_volume(volume: &Volume) -> Result<()> {
    let d = volume.dims;
    check_grid(&volume.name, d, volume.spacing)?;
    if d[0] * d[1] * d[2] != volume.data.len() {
        return Err(Error::invalid(format!(
            "{}: {}×{}×{} voxels, but the data holds {} values",
            volume.name,
            d[0],
            d[1],
            d[2],
            volume.data.len()
        )));
    }
    Ok(())
}

/// The grid half of `check_volume`, for what resolves without the voxels
/// (`resolve_facts`): 2 to `MAX_AXIS` voxels per axis, a finite, positive spacing.
fn check_grid(name: &str, d: [usize; 3], spacing: [f64; 3]) -> Result<()> {
    if d.iter().any(|&n| n < 2) {
        return Err(Error::invalid(format!(
            "{name}: cannot render a volume of {}×{}×{} voxels: it needs at least 2 along each axis",
            d[0], d[1], d[2]
        )));
    }
    crate::volume::check_dims(name, d)?;
    if let Some(p) = crate::volume::spacing_problem(spacing) {
        return Err(Error::invalid(format!("{name}: {p}")));
    }
    Ok(())
}

impl Resolved {
    /// The colour of a windowed value t in [0, 1] in xray, mip and minip:
    /// grey, or the transfer function's colour when one was given; opaque.
    #[inline]
    pub fn value_color(&self, t: f32) -> [f32; 4] {
        if self.colorize {
            let c = crate::math::table_lookup(&self.table, t * 255.0);
            [c[0], c[1], c[2], 1.0]
        } else {
            [t, t, t, 1.0]
        }
    }

    /// MIP: how far up the table a pixel looks the same as the bottom of
    /// the window, which is also what a ray with no sample shows: the last of
    /// the leading entries whose colour is entry 0's (with a transfer
    /// function), else 0 (grey: black only at the bottom). A value whose
    /// table coordinate is at or below it gives exactly entry 0's colour (the
    /// lookup blends two equal entries, or takes one with a weight of 0), so a
    /// MIP ray may skip the blocks whose largest value maps there: if the
    /// maximum is elsewhere it is larger, and if not the pixel is the same.
    /// Both renderers skip by it.
    pub fn mip_dim(&self) -> f32 {
        if !self.colorize {
            return 0.0;
        }
        let rgb = |e: &[f32; 4]| [e[0], e[1], e[2]];
        let first = rgb(&self.table[0]);
        let same = self.table.iter().take_while(|e| rgb(e) == first).count();
        (same.max(1) - 1) as f32
    }

    /// A ray that misses: the background, transparent.
    pub fn background_pixel(&self) -> [f32; 4] {
        let b = self.background;
        [b[0], b[1], b[2], 0.0]
    }

    /// X-ray renderers return the raw line integral in red and the hit in
    /// alpha; this maps them through the window (by default 0 to the image's
    /// largest integral) to the final colours. Shared so every renderer
    /// finishes the same way. An integral that is not a number (a NaN voxel,
    /// or +∞ and −∞ voxels, on the ray) shows as 0; the default window spans
    /// the finite integrals only (an infinite one shows as its end).
    pub fn finish_xray(&self, image: &mut crate::Image) {
        let (lo, hi) = self.window.unwrap_or_else(|| {
            let max = image
                .pixels
                .iter()
                .filter(|p| p[3] > 0.0 && p[0].is_finite())
                .map(|p| p[0])
                .fold(0.0f32, f32::max);
            (0.0, max)
        });
        for p in image.pixels.iter_mut() {
            *p = if p[3] > 0.0 {
                let v = if p[0].is_nan() { 0.0 } else { p[0] };
                self.value_color(crate::math::window_unit(v, lo, hi))
            } else {
                self.background_pixel()
            };
        }
    }
}

#[cfg(test)]
mod serde_tests {
    use super::*;
    use crate::camera::{PatientView, Projection, View};

    #[test]
    fn settings_and_views_round_trip_through_json() {
        let s = RenderSettings {
            mode: Mode::Iso,
            interpolation: Interpolation::Nearest,
            window: Some((-100.0, 900.0)),
            transfer_function: Some(crate::tf::preset("ct-bone").unwrap()),
            shade: true,
            iso_value: Some(300.0),
            jitter: Some(7),
            ..RenderSettings::default()
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains(r#""mode":"iso""#) && text.contains(r#""interpolation":"nearest""#));
        assert_eq!(serde_json::from_str::<RenderSettings>(&text).unwrap(), s);
        let v = View {
            azimuth: 30.0,
            projection: Projection::Orthographic,
            anatomical: Some(PatientView::Left),
            ..View::default()
        };
        let text = serde_json::to_string(&v).unwrap();
        assert!(text.contains(r#""anatomical":"left""#), "{text}");
        assert_eq!(serde_json::from_str::<View>(&text).unwrap(), v);
    }

    #[test]
    fn missing_fields_take_the_defaults_and_unknown_ones_are_refused() {
        let s: RenderSettings = serde_json::from_str(r#"{"mode": "mip", "step": 0.25}"#).unwrap();
        assert_eq!(
            s,
            RenderSettings {
                mode: Mode::Mip,
                step: 0.25,
                ..RenderSettings::default()
            }
        );
        assert_eq!(serde_json::from_str::<View>("{}").unwrap(), View::default());
        let e = serde_json::from_str::<RenderSettings>(r#"{"stepp": 1}"#).unwrap_err();
        assert!(e.to_string().contains("stepp"), "{e}");
        assert!(serde_json::from_str::<RenderSettings>(r#"{"mode": "hologram"}"#).is_err());
        // Points come back sorted, as the table baking needs them.
        let tf: TransferFunction = serde_json::from_str(
            r#"{"name": "t", "colors": [{"x": 1, "rgb": [1, 1, 1]}, {"x": 0, "rgb": [0, 0, 0]}],
                "opacity": [{"x": 1, "alpha": 1}, {"x": 0, "alpha": 0}]}"#,
        )
        .unwrap();
        assert_eq!(tf.colors[0].x, 0.0);
        assert_eq!(tf.opacity[0], crate::tf::OpacityPoint::new(0.0, 0.0));
        // A preset by name; an unknown name and a misspelt field say what is wrong.
        let s: RenderSettings =
            serde_json::from_str(r#"{"transfer_function": "ct-bone"}"#).unwrap();
        assert_eq!(s.transfer_function, crate::tf::preset("ct-bone"));
        let e = serde_json::from_str::<RenderSettings>(r#"{"transfer_function": "ct-bones"}"#)
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown transfer function preset 'ct-bones'"),
            "{e}"
        );
        let e = serde_json::from_str::<TransferFunction>(
            r#"{"name": "t", "colour": [], "opacity": []}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }
}
