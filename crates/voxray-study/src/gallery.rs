//! The gallery: presets (transfer function, window, view, per mode) chosen
//! by eye for the shared volumes, stored in `presets/gallery.json`, and the
//! HTML contact sheet that shows them.

use serde::Deserialize;
use voxray_core::{
    Error, Interpolation, Mode, Phong, Projection, RenderSettings, Result, TransferFunction, View,
    Volume,
};

const PRESETS_JSON: &str = include_str!("../presets/gallery.json");

/// A transfer function: a built-in preset's name, or points in data units
/// over the render's window.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum TfSpec {
    Name(String),
    Points {
        /// [value, r, g, b]
        colors: Vec<[f32; 4]>,
        /// [value, alpha] or [value, alpha, midpoint, sharpness]
        opacity: Vec<Vec<f32>>,
    },
}

/// One picture of a volume.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderPreset {
    /// Short name, unique within the volume ("bone", "mip", …).
    pub label: String,
    pub mode: String,
    #[serde(default)]
    pub tf: Option<TfSpec>,
    #[serde(default)]
    pub window: Option<[f32; 2]>,
    #[serde(default)]
    pub clip_range: Option<[f32; 2]>,
    #[serde(default)]
    pub shade: bool,
    /// ambient, diffuse, specular, shininess
    #[serde(default)]
    pub phong: Option<[f32; 4]>,
    #[serde(default)]
    pub iso: Option<f32>,
    #[serde(default)]
    pub iso_color: Option<[f32; 3]>,
    #[serde(default)]
    pub step: Option<f32>,
    #[serde(default)]
    pub alpha_exponent: Option<f32>,
    #[serde(default)]
    pub background: Option<[f32; 3]>,
    #[serde(default)]
    pub azimuth: f32,
    #[serde(default)]
    pub elevation: f32,
    #[serde(default = "one")]
    pub zoom: f32,
    #[serde(default)]
    pub ortho: bool,
}

fn one() -> f32 {
    1.0
}

/// The presets of one volume, by its name (the file stem).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumePreset {
    pub volume: String,
    pub title: String,
    pub renders: Vec<RenderPreset>,
}

#[derive(Deserialize)]
struct PresetFile {
    volumes: Vec<VolumePreset>,
}

/// All stored presets.
pub fn presets() -> Vec<VolumePreset> {
    serde_json::from_str::<PresetFile>(PRESETS_JSON)
        .expect("presets/gallery.json is valid (a test checks it)")
        .volumes
}

/// The presets for a volume name, if any.
pub fn preset_for(name: &str) -> Option<VolumePreset> {
    presets().into_iter().find(|p| p.volume == name)
}

impl RenderPreset {
    pub fn mode(&self) -> Result<Mode> {
        Mode::parse(&self.mode).ok_or_else(|| {
            Error::invalid(format!("preset {}: unknown mode '{}'", self.label, self.mode))
        })
    }

    pub fn transfer_function(&self, name: &str) -> Result<Option<TransferFunction>> {
        Ok(match &self.tf {
            None => None,
            Some(TfSpec::Name(n)) => Some(TransferFunction::resolve(n)?),
            Some(TfSpec::Points { colors, opacity }) => {
                let range = self.window.map(|[a, b]| (a, b)).unwrap_or((0.0, 255.0));
                let c: Vec<(f32, [f32; 3])> = colors.iter().map(|p| (p[0], [p[1], p[2], p[3]])).collect();
                let o: Vec<(f32, f32)> = opacity.iter().map(|p| (p[0], p[1])).collect();
                let mut tf = TransferFunction::from_data_points(name, range, &c, &o);
                // Midpoint and sharpness, where given, in the same order as sorted.
                let mut shaped: Vec<(f32, f32, f32)> = opacity
                    .iter()
                    .filter(|p| p.len() >= 4)
                    .map(|p| (p[0], p[2], p[3]))
                    .collect();
                shaped.sort_by(|a, b| a.0.total_cmp(&b.0));
                for (x, mid, sharp) in shaped {
                    let t = (x - range.0) / (range.1 - range.0);
                    if let Some(p) = tf.opacity.iter_mut().find(|p| (p.x - t).abs() < 1e-6) {
                        p.midpoint = mid;
                        p.sharpness = sharp;
                    }
                }
                Some(tf)
            }
        })
    }

    /// The render settings and view this preset stands for.
    pub fn settings(&self, volume: &str) -> Result<(RenderSettings, View)> {
        let mode = self.mode()?;
        let tf_name = format!("{volume}-{}", self.label);
        let mut s = RenderSettings {
            mode,
            interpolation: Interpolation::Linear,
            window: self.window.map(|[a, b]| (a, b)),
            clip_range: self.clip_range.map(|[a, b]| (a, b)),
            transfer_function: self.transfer_function(&tf_name)?,
            shade: self.shade,
            iso_value: self.iso,
            iso_color: self.iso_color,
            ..RenderSettings::default()
        };
        if let Some(st) = self.step {
            s.step = st;
        }
        if let Some(x) = self.alpha_exponent {
            s.alpha_exponent = x;
        }
        if let Some(b) = self.background {
            s.background = b;
        }
        if let Some([a, d, sp, sh]) = self.phong {
            s.phong = Phong {
                ambient: a,
                diffuse: d,
                specular: sp,
                shininess: sh,
            };
        }
        let view = View {
            azimuth: self.azimuth,
            elevation: self.elevation,
            zoom: self.zoom,
            projection: if self.ortho {
                Projection::Orthographic
            } else {
                Projection::Perspective
            },
            ..View::default()
        };
        Ok((s, view))
    }
}

/// Renders for a volume without a stored preset: a MIP and a shaded
/// composite whose window starts above the most common (background) value.
pub fn automatic(volume: &Volume) -> Vec<RenderPreset> {
    let (lo, hi) = volume.value_range;
    let hist = volume.histogram(256);
    let peak = hist
        .iter()
        .enumerate()
        .max_by_key(|(i, &c)| (c, std::cmp::Reverse(*i)))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let bin = |i: usize| lo + (hi - lo) * i as f64 / 256.0;
    // Start the window past the background peak.
    let start = bin((peak + 8).min(200)) as f32;
    let (lo, hi) = (lo as f32, hi as f32);
    let base = RenderPreset {
        label: "mip".into(),
        mode: "mip".into(),
        tf: None,
        window: Some([lo, hi]),
        clip_range: None,
        shade: false,
        phong: None,
        iso: None,
        iso_color: None,
        step: None,
        alpha_exponent: None,
        background: None,
        azimuth: 30.0,
        elevation: 20.0,
        zoom: 1.3,
        ortho: false,
    };
    vec![
        base.clone(),
        RenderPreset {
            label: "composite".into(),
            mode: "composite".into(),
            tf: Some(TfSpec::Points {
                colors: vec![
                    [start, 0.27, 0.0, 0.33],
                    [start + (hi - start) * 0.5, 0.13, 0.57, 0.55],
                    [hi, 0.99, 0.91, 0.14],
                ],
                opacity: vec![vec![start, 0.0], vec![hi, 0.6]],
            }),
            window: Some([start, hi]),
            shade: true,
            ..base
        },
    ]
}
