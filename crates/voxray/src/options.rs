//! The rules of `voxray render`'s options, for every front end that takes
//! them by name (the command line, the Python package): values written as
//! text (ranges, colours, sizes, lists), which options act in which mode,
//! and the raw reader's flags. Errors name the option as the command line
//! spells it (`--window`), so every front end gives the same message.

use std::collections::BTreeSet;
use std::path::Path;

use voxray_core::formats::{RawSpec, ReadOptions};
use voxray_core::{
    Error, Interpolation, Mode, PatientView, Phong, Projection, RenderSettings, Result, ScalarType,
    TransferFunction, View,
};

use crate::Backend;

/// The options a user gave (not left at their defaults), by id: the flag's
/// name with underscores (`shade`, `clip_range`, `iso_color`, ...).
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Given(BTreeSet<String>);

impl Given {
    /// The set of `ids`.
    pub fn new<S: Into<String>>(ids: impl IntoIterator<Item = S>) -> Given {
        Given(ids.into_iter().map(Into::into).collect())
    }
    /// Marks `id` as given.
    pub fn insert(&mut self, id: impl Into<String>) {
        self.0.insert(id.into());
    }
    /// Whether the user gave `id`.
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

/// The options that act only in some modes: (id, the modes it acts in,
/// what it does).
const MODE_RULES: &[(&str, &[Mode], &str)] = &[
    (
        "shade",
        &[Mode::Composite],
        "shades composite renders (iso is always shaded; xray, mip and minip are not)",
    ),
    ("iso", &[Mode::Iso], "is the isovalue of --mode iso"),
    ("iso_color", &[Mode::Iso], "colours --mode iso"),
    (
        "clip_range",
        &[Mode::Mip, Mode::Minip],
        "limits the samples of --mode mip and minip",
    ),
    (
        "opacity_correction",
        &[Mode::Composite],
        "corrects composite opacity",
    ),
    (
        "preintegrated",
        &[Mode::Composite],
        "pre-integrates composite segments",
    ),
    (
        "cap",
        &[Mode::Iso, Mode::Composite],
        "caps the cut of --mode iso and of --mode composite with --shade",
    ),
    (
        "alpha_exponent",
        &[Mode::Composite],
        "shapes composite opacity",
    ),
    (
        "early_termination",
        &[Mode::Composite],
        "ends composite rays",
    ),
];

/// The shading terms: they act where there is shading.
const SHADING_TERMS: [&str; 4] = ["ambient", "diffuse", "specular", "shininess"];

/// Whether the option `id` acts in `mode` (with `shade` for composite):
/// options of one mode (`--iso`, `--clip-range`, ...) and the shading
/// terms act only there; every other option acts everywhere.
pub fn acts(id: &str, mode: Mode, shade: bool) -> bool {
    if id == "cap" {
        // It lights the cut: where there is lighting.
        return mode == Mode::Iso || (mode == Mode::Composite && shade);
    }
    if let Some((_, modes, _)) = MODE_RULES.iter().find(|(r, _, _)| *r == id) {
        return modes.contains(&mode);
    }
    if SHADING_TERMS.contains(&id) {
        return mode == Mode::Iso || (mode == Mode::Composite && shade);
    }
    true
}

/// The options that act only in some modes: an option given for a mode it
/// does nothing in is refused (an option that is accepted must act).
pub fn check_options_act(given: &Given, mode: Mode, shade: bool) -> Result<()> {
    for (id, _, what) in MODE_RULES {
        if given.has(id) && !acts(id, mode, shade) {
            return Err(Error::invalid(format!(
                "{} {what}; it does nothing with --mode {}",
                flag(id),
                mode.name()
            )));
        }
    }
    for id in SHADING_TERMS {
        if given.has(id) && !acts(id, mode, shade) {
            return Err(Error::invalid(format!(
                "{} is a shading term: it acts with --mode iso, or --mode composite with --shade",
                flag(id)
            )));
        }
    }
    Ok(())
}

/// `--threads` sets the CPU renderer's threads: refused with the GPU backend.
pub fn check_threads(given: &Given, backend: Backend) -> Result<()> {
    if given.has("threads") && backend == Backend::Gpu {
        return Err(Error::invalid(
            "--threads sets the CPU renderer's threads; it does nothing with --backend gpu",
        ));
    }
    Ok(())
}

/// `--threads N`: at least one.
pub fn check_thread_count(threads: usize) -> Result<()> {
    if threads == 0 {
        return Err(Error::invalid("--threads must be at least 1"));
    }
    Ok(())
}

/// `n` comma-separated values (`--dims 256,256,128`).
pub fn parse_list<T: std::str::FromStr>(s: &str, n: usize, what: &str) -> Result<Vec<T>> {
    let v: Option<Vec<T>> = s.split(',').map(|x| x.trim().parse().ok()).collect();
    match v {
        Some(v) if v.len() == n => Ok(v),
        _ => Err(Error::invalid(format!(
            "{what} needs {n} comma-separated numbers, got '{s}'"
        ))),
    }
}

/// `MIN:MAX`, finite, MIN ≤ MAX (`--window`, `--clip-range`).
pub fn parse_range(s: &str, what: &str) -> Result<(f32, f32)> {
    let bad = || Error::invalid(format!("{what} must be MIN:MAX, got '{s}'"));
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let (a, b): (f32, f32) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    check_range((a, b), what, s)
}

/// A range given as two numbers: finite, MIN ≤ MAX; `text` is how the user
/// wrote it, for the message.
pub fn check_range(r: (f32, f32), what: &str, text: &str) -> Result<(f32, f32)> {
    let (a, b) = r;
    if !(a.is_finite() && b.is_finite()) || a > b {
        return Err(Error::invalid(format!(
            "{what} must be MIN:MAX with MIN ≤ MAX, got '{text}'"
        )));
    }
    Ok((a, b))
}

/// `NX,NY,NZ,D` (`--clip-plane`): the half-space n·x < D is kept, x in
/// world coordinates (voxel (i, j, k) at (i·sx, j·sy, k·sz)).
pub fn parse_clip_plane(s: &str) -> Result<[f32; 4]> {
    let v = parse_list::<f32>(s, 4, "--clip-plane")?;
    let p = [v[0], v[1], v[2], v[3]];
    check_clip_plane(p, s)
}

/// A clip plane given as four numbers (`settings::clip_plane_problem`'s rule).
pub fn check_clip_plane(p: [f32; 4], text: &str) -> Result<[f32; 4]> {
    match voxray_core::settings::clip_plane_problem(&p) {
        Some(why) => Err(Error::invalid(format!(
            "--clip-plane must be NX,NY,NZ,D (n·x < D is kept): it {why}, got '{text}'"
        ))),
        None => Ok(p),
    }
}

/// `X0:X1,Y0:Y1,Z0:Z1` in voxel indices (`--crop`), each LO < HI, LO ≥ 0
/// (whether HI is within the volume is checked against it when rendering).
pub fn parse_crop(s: &str) -> Result<[[f32; 2]; 3]> {
    let bad = || Error::invalid(format!("--crop must be X0:X1,Y0:Y1,Z0:Z1 (voxel indices), got '{s}'"));
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut c = [[0.0f32; 2]; 3];
    for (a, p) in parts.iter().enumerate() {
        let (lo, hi) = p.split_once(':').ok_or_else(bad)?;
        c[a] = [lo.trim().parse().map_err(|_| bad())?, hi.trim().parse().map_err(|_| bad())?];
    }
    check_crop(c, s)
}

/// A crop box given as three index ranges (`settings::crop_problem`'s rule).
pub fn check_crop(c: [[f32; 2]; 3], text: &str) -> Result<[[f32; 2]; 3]> {
    match voxray_core::settings::crop_problem(&c) {
        Some((axis, _)) => Err(Error::invalid(format!(
            "--crop: the {axis} range must be LO:HI with 0 ≤ LO < HI (voxel indices), got '{text}'"
        ))),
        None => Ok(c),
    }
}

/// `R,G,B` with each component in [0, 1] (`--background`, `--iso-color`).
pub fn parse_color(s: &str, what: &str) -> Result<[f32; 3]> {
    let v = parse_list::<f32>(s, 3, what)?;
    check_color([v[0], v[1], v[2]], what, s)
}

/// A colour given as three numbers, each in [0, 1].
pub fn check_color(c: [f32; 3], what: &str, text: &str) -> Result<[f32; 3]> {
    if c.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(Error::invalid(format!(
            "{what} components must be in [0, 1], got '{text}'"
        )));
    }
    Ok(c)
}

