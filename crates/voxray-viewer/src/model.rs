//! The view model: what the viewer shows and with which settings, without a
//! window. The controls, the keys and the trackball edit it; a frame is
//! rendered from `settings()` and `camera()`. Tests drive it directly.

use crate::tfedit::Histogram;
use crate::trackball::ViewCamera;
use std::sync::Arc;
use voxray_core::{Camera, Mode, Projection, RenderSettings, TransferFunction, Vec3, View, Volume};

/// Which raycaster draws the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RendererKind {
    /// The GPU raycaster, drawing into a texture on the window's wgpu device.
    Gpu,
    /// The CPU raycaster, off the UI thread (in a page: in bands between frames, or in
    /// web workers), its frames uploaded as a texture.
    Cpu,
}

/// The modes in menu and key order (keys 0–4).
pub const MODES: [(Mode, &str); 5] = [
    (Mode::Xray, "X-ray"),
    (Mode::Mip, "MIP"),
    (Mode::Minip, "MinIP"),
    (Mode::Composite, "Compositing"),
    (Mode::Iso, "Isosurface"),
];

/// A mode's place in `MODES`.
pub fn mode_index(m: Mode) -> usize {
    match m {
        Mode::Xray => 0,
        Mode::Mip => 1,
        Mode::Minip => 2,
        Mode::Composite => 3,
        Mode::Iso => 4,
    }
}

/// Slider range of the window sliders.
pub const SLIDER_MAX: f32 = 1000.0;

/// How the volume is cut open: one clip plane and a crop box, each on or off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cut {
    /// Whether the clip plane cuts.
    pub plane: bool,
    /// The plane's normal (unit, world): the side it points to is cut away.
    pub normal: Vec3,
    /// Where the plane lies: its signed distance from the box centre along
    /// the normal (world units; 0 halves the box).
    pub offset: f32,
    /// Whether the crop box cuts.
    pub crop: bool,
    /// The crop box's faces in voxel indices, per axis (lo, hi).
    pub crop_box: [[f32; 2]; 3],
}

impl Cut {
    /// Nothing cut; the plane (when turned on) halves the volume across x,
    /// the crop box (when turned on) starts as the whole volume.
    pub fn none(dims: [usize; 3]) -> Self {
        Cut {
            plane: false,
            normal: Vec3::new(1.0, 0.0, 0.0),
            offset: 0.0,
            crop: false,
            crop_box: [0, 1, 2].map(|a| [0.0, (dims[a] - 1) as f32]),
        }
    }

    /// The plane as `RenderSettings::clip_planes` takes it, for a box centred at `centre`.
    pub fn plane_of(&self, centre: Vec3) -> [f32; 4] {
        let n = self.normal;
        [n.x, n.y, n.z, n.dot(centre) + self.offset]
    }
}

/// The state the controls edit and frames are rendered from.
pub struct ViewModel {
    pub(crate) volume: Arc<Volume>,
    /// Counts volumes loaded, so frames of an old one are never shown as new.
    pub(crate) generation: u64,
    pub(crate) hist: Histogram,
    /// A bricked volume's level 0 (`volume` is its coarsest level).
    pub(crate) bricked: Option<[usize; 3]>,
    /// Everything but the window, the transfer function and the isovalue,
    /// which the sliders and the editor hold.
    pub(crate) settings: RenderSettings,
    pub(crate) tf: TransferFunction,
    /// Colour X-ray, MIP and MinIP through the transfer function.
    pub(crate) colorize: bool,
    /// Min/Max slider positions (0..=1000) per mode.
    pub(crate) window_sliders: [(f32, f32); 5],
    pub(crate) iso_value: f32,
    /// The X-ray line integral's range at the default view (0 to 1.5× its maximum).
    pub(crate) xray_range: (f32, f32),
    pub(crate) initial_view: View,
    pub(crate) cam: ViewCamera,
    pub(crate) renderer: RendererKind,
    /// The clip plane and crop box.
    pub(crate) cut: Cut,
    /// egui's clock (seconds) at the last change, and now: the input's time,
    /// so that tests, which step the clock, see the same settling as people.
    pub(crate) last_change: f64,
    pub(crate) now: f64,
    /// Several channels mixed (the first being `volume`), if the view has them.
    pub(crate) channels: Option<Arc<voxray_core::channels::Channels>>,
}

