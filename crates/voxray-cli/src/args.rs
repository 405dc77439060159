//! Command-line arguments shared by the subcommands.

use clap::{Args, ValueEnum};
use std::path::PathBuf;
use voxray_core::formats::RawSpec;
use voxray_core::{
    Camera, Error, Interpolation, Mode, Phong, Projection, RenderSettings, Result, ScalarType,
    TransferFunction, View, Volume,
};

/// Where the volume comes from: a file, the bundled sample, or a raw file described by flags.
#[derive(Args, Debug, Clone, Default)]
pub struct VolumeArgs {
    /// Volume file (.nrrd, .nhdr, or headerless raw with --dims and --type).
    pub input: Option<PathBuf>,
    /// Use the bundled sample volume (the lobster).
    #[arg(long)]
    pub sample: bool,
    /// Raw files: dimensions X,Y,Z.
    #[arg(long, value_name = "X,Y,Z")]
    pub dims: Option<String>,
    /// Raw files: scalar type.
    #[arg(long = "type", value_name = "u8|i8|u16|i16|u32|i32|f32|f64")]
    pub scalar_type: Option<String>,
    /// Raw files: spacing X,Y,Z (default 1,1,1).
    #[arg(long, value_name = "X,Y,Z")]
    pub spacing: Option<String>,
    /// Raw files: byte order.
    #[arg(long, value_enum, default_value = "little")]
    pub endian: Endian,
    /// Raw files: bytes to skip before the voxels.
    #[arg(long, default_value_t = 0)]
    pub offset: u64,
    /// DICOM: the series to open, by SeriesInstanceUID (default: the one with the most slices).
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,
    /// OME-Zarr: the resolution level (0, the default, is the finest).
    #[arg(long, value_name = "N")]
    pub level: Option<usize>,
    /// Multi-channel files (OME-Zarr, TIFF hyperstacks): the channel (default 0).
    #[arg(long, value_name = "N")]
    pub channel: Option<usize>,
    /// Time series (OME-Zarr, TIFF hyperstacks): the time point (default 0).
    #[arg(long, value_name = "N")]
    pub time: Option<usize>,
}

#[derive(ValueEnum, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Endian {
    #[default]
    Little,
    Big,
}

impl VolumeArgs {
    pub fn has_input(&self) -> bool {
        self.input.is_some() || self.sample
    }

    /// Reads the volume, with a progress bar on stderr for long reads.
    pub fn load(&self) -> Result<Volume> {
        if self.sample {
            if self.input.is_some() {
                return Err(Error::invalid("give either INPUT or --sample, not both"));
            }
            return Ok(voxray_core::sample::lobster());
        }
        let Some(path) = &self.input else {
            return Err(Error::invalid(
                "no volume given: pass a file, or --sample for the bundled lobster",
            ));
        };
        let options = self.read_options(path)?;
        let bar = crate::progress::Progress::new("reading", false);
        let volume = voxray_core::formats::load_with(path, &options, &|done, total| {
            bar.update(done as usize, total as usize)
        });
        bar.finish();
        volume
    }

    /// The reader options the flags give (the raw layout among them).
    pub fn read_options(
        &self,
        path: &std::path::Path,
    ) -> Result<voxray_core::formats::ReadOptions> {
        Ok(voxray_core::formats::ReadOptions {
            series: self.series.clone(),
            level: self.level,
            channel: self.channel,
            time: self.time,
            raw: self.raw_spec(path)?,
        })
    }