/// `WxH`, 1×1 to 16384×16384 (`--size`).
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || {
        Error::invalid(format!(
            "--size must be WxH (for example 512x512), got '{s}'"
        ))
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (i64, i64) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    check_size((w, h), s)
}

/// An image size given as two numbers: 1×1 to 16384×16384.
pub fn check_size(size: (i64, i64), text: &str) -> Result<(u32, u32)> {
    let (w, h) = size;
    if !((1..=16384).contains(&w) && (1..=16384).contains(&h)) {
        return Err(Error::invalid(format!(
            "--size must be between 1x1 and 16384x16384, got '{text}'"
        )));
    }
    Ok((w as u32, h as u32))
}

/// `--mode`: xray, mip, minip, composite or iso.
pub fn parse_mode(s: &str) -> Result<Mode> {
    Mode::ALL
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| unknown("--mode", s, &Mode::ALL.map(Mode::name)))
}

/// `--interp`: nearest, linear or cubic.
pub fn parse_interp(s: &str) -> Result<Interpolation> {
    match s {
        "nearest" => Ok(Interpolation::Nearest),
        "linear" => Ok(Interpolation::Linear),
        "cubic" => Ok(Interpolation::Cubic),
        _ => Err(unknown("--interp", s, &["nearest", "linear", "cubic"])),
    }
}