impl ViewModel {
    /// A model showing `volume` from `view`, with the sliders' defaults.
    pub fn new(volume: Arc<Volume>, view: View, settings: RenderSettings, renderer: RendererKind) -> Self {
        let volume_dims = volume.dims;
        ViewModel {
            cam: ViewCamera::for_volume(&volume, &view),
            volume,
            generation: 0,
            hist: Histogram::default(),
            bricked: None,
            settings,
            tf: TransferFunction::resolve("grey").expect("grey preset"),
            colorize: false,
            window_sliders: [(0.0, SLIDER_MAX); 5],
            iso_value: 0.0,
            xray_range: (0.0, 1.0),
            initial_view: view,
            renderer,
            cut: Cut::none(volume_dims),
            last_change: f64::NEG_INFINITY,
            now: 0.0,
            channels: None,
        }
    }

    /// Shows a new volume: the sliders' ranges at their defaults, the view
    /// reset. The transfer function and the other settings stay as the user
    /// left them.
    pub fn adopt(&mut self, volume: Arc<Volume>, hist: Histogram, xray_max: f32, bricked: Option<[usize; 3]>) {
        self.generation += 1;
        self.bricked = bricked;
        self.hist = hist;
        let (lo, hi) = (volume.value_range().0 as f32, volume.value_range().1 as f32);
        self.iso_value = 0.5 * (lo + hi);
        self.xray_range = (0.0, 1.5 * xray_max);
        self.window_sliders = [(0.0, SLIDER_MAX); 5];
        // X-ray's default window reaches the largest line integral, as the CLI's does.
        self.window_sliders[0] = (0.0, (SLIDER_MAX / 1.5).round());
        self.cam = ViewCamera::for_volume(&volume, &self.initial_view);
        // The cut's place is the old volume's: keep whether each part is on.
        let was = self.cut;
        self.cut = Cut {
            plane: was.plane,
            crop: was.crop,
            ..Cut::none(bricked.unwrap_or(volume.dims))
        };
        self.volume = volume;
        self.touch();
    }

    /// Takes the channels of a newly adopted volume: each one shown, with
    /// its defaults.
    pub(crate) fn set_channels(&mut self, channels: Option<Arc<voxray_core::channels::Channels>>) {
        let extra = channels.as_ref().map_or(0, |c| c.count - 1);
        self.settings.channels = vec![Default::default(); extra];
        self.channels = channels;
        self.touch();
    }

    /// The channels mixed in the view, if it has several.
    pub fn channels(&self) -> Option<&Arc<voxray_core::channels::Channels>> {
        self.channels.as_ref()
    }

    /// The cut (clip plane and crop box).
    pub fn cut(&self) -> &Cut {
        &self.cut
    }

    /// Changes the cut, keeping it valid: a unit normal, the plane within
    /// reach of the box, each crop range inside the volume and not empty.
    pub fn set_cut(&mut self, mut cut: Cut) {
        let n = cut.normal.normalize();
        cut.normal = if n.length() > 0.5 && n.x.is_finite() && n.y.is_finite() && n.z.is_finite() {
            n
        } else {
            self.cut.normal
        };
        let reach = 0.5 * self.volume.box_size().length();
        cut.offset = if cut.offset.is_finite() { cut.offset.clamp(-reach, reach) } else { 0.0 };
        let dims = self.bricked.unwrap_or(self.volume.dims);
        for a in 0..3 {
            let last = (dims[a] - 1) as f32;
            // The smallest box: a tenth of a voxel.
            let gap = 0.1f32.min(last);
            let [mut lo, mut hi] = cut.crop_box[a].map(|v| if v.is_finite() { v.clamp(0.0, last) } else { 0.0 });
            if hi - lo < gap {
                let was = self.cut.crop_box[a];
                if lo != was[0] {
                    lo = hi - gap;
                } else {
                    hi = lo + gap;
                }
                lo = lo.max(0.0);
                hi = hi.min(last).max(lo + gap.min(last - lo));
            }
            cut.crop_box[a] = [lo, hi];
        }
        if cut != self.cut {
            self.cut = cut;
            self.touch();
        }
    }