    fn raw_spec(&self, path: &std::path::Path) -> Result<Option<RawSpec>> {
        match (&self.dims, &self.scalar_type) {
            (None, None) => {
                if self.spacing.is_some() || self.offset != 0 || self.endian != Endian::Little {
                    return Err(Error::file(path, "--spacing, --endian and --offset describe raw files: give --dims and --type too"));
                }
                Ok(None)
            }
            (Some(_), None) | (None, Some(_)) => Err(Error::file(
                path,
                "a raw file needs both --dims X,Y,Z and --type TYPE",
            )),
            (Some(dims), Some(ty)) => {
                let d = parse_list::<i64>(dims, 3, "--dims")?;
                if d.iter().any(|&x| x <= 0) {
                    return Err(Error::invalid(format!(
                        "--dims must be positive, got {dims}"
                    )));
                }
                let scalar_type = ScalarType::parse(ty).ok_or_else(|| {
                    Error::invalid(format!(
                        "unknown --type '{ty}' (u8, i8, u16, i16, u32, i32, f32, f64)"
                    ))
                })?;
                let spacing = match &self.spacing {
                    Some(s) => {
                        let v = parse_list::<f64>(s, 3, "--spacing")?;
                        [v[0], v[1], v[2]]
                    }
                    None => [1.0; 3],
                };
                Ok(Some(RawSpec {
                    dims: [d[0] as u64, d[1] as u64, d[2] as u64],
                    scalar_type,
                    spacing,
                    big_endian: self.endian == Endian::Big,
                    offset: self.offset,
                }))
            }
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeArg {
    Xray,
    Mip,
    Minip,
    Composite,
    Iso,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::Xray => Mode::Xray,
            ModeArg::Mip => Mode::Mip,
            ModeArg::Minip => Mode::Minip,
            ModeArg::Composite => Mode::Composite,
            ModeArg::Iso => Mode::Iso,
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum InterpArg {
    Nearest,
    Linear,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProjectionArg {
    Perspective,
    Ortho,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewArg {
    Anterior,
    Posterior,
    Left,
    Right,
    Superior,
    Inferior,
}

impl From<ViewArg> for voxray_core::PatientView {
    fn from(v: ViewArg) -> Self {
        use voxray_core::PatientView as P;
        match v {
            ViewArg::Anterior => P::Anterior,
            ViewArg::Posterior => P::Posterior,
            ViewArg::Left => P::Left,
            ViewArg::Right => P::Right,
            ViewArg::Superior => P::Superior,
            ViewArg::Inferior => P::Inferior,
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnOff {
    On,
    Off,
}

#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The CPU reference raycaster.
    Cpu,
    /// The GPU raycaster (wgpu: Vulkan, GL; software drivers included).
    Gpu,
    /// The GPU when an adapter exists, else the CPU (stderr says which).
    Auto,
}

/// The render mode (apart from `RenderArgs`: `bench` has modes of its own).
#[derive(Args, Debug, Clone)]
pub struct ModeOpt {
    #[arg(long, value_enum, default_value = "composite")]
    pub mode: ModeArg,
}

/// Rendering options, the same for `render`, `bench`, `view` and `study`.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    #[arg(long, value_enum, default_value = "linear")]
    pub interp: InterpArg,
    /// Step along the ray in voxel units (1 = the smallest spacing).
    #[arg(long, default_value_t = 0.5)]
    pub step: f32,
    /// Value window MIN:MAX in data units (xray: line-integral range; composite: active interval).
    #[arg(long, allow_hyphen_values = true, value_name = "MIN:MAX")]
    pub window: Option<String>,
    /// mip/minip: only samples in MIN:MAX take part.
    #[arg(long, allow_hyphen_values = true, value_name = "MIN:MAX")]
    pub clip_range: Option<String>,
    /// Transfer function: a preset name (see `voxray tf list`) or a ParaView JSON file[:PresetName].
    #[arg(long)]
    pub tf: Option<String>,
    /// Isovalue in data units (iso mode; default the middle of the value range).
    #[arg(long, allow_hyphen_values = true)]
    pub iso: Option<f32>,
    /// Isosurface colour R,G,B in [0, 1] (default: the transfer function's colour at the isovalue).
    #[arg(long, value_name = "R,G,B")]
    pub iso_color: Option<String>,
    /// Image size.
    #[arg(long, default_value = "512x512", value_name = "WxH")]
    pub size: String,
    #[arg(long, value_enum, default_value = "perspective")]
    pub projection: ProjectionArg,
    /// Vertical field of view in degrees (perspective).
    #[arg(long, default_value_t = 30.0)]
    pub fov: f32,
    /// 1 fits the volume's bounding sphere in the view.
    #[arg(long, default_value_t = 1.0)]
    pub zoom: f32,
    /// Degrees about +y (90 looks from +x).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub azimuth: f32,
    /// Degrees toward +y (90 looks down from +y); with --view, toward the view's up.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub elevation: f32,
    /// Look from this side of the patient (files with an orientation: NIfTI, DICOM, NRRD, MetaImage, ...);
    /// --azimuth and --elevation then turn from there.
    #[arg(long, value_enum, value_name = "SIDE")]
    pub view: Option<ViewArg>,
    /// Background colour R,G,B in [0, 1].
    #[arg(long, default_value = "0,0,0", value_name = "R,G,B")]
    pub background: String,
    /// Composite: gradient Phong shading.
    #[arg(long)]
    pub shade: bool,
    #[arg(long, default_value_t = Phong::default().ambient)]
    pub ambient: f32,
    #[arg(long, default_value_t = Phong::default().diffuse)]
    pub diffuse: f32,
    #[arg(long, default_value_t = Phong::default().specular)]
    pub specular: f32,
    #[arg(long, default_value_t = Phong::default().shininess)]
    pub shininess: f32,
    #[arg(long, value_enum, default_value = "on")]
    pub opacity_correction: OnOff,
    /// α^X before opacity correction (above 1: more transparent).
    #[arg(long, default_value_t = 1.0)]
    pub alpha_exponent: f32,
    /// Stop a ray once its opacity reaches this (1 = never).
    #[arg(long, default_value_t = 0.99)]
    pub early_termination: f32,
    /// Offset each ray's first sample by a random fraction of a step, from this seed.
    #[arg(long)]
    pub jitter: Option<u64>,
    #[arg(long, value_enum, default_value = "cpu")]
    pub backend: Backend,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The options given on the command line (not left at their defaults), by
/// clap id (the field name: `shade`, `clip_range`, ...).
#[derive(Debug, Default, Clone)]
pub struct Given(std::collections::BTreeSet<String>);

impl Given {
    pub fn of(m: &clap::ArgMatches) -> Given {
        Given(
            m.ids()
                .map(|id| id.as_str())
                .filter(|id| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine))
                .map(str::to_string)
                .collect(),
        )
    }
    pub fn has(&self, id: &str) -> bool {
        self.0.contains(id)
    }
    /// The given ids among `ids`, as `--flag` names.
    pub fn among(&self, ids: &[&str]) -> Vec<String> {
        ids.iter()
            .filter(|id| self.has(id))
            .map(|id| flag(id))
            .collect()
    }
}

/// `clip_range` → `--clip-range`.
pub fn flag(id: &str) -> String {
    format!("--{}", id.replace('_', "-"))
}

/// The options that act only in some modes: an option given for a mode it
/// does nothing in is refused (a flag that is accepted must act).
pub fn check_options_act(given: &Given, mode: Mode, shade: bool) -> Result<()> {
    let rules: &[(&str, bool, &str)] = &[
        (
            "shade",
            mode == Mode::Composite,
            "shades composite renders (iso is always shaded; xray, mip and minip are not)",
        ),
        ("iso", mode == Mode::Iso, "is the isovalue of --mode iso"),
        ("iso_color", mode == Mode::Iso, "colours --mode iso"),
        (
            "clip_range",
            matches!(mode, Mode::Mip | Mode::Minip),
            "limits the samples of --mode mip and minip",
        ),
        (
            "opacity_correction",
            mode == Mode::Composite,
            "corrects composite opacity",
        ),
        (
            "alpha_exponent",
            mode == Mode::Composite,
            "shapes composite opacity",
        ),
        (
            "early_termination",
            mode == Mode::Composite,
            "ends composite rays",
        ),
    ];
    for (id, acts, what) in rules {
        if given.has(id) && !acts {
            return Err(Error::invalid(format!(
                "{} {what}; it does nothing with --mode {}",
                flag(id),
                mode.name()
            )));
        }
    }
    let lit = mode == Mode::Iso || (mode == Mode::Composite && shade);
    for id in ["ambient", "diffuse", "specular", "shininess"] {
        if given.has(id) && !lit {
            return Err(Error::invalid(format!(
                "{} is a shading term: it acts with --mode iso, or --mode composite with --shade",
                flag(id)
            )));
        }
    }
    Ok(())
}

pub fn parse_list<T: std::str::FromStr>(s: &str, n: usize, what: &str) -> Result<Vec<T>> {
    let v: Option<Vec<T>> = s.split(',').map(|x| x.trim().parse().ok()).collect();
    match v {
        Some(v) if v.len() == n => Ok(v),
        _ => Err(Error::invalid(format!(
            "{what} needs {n} comma-separated numbers, got '{s}'"
        ))),
    }
}

pub fn parse_range(s: &str, what: &str) -> Result<(f32, f32)> {
    let bad = || Error::invalid(format!("{what} must be MIN:MAX, got '{s}'"));
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let (a, b): (f32, f32) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if !(a.is_finite() && b.is_finite()) || a > b {
        return Err(Error::invalid(format!(
            "{what} must be MIN:MAX with MIN ≤ MAX, got '{s}'"
        )));
    }
    Ok((a, b))
}

pub fn parse_color(s: &str, what: &str) -> Result<[f32; 3]> {
    let v = parse_list::<f32>(s, 3, what)?;
    if v.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(Error::invalid(format!(
            "{what} components must be in [0, 1], got '{s}'"
        )));
    }
    Ok([v[0], v[1], v[2]])
}

pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || {
        Error::invalid(format!(
            "--size must be WxH (for example 512x512), got '{s}'"
        ))
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(Error::invalid(format!(
            "--size must be between 1x1 and 16384x16384, got '{s}'"
        )));
    }
    Ok((w, h))
}

impl RenderArgs {
    pub fn settings(&self, mode: Mode) -> Result<RenderSettings> {
        Ok(RenderSettings {
            mode,
            interpolation: match self.interp {
                InterpArg::Nearest => Interpolation::Nearest,
                InterpArg::Linear => Interpolation::Linear,
            },
            step: self.step,
            window: self
                .window
                .as_deref()
                .map(|w| parse_range(w, "--window"))
                .transpose()?,
            clip_range: self
                .clip_range
                .as_deref()
                .map(|w| parse_range(w, "--clip-range"))
                .transpose()?,
            transfer_function: self
                .tf
                .as_deref()
                .map(TransferFunction::resolve)
                .transpose()?,
            opacity_correction: self.opacity_correction == OnOff::On,
            alpha_exponent: self.alpha_exponent,
            early_termination: self.early_termination,
            shade: self.shade,
            phong: Phong {
                ambient: self.ambient,
                diffuse: self.diffuse,
                specular: self.specular,
                shininess: self.shininess,
            },
            iso_value: self.iso,
            iso_color: self
                .iso_color
                .as_deref()
                .map(|c| parse_color(c, "--iso-color"))
                .transpose()?,
            background: parse_color(&self.background, "--background")?,
            jitter: self.jitter,
            empty_space_skipping: true,
        })
    }

    /// The settings and view: `base` (a preset) where given, with every
    /// option given on the command line over it; without a base, the options
    /// with their defaults.
    pub fn settings_over(
        &self,
        mode: Mode,
        given: &Given,
        base: Option<(RenderSettings, View)>,
    ) -> Result<(RenderSettings, View)> {
        let mine = self.settings(mode)?;
        let my_view = self.view();
        let Some((mut s, mut v)) = base else {
            return Ok((mine, my_view));
        };
        macro_rules! take {
            ($($id:literal => $dst:expr, $src:expr);* $(;)?) => {
                $(if given.has($id) { $dst = $src; })*
            };
        }
        take! {
            "mode" => s.mode, mine.mode;
            "interp" => s.interpolation, mine.interpolation;
            "step" => s.step, mine.step;
            "window" => s.window, mine.window;
            "clip_range" => s.clip_range, mine.clip_range;
            "tf" => s.transfer_function, mine.transfer_function.clone();
            "iso" => s.iso_value, mine.iso_value;
            "iso_color" => s.iso_color, mine.iso_color;
            "background" => s.background, mine.background;
            "shade" => s.shade, mine.shade;
            "ambient" => s.phong.ambient, mine.phong.ambient;
            "diffuse" => s.phong.diffuse, mine.phong.diffuse;
            "specular" => s.phong.specular, mine.phong.specular;
            "shininess" => s.phong.shininess, mine.phong.shininess;
            "opacity_correction" => s.opacity_correction, mine.opacity_correction;
            "alpha_exponent" => s.alpha_exponent, mine.alpha_exponent;
            "early_termination" => s.early_termination, mine.early_termination;
            "jitter" => s.jitter, mine.jitter;
            "projection" => v.projection, my_view.projection;
            "fov" => v.fov, my_view.fov;
            "zoom" => v.zoom, my_view.zoom;
            "azimuth" => v.azimuth, my_view.azimuth;
            "elevation" => v.elevation, my_view.elevation;
            "view" => v.anatomical, my_view.anatomical;
        }
        Ok((s, v))
    }

    pub fn view(&self) -> View {
        View {
            azimuth: self.azimuth,
            elevation: self.elevation,
            zoom: self.zoom,
            projection: match self.projection {
                ProjectionArg::Perspective => Projection::Perspective,
                ProjectionArg::Ortho => Projection::Orthographic,
            },
            fov: self.fov,
            anatomical: self.view.map(Into::into),
        }
    }

    /// The orbit camera; `View::validate` checks the view's values.
    pub fn camera(&self, volume: &Volume, width: u32, height: u32) -> Result<Camera> {
        Camera::orbit(
            volume.box_size(),
            &self.view(),
            width as f32 / height as f32,
        )
    }

    pub fn install_threads(&self) -> Result<()> {
        install_threads(self.threads)
    }
}

/// The orbit camera for `view` of `volume` in a `width`×`height` image
/// (from the patient's side with `--view`).
pub fn camera(volume: &Volume, view: &View, width: u32, height: u32) -> Result<Camera> {
    if view.anatomical.is_some() && volume.orientation.is_none() {
        eprintln!(
            "voxray: {} has no orientation in its file: --view takes its axes as LPS (x left, y posterior, z superior)",
            volume.name
        );
    }
    Camera::for_volume(volume, view, width as f32 / height as f32)
}

/// The bundled sample's gallery preset (`presets/gallery.json`) for `mode`:
/// with no mode, the README picture (the "bone" render); composite: bone;
/// mip and iso: their renders; other modes have none (their defaults apply).
pub fn sample_preset(mode: Option<Mode>) -> Result<Option<(RenderSettings, View)>> {
    voxray_study::gallery::sample_preset(mode)
}

impl VolumeArgs {
    /// The preset the sample starts from (None for other volumes).
    pub fn preset(&self, given: &Given, mode: Mode) -> Result<Option<(RenderSettings, View)>> {
        if !self.sample || self.input.is_some() {
            return Ok(None);
        }
        sample_preset(given.has("mode").then_some(mode))
    }
}

/// `--threads N`: rayon's global pool with N workers (None: one per core).
pub fn install_threads(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::invalid("--threads must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::invalid(format!("cannot start {n} threads: {e}")))?;
    }
    Ok(())
}