/// `--projection`: perspective or ortho.
pub fn parse_projection(s: &str) -> Result<Projection> {
    match s {
        "perspective" => Ok(Projection::Perspective),
        "ortho" | "orthographic" => Ok(Projection::Orthographic),
        _ => Err(unknown("--projection", s, &["perspective", "ortho"])),
    }
}

/// `--view`: a side of the patient.
pub fn parse_view(s: &str) -> Result<PatientView> {
    PatientView::parse(s)
        .ok_or_else(|| unknown("--view", s, &PatientView::ALL.map(PatientView::name)))
}

/// `--backend`: cpu, gpu or auto.
pub fn parse_backend(s: &str) -> Result<Backend> {
    Backend::parse(s).ok_or_else(|| unknown("--backend", s, &["cpu", "gpu", "auto"]))
}

/// `--opacity-correction`: on or off.
pub fn parse_on_off(s: &str, what: &str) -> Result<bool> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(unknown(what, s, &["on", "off"])),
    }
}

fn unknown(what: &str, got: &str, values: &[&str]) -> Error {
    Error::invalid(format!(
        "{what} must be one of {}, got '{got}'",
        values.join(", ")
    ))
}

/// The options of `voxray render` that set how the picture is made, by id
/// (the flag's name with underscores), in `voxray render --help`'s order:
/// every front end takes all of them under these names.
pub const RENDER_OPTIONS: &[&str] = &[
    "mode",
    "interp",
    "step",
    "window",
    "clip_range",
    "clip_plane",
    "crop",
    "tf",
    "iso",
    "iso_color",
    "size",
    "projection",
    "fov",
    "zoom",
    "azimuth",
    "elevation",
    "view",
    "background",
    "shade",
    "ambient",
    "diffuse",
    "specular",
    "shininess",
    "preintegrated",
    "cap",
    "opacity_correction",
    "alpha_exponent",
    "early_termination",
    "jitter",
    "backend",
    "threads",
];