    /// The start's transfer function, window and isovalue (the CLI's options),
    /// applied once to the first volume.
    pub fn apply_start_settings(&mut self, initial: &RenderSettings) {
        // The first clip plane and the crop box become the cut the controls
        // and handles edit; further planes stay as given.
        let mut cut = self.cut;
        if let Some(p) = initial.clip_planes.first() {
            let n = Vec3::new(p[0], p[1], p[2]);
            let len = n.length();
            if len > 0.0 && len.is_finite() {
                cut.plane = true;
                cut.normal = n / len;
                cut.offset = p[3] / len - cut.normal.dot(self.centre());
                self.settings.clip_planes = initial.clip_planes[1..].to_vec();
            }
        }
        if let Some(c) = initial.crop {
            cut.crop = true;
            cut.crop_box = c;
            self.settings.crop = None;
        }
        self.set_cut(cut);
        // The channels' settings, where they describe the channels held.
        if initial.channels.len() == self.settings.channels.len() {
            self.settings.channels = initial.channels.clone();
        }
        if let Some(tf) = &initial.transfer_function {
            self.tf = tf.clone();
            self.colorize = !matches!(initial.mode, Mode::Composite | Mode::Iso);
        }
        let (lo, hi) = (
            self.volume.value_range().0 as f32,
            self.volume.value_range().1 as f32,
        );
        if let Some(v) = initial.iso_value {
            self.iso_value = v.clamp(lo, hi);
        }
        if let Some((wlo, whi)) = initial.window {
            let i = mode_index(initial.mode);
            let (rlo, rhi) = self.mode_range(initial.mode);
            let to = |v: f32| {
                ((v - rlo) / (rhi - rlo) * SLIDER_MAX)
                    .round()
                    .clamp(0.0, SLIDER_MAX)
            };
            self.window_sliders[i] = (to(wlo), to(whi));
        }
    }

    /// The value range the Min/Max sliders span in `mode`.
    pub fn mode_range(&self, mode: Mode) -> (f32, f32) {
        if mode == Mode::Xray {
            self.xray_range
        } else {
            let (lo, hi) = self.volume.value_range();
            (lo as f32, hi as f32)
        }
    }

    /// The current mode's window in data units.
    pub fn window(&self) -> (f32, f32) {
        let (lo, hi) = self.mode_range(self.settings.mode);
        let (a, b) = self.window_sliders[mode_index(self.settings.mode)];
        (
            lo + (hi - lo) * a / SLIDER_MAX,
            lo + (hi - lo) * b / SLIDER_MAX,
        )
    }

    /// The settings a full-quality frame is rendered with now.
    pub fn settings(&self) -> RenderSettings {
        self.settings_for(self.renderer)
    }

    /// The settings as `renderer` takes them (they differ only in a bricked
    /// view's crop box: its CPU renderer holds the coarsest level).
    pub fn settings_for(&self, renderer: RendererKind) -> RenderSettings {
        let mode = self.settings.mode;
        let (a, b) = self.window();
        let mut s = self.settings.clone();
        // An empty window would hide everything; keep it a sliver wide (wide
        // enough to be above `a` in f32 whatever its size).
        s.window = Some(if b > a {
            (a, b)
        } else {
            (a, a + 1e-6f32.max(a.abs() * 1e-5))
        });
        s.transfer_function = match mode {
            Mode::Composite | Mode::Iso => Some(self.tf.clone()),
            _ if self.colorize => Some(self.tf.clone()),
            _ => None,
        };
        s.iso_value = Some(self.iso_value);
        if self.cut.plane {
            s.clip_planes.insert(0, self.cut.plane_of(self.centre()));
        }
        if self.cut.crop {
            s.crop = Some(self.crop_for(renderer));
        }
        // Channels mix in composite, MIP and MinIP, labels in composite:
        // elsewhere the first channel shows alone.
        if let Some(ch) = &self.channels {
            for (i, c) in s.channels.iter_mut().enumerate() {
                let labels = ch.kinds[i + 1] == voxray_core::channels::ChannelKind::Labels;
                let mixes = match mode {
                    Mode::Composite => true,
                    Mode::Mip | Mode::Minip => !labels,
                    _ => false,
                };
                c.visible &= mixes;
            }
        }
        // The checkbox is disabled there; a setting carried over from a
        // whole volume must not fail the bricked frame.
        if self.bricked.is_some() {
            s.preintegrated = false;
            s.cap = false;
            if s.interpolation == voxray_core::Interpolation::Cubic {
                s.interpolation = voxray_core::Interpolation::Linear;
            }
        }
        s
    }

