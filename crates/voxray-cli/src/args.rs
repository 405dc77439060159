//! Command-line arguments shared by the subcommands.

use clap::{Args, ValueEnum};
use std::path::PathBuf;
use voxray::options::{ReaderFlags, RenderOptions};
use voxray_core::{
    Camera, Error, Interpolation, Mode, Phong, Projection, RenderSettings, Result,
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
    /// Multi-channel files (OME-Zarr, TIFF hyperstacks): the channel N (default 0). Repeat it to mix up to
    /// four channels in one ray (composite, mip, minip); a FILE of the same grid adds that volume as a channel.
    #[arg(long, value_name = "N|FILE")]
    pub channel: Vec<String>,
    /// A label volume (integer segmentation) of the same grid, drawn inside the volume with a colour per
    /// label (composite; see --hide-label, --label-opacity).
    #[arg(long, value_name = "FILE")]
    pub labels: Option<PathBuf>,
    /// Time series (OME-Zarr, TIFF hyperstacks): the time point (default 0).
    #[arg(long, value_name = "N")]
    pub time: Option<usize>,
}

/// `voxray render --bricked`: a volume read in bricks, from one level of
/// its pyramid, within a memory budget.
#[derive(Args, Debug, Clone)]
pub struct BrickArgs {
    /// Render through bricks from a resolution pyramid (an OME-Zarr folder is read a brick at a time, never
    /// whole); --level picks the level, else the level rule (about one voxel per pixel).
    #[arg(long)]
    pub bricked: bool,
    /// --bricked: cells per brick edge (a multiple of 8).
    #[arg(long, default_value_t = voxray_core::bricks::BRICK, value_name = "N")]
    pub brick: usize,
    /// --bricked: the most memory the bricks may take (512M, 4G, ...; default half the available memory).
    #[arg(long, value_name = "SIZE")]
    pub memory_budget: Option<String>,
    /// --bricked without --level: voxels per pixel wanted (2 picks a finer level than 1).
    #[arg(long, default_value_t = 1.0, value_name = "Q")]
    pub level_quality: f64,
}

impl BrickArgs {
    /// The options that only act with --bricked, refused without it.
    pub fn check_unused(&self, given: &Given) -> Result<()> {
        for (id, flag) in [
            ("brick", "--brick"),
            ("memory_budget", "--memory-budget"),
            ("level_quality", "--level-quality"),
        ] {
            if given.has(id) {
                return Err(Error::invalid(format!("{flag} acts only with --bricked")));
            }
        }
        Ok(())
    }
    /// The memory budget in bytes.
    pub fn budget(&self) -> Result<usize> {
        match &self.memory_budget {
            Some(t) => voxray_core::bricks::parse_bytes(t),
            None => Ok(voxray_core::bricks::default_budget()),
        }
    }
}

#[derive(ValueEnum, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Endian {
    #[default]
    Little,
    Big,
}

impl VolumeArgs {
    /// For the commands that read one volume (info, convert, bench): the
    /// flags that add channels are refused, named, rather than ignored.
    pub fn check_one_volume(&self, command: &str) -> Result<()> {
        if self.channel_indices().len() > 1 || !self.channel_files().is_empty() || self.labels.is_some() {
            return Err(Error::invalid(format!(
                "voxray {command} reads one volume: several --channel and --labels are for render and view"
            )));
        }
        Ok(())
    }

    /// The `--channel` values that are channel numbers of INPUT, in order.
    pub fn channel_indices(&self) -> Vec<usize> {
        self.channel.iter().filter_map(|c| channel_number(c)).collect()
    }

    /// The `--channel` values that are files, in order.
    pub fn channel_files(&self) -> Vec<PathBuf> {
        self.channel
            .iter()
            .filter(|c| channel_number(c).is_none())
            .map(PathBuf::from)
            .collect()
    }

    /// How many intensity channels there are beyond the first.
    pub fn extra_intensity_channels(&self) -> usize {
        self.channel_indices().len().saturating_sub(1) + self.channel_files().len()
    }