/// `voxray render`'s options as values, whichever front end they came
/// through (the command line's flags, the Python package's arguments),
/// with which of them the user gave. Defaults are the command line's.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// `--mode`: what each ray computes.
    pub mode: Mode,
    /// `--interp`: nearest or trilinear sampling.
    pub interp: Interpolation,
    /// `--step`: the step along the ray, in voxel units.
    pub step: f32,
    /// `--window MIN:MAX`, in data units (None: the mode's default window).
    pub window: Option<(f32, f32)>,
    /// `--clip-range MIN:MAX`, in data units (mip/minip).
    pub clip_range: Option<(f32, f32)>,
    /// `--clip-plane NX,NY,NZ,D` (repeatable): keep n·x < D, world coordinates.
    pub clip_planes: Vec<[f32; 4]>,
    /// `--crop X0:X1,Y0:Y1,Z0:Z1`, in voxel indices.
    pub crop: Option<[[f32; 2]; 3]>,
    /// `--tf`: the transfer function (a preset, or one the front end read from a file).
    pub tf: Option<TransferFunction>,
    /// `--iso`: the isovalue in data units (None: the volume's Otsu threshold).
    pub iso: Option<f32>,
    /// `--iso-color R,G,B`, each 0..1.
    pub iso_color: Option<[f32; 3]>,
    /// (width, height).
    pub size: (u32, u32),
    /// `--projection`: perspective or orthographic.
    pub projection: Projection,
    /// `--fov`: the vertical field of view in degrees (perspective).
    pub fov: f32,
    /// `--zoom`: 1 fits the volume in the view.
    pub zoom: f32,
    /// `--azimuth`, in degrees.
    pub azimuth: f32,
    /// `--elevation`, in degrees.
    pub elevation: f32,
    /// `--view`: look from this side of the patient.
    pub view: Option<PatientView>,
    /// `--background R,G,B`, each 0..1.
    pub background: [f32; 3],
    /// `--shade`: gradient Phong shading (composite).
    pub shade: bool,
    /// `--ambient`, `--diffuse`, `--specular`, `--shininess`.
    pub phong: Phong,
    /// `--preintegrated`: composite through the pre-integrated segment table.
    pub preintegrated: bool,
    /// `--cap`: light the cut faces (iso, shaded composite).
    pub cap: bool,
    /// `--channel-tf`, `--channel-window`, `--hide-label`, `--label-opacity`:
    /// how the channels beyond the first are drawn, in order.
    pub channels: Vec<voxray_core::channels::ChannelSettings>,
    /// `--opacity-correction on|off`: correct the table's opacity for the step.
    pub opacity_correction: bool,
    /// `--alpha-exponent`: α^X before opacity correction.
    pub alpha_exponent: f32,
    /// `--early-termination`: stop a ray at this accumulated opacity (1 = never).
    pub early_termination: f32,
    /// `--jitter SEED`: jitter each ray's first sample (None: no jitter).
    pub jitter: Option<u64>,
    /// `--backend` (default the CPU).
    pub backend: Backend,
    /// `--threads`: the CPU renderer's threads (None: rayon's default, one per core).
    pub threads: Option<usize>,
    /// The options the user gave, by id (`RENDER_OPTIONS`).
    pub given: Given,
}

impl Default for RenderOptions {
    fn default() -> Self {
        let s = RenderSettings::default();
        let v = View::default();
        RenderOptions {
            mode: s.mode,
            interp: s.interpolation,
            step: s.step,
            window: None,
            clip_range: None,
            clip_planes: Vec::new(),
            crop: None,
            tf: None,
            iso: None,
            iso_color: None,
            size: (512, 512),
            projection: v.projection,
            fov: v.fov,
            zoom: v.zoom,
            azimuth: v.azimuth,
            elevation: v.elevation,
            view: None,
            background: s.background,
            shade: s.shade,
            phong: s.phong,
            preintegrated: s.preintegrated,
            cap: s.cap,
            channels: Vec::new(),
            opacity_correction: s.opacity_correction,
            alpha_exponent: s.alpha_exponent,
            early_termination: s.early_termination,
            jitter: None,
            backend: Backend::Cpu,
            threads: None,
            given: Given::default(),
        }
    }
}