    /// The crop box in the indices of the volume the renderer holds: the
    /// cut is in level 0's voxels; a bricked view's CPU renderer draws its
    /// coarsest level, stretched over the same box.
    fn crop_for(&self, renderer: RendererKind) -> [[f32; 2]; 3] {
        match (self.bricked, renderer) {
            (Some(l0), RendererKind::Cpu) => std::array::from_fn(|a| {
                let k = (self.volume.dims[a] - 1) as f32 / (l0[a] - 1) as f32;
                self.cut.crop_box[a].map(|v| (v * k).min((self.volume.dims[a] - 1) as f32))
            }),
            _ => self.cut.crop_box,
        }
    }

    /// The camera the view is rendered with now.
    pub fn camera(&self) -> Camera {
        self.cam.camera(self.centre())
    }

    /// The volume box's centre, which the trackball turns about.
    pub fn centre(&self) -> voxray_core::Vec3 {
        self.volume.box_size() * 0.5
    }

    /// Marks the view as changed now (it counts as moving for a while).
    pub fn touch(&mut self) {
        self.last_change = self.now;
    }

    /// Switches the render mode.
    pub fn set_mode(&mut self, m: Mode) {
        if self.settings.mode != m {
            self.settings.mode = m;
            self.touch();
        }
    }

    /// Back to the start view.
    pub fn reset_view(&mut self) {
        self.cam = ViewCamera::for_volume(&self.volume, &self.initial_view);
        self.touch();
    }