    /// The channels beyond the first that the flags name (INPUT's further
    /// channel numbers, then the files, then the label volume), read, with
    /// `main` as channel 0; None when there are none.
    pub fn load_channels(
        &self,
        main: &Volume,
    ) -> Result<Option<voxray_core::channels::Channels>> {
        use voxray_core::channels::{Channel, Channels, LabelVolume};
        let mut extra = Vec::new();
        let indices = self.channel_indices();
        if indices.len() > 1 {
            let Some(path) = &self.input else {
                return Err(Error::invalid("--channel N picks a channel of INPUT: give INPUT"));
            };
            for &i in &indices[1..] {
                let mut options = self.read_options(path)?;
                options.channel = Some(i);
                extra.push(Channel::Intensity(voxray_core::formats::load_with(path, &options, &|_, _| {})?));
            }
        }
        for f in self.channel_files() {
            if !f.exists() {
                return Err(Error::file(&f, "--channel: no such file (a channel is a number N or a FILE)"));
            }
            extra.push(Channel::Intensity(voxray_core::formats::load(&f)?));
        }
        if let Some(f) = &self.labels {
            let v = voxray_core::formats::load(f)?;
            extra.push(Channel::Labels(LabelVolume::from_volume(&v)?));
        }
        if extra.is_empty() {
            return Ok(None);
        }
        Channels::new(main, extra).map(Some)
    }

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
        self.reader_flags().read_options(path)
    }

    /// The reader's flags, as the library names them.
    pub fn reader_flags(&self) -> ReaderFlags {
        ReaderFlags {
            dims: self.dims.clone(),
            scalar_type: self.scalar_type.clone(),
            spacing: self.spacing.clone(),
            big_endian: self.endian == Endian::Big,
            offset: self.offset,
            series: self.series.clone(),
            level: self.level,
            channel: self.channel_indices().first().copied(),
            time: self.time,
        }
    }
}