impl RenderOptions {
    /// The render settings these options give (not yet validated: that is
    /// `RenderSettings::resolve_frame`'s job).
    pub fn settings(&self) -> RenderSettings {
        RenderSettings {
            mode: self.mode,
            interpolation: self.interp,
            step: self.step,
            window: self.window,
            clip_range: self.clip_range,
            transfer_function: self.tf.clone(),
            opacity_correction: self.opacity_correction,
            alpha_exponent: self.alpha_exponent,
            early_termination: self.early_termination,
            shade: self.shade,
            preintegrated: self.preintegrated,
            phong: self.phong,
            iso_value: self.iso,
            iso_color: self.iso_color,
            background: self.background,
            jitter: self.jitter,
            empty_space_skipping: true,
            clip_planes: self.clip_planes.clone(),
            crop: self.crop,
            cap: self.cap,
            channels: self.channels.clone(),
        }
    }

    /// Where the orbit camera stands.
    pub fn view(&self) -> View {
        View {
            azimuth: self.azimuth,
            elevation: self.elevation,
            zoom: self.zoom,
            projection: self.projection,
            fov: self.fov,
            anatomical: self.view,
        }
    }

    /// The settings and view: `base` (a preset) where given, with every
    /// option the user gave over it; without a base, the options with their
    /// defaults.
    pub fn settings_over(&self, base: Option<(RenderSettings, View)>) -> (RenderSettings, View) {
        let mine = self.settings();
        let my_view = self.view();
        let Some((mut s, mut v)) = base else {
            return (mine, my_view);
        };
        let given = &self.given;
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
            "clip_plane" => s.clip_planes, mine.clip_planes.clone();
            "crop" => s.crop, mine.crop;
            "tf" => s.transfer_function, mine.transfer_function.clone();
            "iso" => s.iso_value, mine.iso_value;
            "iso_color" => s.iso_color, mine.iso_color;
            "background" => s.background, mine.background;
            "shade" => s.shade, mine.shade;
            "preintegrated" => s.preintegrated, mine.preintegrated;
            "cap" => s.cap, mine.cap;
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
        if !mine.channels.is_empty() {
            s.channels = mine.channels.clone();
        }
        (s, v)
    }

    /// What can be checked before the volume is read: every option given
    /// acts in the mode (`check_options_act`), the view's numbers, the
    /// thread count. The settings themselves are checked against the volume
    /// by `RenderSettings::resolve_frame`.
    pub fn check(&self, settings: &RenderSettings, view: &View) -> Result<()> {
        check_options_act(&self.given, settings.mode, settings.shade)?;
        view.validate()?;
        check_threads(&self.given, self.backend)?;
        if let Some(n) = self.threads {
            check_thread_count(n)?;
        }
        Ok(())
    }
}

/// The reader's options as the command line names them (`--series`,
/// `--level`, `--channel`, `--time`, and a headerless raw file's `--dims`,
/// `--type`, `--spacing`, `--endian`, `--offset`), as text where the flags
/// are text.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReaderFlags {
    /// `X,Y,Z`.
    pub dims: Option<String>,
    /// `u8|i8|u16|i16|u32|i32|f32|f64` (or a NRRD spelling).
    pub scalar_type: Option<String>,
    /// `X,Y,Z` (default 1,1,1).
    pub spacing: Option<String>,
    /// `--endian big` (default little).
    pub big_endian: bool,
    /// `--offset`: bytes to skip at the start of a raw file.
    pub offset: u64,
    /// `--series UID`: the DICOM series to open.
    pub series: Option<String>,
    /// `--level N`: the OME-Zarr resolution level.
    pub level: Option<usize>,
    /// `--channel N`: the channel of a multi-channel file.
    pub channel: Option<usize>,
    /// `--time N`: the time point of a time series.
    pub time: Option<usize>,
}

impl ReaderFlags {
    /// The reader options for `path`; the raw flags are checked here (a raw
    /// file needs both `--dims` and `--type`; the other raw flags need them).
    pub fn read_options(&self, path: &Path) -> Result<ReadOptions> {
        Ok(ReadOptions {
            series: self.series.clone(),
            level: self.level,
            channel: self.channel,
            time: self.time,
            raw: self.raw_spec(path)?,
        })
    }