    /// Orthographic or perspective projection, keeping the view's direction.
    pub fn set_orthographic(&mut self, ortho: bool) {
        self.initial_view.projection = if ortho {
            Projection::Orthographic
        } else {
            Projection::Perspective
        };
        let keep = self.cam;
        let fresh = ViewCamera::for_volume(&self.volume, &self.initial_view);
        self.cam = ViewCamera {
            base: Camera {
                projection: fresh.base.projection,
                half_height: fresh.base.half_height,
                ..keep.base
            },
            ..keep
        };
        self.touch();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ViewModel {
        let v = Arc::new(voxray_core::sample::lobster());
        let mut m = ViewModel::new(v.clone(), View::default(), RenderSettings::default(), RendererKind::Cpu);
        m.adopt(v, Histogram::default(), 10.0, None);
        m
    }

    #[test]
    fn window_sliders_map_to_the_value_range_per_mode() {
        let mut m = model();
        m.set_mode(Mode::Mip);
        let (lo, hi) = m.volume.value_range();
        assert_eq!(m.window(), (lo as f32, hi as f32));
        m.window_sliders[mode_index(Mode::Mip)] = (250.0, 500.0);
        let w = m.window();
        assert!((w.0 - (lo as f32 + 0.25 * (hi - lo) as f32)).abs() < 1e-3);
        assert!((w.1 - (lo as f32 + 0.5 * (hi - lo) as f32)).abs() < 1e-3);
        // X-ray's default reaches the largest line integral (1.5× 10 spans the slider).
        m.set_mode(Mode::Xray);
        assert!((m.window().1 - 10.0).abs() < 1e-2, "{:?}", m.window());
    }

    #[test]
    fn an_empty_window_stays_a_sliver_wide_and_start_settings_round_trip() {
        let mut m = model();
        m.set_mode(Mode::Mip);
        m.window_sliders[1] = (400.0, 400.0);
        let (a, b) = m.settings().window.unwrap();
        assert!(b > a, "{a} {b}");
        let start = RenderSettings {
            mode: Mode::Mip,
            window: Some((20.0, 120.0)),
            iso_value: Some(1e9),
            ..RenderSettings::default()
        };
        m.apply_start_settings(&start);
        let (a, b) = m.window();
        let (lo, hi) = m.mode_range(Mode::Mip);
        let q = (hi - lo) / SLIDER_MAX;
        assert!((a - 20.0).abs() <= q && (b - 120.0).abs() <= q, "{a} {b}");
        assert_eq!(m.iso_value, hi, "an isovalue past the range is clamped");
    }

    #[test]
    fn the_cut_reaches_the_settings_and_stays_valid() {
        let mut m = model();
        assert!(m.settings().clip_planes.is_empty() && m.settings().crop.is_none());
        let mut c = *m.cut();
        c.plane = true;
        c.normal = Vec3::new(0.0, 0.0, 2.0);
        c.offset = 1.0;
        m.set_cut(c);
        let centre = m.centre();
        assert_eq!(m.settings().clip_planes, vec![[0.0, 0.0, 1.0, centre.z + 1.0]]);
        // A crop face dragged past the other stops a tenth of a voxel short of it.
        let mut c = *m.cut();
        c.crop = true;
        c.crop_box[0] = [50.0, 20.0];
        m.set_cut(c);
        let b = m.cut().crop_box[0];
        assert!((b[1] - b[0] - 0.1).abs() < 1e-4 && b[1] == 20.0, "{b:?}");
        assert_eq!(m.settings().crop.unwrap()[0], b);
        // Past the volume: held at its last voxel.
        let mut c = *m.cut();
        c.crop_box[2] = [-5.0, 1e9];
        m.set_cut(c);
        assert_eq!(m.cut().crop_box[2], [0.0, (m.volume.dims[2] - 1) as f32]);
        // The settings render: resolve accepts them.
        m.settings().resolve(&m.volume).unwrap();
        // A zero normal keeps the previous one.
        let mut c = *m.cut();
        c.normal = Vec3::ZERO;
        m.set_cut(c);
        assert_eq!(m.cut().normal, Vec3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn a_bricked_views_crop_is_in_level_0_for_the_gpu_and_scaled_for_the_cpu() {
        let mut m = model();
        // Level 0 twice the proxy's resolution (301 × 324 × 56 voxels).
        m.bricked = Some([601, 647, 111]);
        let mut c = *m.cut();
        c.crop = true;
        c.crop_box = [[100.0, 500.0], [0.0, 646.0], [10.0, 110.0]];
        m.set_cut(c);
        assert_eq!(m.settings_for(RendererKind::Gpu).crop, Some(c.crop_box));
        let cpu = m.settings_for(RendererKind::Cpu).crop.unwrap();
        assert_eq!(cpu, [[50.0, 250.0], [0.0, 323.0], [5.0, 55.0]]);
        // The CPU's settings resolve against the proxy it holds.
        m.settings_for(RendererKind::Cpu).resolve(&m.volume).unwrap();
    }

    #[test]
    fn the_command_line_cut_becomes_the_controls_cut() {
        let mut m = model();
        let c = m.centre();
        let start = RenderSettings {
            clip_planes: vec![[0.0, 2.0, 0.0, 2.0 * (c.y + 3.0)], [1.0, 0.0, 0.0, 5.0]],
            crop: Some([[1.0, 20.0], [2.0, 30.0], [3.0, 40.0]]),
            ..RenderSettings::default()
        };
        m.apply_start_settings(&start);
        let cut = *m.cut();
        assert!(cut.plane && cut.crop);
        assert!((cut.offset - 3.0).abs() < 1e-3 && cut.normal == Vec3::new(0.0, 1.0, 0.0), "{cut:?}");
        let s = m.settings();
        assert_eq!(s.clip_planes.len(), 2);
        assert_eq!(s.clip_planes[1], [1.0, 0.0, 0.0, 5.0]);
        assert_eq!(s.crop, start.crop);
    }

    #[test]
    fn the_transfer_function_applies_where_the_mode_uses_it() {
        let mut m = model();
        m.set_mode(Mode::Mip);
        assert!(m.settings().transfer_function.is_none());
        m.colorize = true;
        assert!(m.settings().transfer_function.is_some());
        m.colorize = false;
        m.set_mode(Mode::Composite);
        assert!(m.settings().transfer_function.is_some());
    }
}