/// A `--channel` value that is a channel number (digits only).
fn channel_number(s: &str) -> Option<usize> {
    (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        .then(|| s.parse().ok())
        .flatten()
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
    Cubic,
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
    /// Clip plane NX,NY,NZ,D: keep the half-space n·x < D (world coordinates: voxel (i,j,k) at
    /// (i·sx, j·sy, k·sz)). Repeat for up to six planes.
    #[arg(long, allow_hyphen_values = true, value_name = "NX,NY,NZ,D")]
    pub clip_plane: Vec<String>,
    /// Crop box in voxel indices X0:X1,Y0:Y1,Z0:Z1.
    #[arg(long, value_name = "X0:X1,Y0:Y1,Z0:Z1")]
    pub crop: Option<String>,
    /// Transfer function: a preset name (see `voxray tf list`) or a ParaView JSON file[:PresetName].
    #[arg(long)]
    pub tf: Option<String>,
    /// Several channels: the transfer function of each channel beyond the first, in order (default a ramp
    /// to green, magenta, cyan).
    #[arg(long, value_name = "NAME|FILE")]
    pub channel_tf: Vec<String>,
    /// Several channels: the window MIN:MAX of each channel beyond the first, in order.
    #[arg(long, allow_hyphen_values = true, value_name = "MIN:MAX")]
    pub channel_window: Vec<String>,
    /// --labels: labels not drawn, by value (repeatable, or a comma list).
    #[arg(long, value_name = "N[,N...]", allow_hyphen_values = true)]
    pub hide_label: Vec<String>,
    /// --labels: each label's opacity per unit step (default 0.5).
    #[arg(long, value_name = "A")]
    pub label_opacity: Option<f32>,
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
    /// Composite: look up each segment between two samples in a pre-integrated table
    /// (thin features of the transfer function show at coarse steps).
    #[arg(long)]
    pub preintegrated: bool,
    /// Iso and shaded composite: light the cut faces that --clip-plane and --crop make with their
    /// normal (the cut looks solid).
    #[arg(long)]
    pub cap: bool,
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

pub use voxray::options::{
    check_options_act, parse_color, parse_list, parse_range, parse_size, Given,
};

/// The options given on the command line (not left at their defaults), by
/// clap id (the field name: `shade`, `clip_range`, ...).
pub fn given_of(m: &clap::ArgMatches) -> Given {
    Given::new(
        m.ids()
            .map(|id| id.as_str())
            .filter(|id| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine)),
    )
}

impl RenderArgs {
    /// The options as values (the library's `RenderOptions`, which every
    /// front end maps its arguments onto), text parsed, with what was given.
    /// How the channels beyond the first are drawn, from --channel-tf,
    /// --channel-window, --hide-label and --label-opacity: `intensities`
    /// intensity channels, then the label volume when there is one.
    pub fn channel_settings(
        &self,
        intensities: usize,
        labels: bool,
    ) -> Result<Vec<voxray_core::channels::ChannelSettings>> {
        voxray::options::channel_settings(
            self.channel_tf.iter().map(|t| TransferFunction::resolve(t)).collect::<Result<_>>()?,
            self.channel_window
                .iter()
                .map(|w| parse_range(w, "--channel-window"))
                .collect::<Result<_>>()?,
            voxray::options::parse_labels(&self.hide_label)?,
            self.label_opacity,
            intensities,
            labels,
        )
    }

    pub fn options(&self, mode: Mode, given: &Given) -> Result<RenderOptions> {
        Ok(RenderOptions {
            mode,
            interp: match self.interp {
                InterpArg::Nearest => Interpolation::Nearest,
                InterpArg::Linear => Interpolation::Linear,
                InterpArg::Cubic => Interpolation::Cubic,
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
            clip_planes: self
                .clip_plane
                .iter()
                .map(|p| voxray::options::parse_clip_plane(p))
                .collect::<Result<_>>()?,
            crop: self
                .crop
                .as_deref()
                .map(voxray::options::parse_crop)
                .transpose()?,
            tf: self
                .tf
                .as_deref()
                .map(TransferFunction::resolve)
                .transpose()?,
            iso: self.iso,
            iso_color: self
                .iso_color
                .as_deref()
                .map(|c| parse_color(c, "--iso-color"))
                .transpose()?,
            size: parse_size(&self.size)?,
            projection: match self.projection {
                ProjectionArg::Perspective => Projection::Perspective,
                ProjectionArg::Ortho => Projection::Orthographic,
            },
            fov: self.fov,
            zoom: self.zoom,
            azimuth: self.azimuth,
            elevation: self.elevation,
            view: self.view.map(Into::into),
            background: parse_color(&self.background, "--background")?,
            shade: self.shade,
            preintegrated: self.preintegrated,
            cap: self.cap,
            // Filled in with the volume's flags (`channel_settings`).
            channels: Vec::new(),
            phong: Phong {
                ambient: self.ambient,
                diffuse: self.diffuse,
                specular: self.specular,
                shininess: self.shininess,
            },
            opacity_correction: self.opacity_correction == OnOff::On,
            alpha_exponent: self.alpha_exponent,
            early_termination: self.early_termination,
            jitter: self.jitter,
            backend: match self.backend {
                Backend::Cpu => voxray::Backend::Cpu,
                Backend::Gpu => voxray::Backend::Gpu,
                Backend::Auto => voxray::Backend::Auto,
            },
            threads: self.threads,
            given: given.clone(),
        })
    }

    pub fn settings(&self, mode: Mode) -> Result<RenderSettings> {
        Ok(self.options(mode, &Given::default())?.settings())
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
        Ok(self.options(mode, given)?.settings_over(base))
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

pub use voxray_study::gallery::sample_preset;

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
        voxray::options::check_thread_count(n)?;
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::invalid(format!("cannot start {n} threads: {e}")))?;
    }
    Ok(())
}