    fn raw_spec(&self, path: &Path) -> Result<Option<RawSpec>> {
        match (&self.dims, &self.scalar_type) {
            (None, None) => {
                if self.spacing.is_some() || self.offset != 0 || self.big_endian {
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
                    big_endian: self.big_endian,
                    offset: self.offset,
                }))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_option_that_does_nothing_in_the_mode_is_refused() {
        let given = Given::new(["shade"]);
        let e = check_options_act(&given, Mode::Mip, true).unwrap_err();
        assert!(e.to_string().starts_with("--shade shades composite"), "{e}");
        check_options_act(&given, Mode::Composite, true).unwrap();
        let given = Given::new(["specular"]);
        assert!(check_options_act(&given, Mode::Composite, false).is_err());
        check_options_act(&given, Mode::Composite, true).unwrap();
        check_options_act(&given, Mode::Iso, false).unwrap();
    }

    #[test]
    fn values_written_as_text() {
        assert_eq!(parse_range("-1:2.5", "--window").unwrap(), (-1.0, 2.5));
        assert!(parse_range("5:1", "--window")
            .unwrap_err()
            .to_string()
            .contains("'5:1'"));
        assert_eq!(parse_size("20X10").unwrap(), (20, 10));
        assert!(parse_size("0x5").is_err());
        assert!(parse_color("1,0,2", "--background").is_err());
        assert_eq!(parse_list::<u32>("1, 2,3", 3, "--dims").unwrap(), [1, 2, 3]);
    }

    #[test]
    fn raw_flags_come_in_pairs() {
        let p = Path::new("scan.raw");
        let only_type = ReaderFlags {
            scalar_type: Some("u8".into()),
            ..Default::default()
        };
        let e = only_type.read_options(p).unwrap_err().to_string();
        assert!(e.contains("scan.raw") && e.contains("--dims"), "{e}");
        let raw = ReaderFlags {
            dims: Some("2,3,4".into()),
            scalar_type: Some("uint16".into()),
            big_endian: true,
            ..Default::default()
        };
        let spec = raw.read_options(p).unwrap().raw.unwrap();
        assert_eq!(spec.dims, [2, 3, 4]);
        assert_eq!(spec.scalar_type, ScalarType::U16);
        assert!(spec.big_endian);
    }
}

/// How the channels beyond the first are drawn, from what `--channel-tf`,
/// `--channel-window`, `--hide-label` and `--label-opacity` gave (in
/// order), for `intensities` intensity channels and, with `labels`, a label
/// volume after them: the one rule every front end applies.
pub fn channel_settings(
    tfs: Vec<TransferFunction>,
    windows: Vec<(f32, f32)>,
    hidden_labels: Vec<i64>,
    label_opacity: Option<f32>,
    intensities: usize,
    labels: bool,
) -> Result<Vec<voxray_core::channels::ChannelSettings>> {
    use voxray_core::channels::ChannelSettings;
    for (id, n) in [("channel_tf", tfs.len()), ("channel_window", windows.len())] {
        if n > intensities {
            return Err(Error::invalid(format!(
                "{} given {n} times, but there are {intensities} channels beyond the first (--channel)",
                flag(id)
            )));
        }
    }
    if !labels && (!hidden_labels.is_empty() || label_opacity.is_some()) {
        return Err(Error::invalid("--hide-label and --label-opacity act with --labels FILE"));
    }
    let mut tfs = tfs.into_iter();
    let mut windows = windows.into_iter();
    let mut out: Vec<ChannelSettings> = (0..intensities)
        .map(|_| ChannelSettings {
            transfer_function: tfs.next(),
            window: windows.next(),
            ..ChannelSettings::default()
        })
        .collect();
    if labels {
        out.push(ChannelSettings {
            label_opacity: label_opacity.unwrap_or(ChannelSettings::default().label_opacity),
            hidden_labels,
            ..ChannelSettings::default()
        });
    }
    Ok(out)
}

/// `--hide-label`'s values: whole numbers, each argument one or a comma list.
pub fn parse_labels(values: &[String]) -> Result<Vec<i64>> {
    let mut out = Vec::new();
    for h in values {
        for part in h.split(',') {
            out.push(part.trim().parse::<i64>().map_err(|_| {
                Error::invalid(format!("--hide-label takes whole numbers, got '{part}'"))
            })?);
        }
    }
    Ok(out)
}
