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
    /// Instead of azimuth and elevation: the direction from the volume's
    /// centre to the eye, and the view up, in world axes (for volumes whose
    /// up axis is z, which the orbit camera cannot roll to).
    #[serde(default)]
    pub direction: Option<[f32; 3]>,
    #[serde(default)]
    pub up: Option<[f32; 3]>,
    /// The region a study shows enlarged: left, top and side as fractions of
    /// the image (for the lobster, its legs).
    #[serde(default)]
    pub detail: Option<[f32; 3]>,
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
    parse_presets(PRESETS_JSON).expect("presets/gallery.json is valid (a test checks it)")
}

/// Presets from JSON text in the format of `presets/gallery.json`; every
/// render is checked (mode, transfer function) so errors show up front.
pub fn parse_presets(text: &str) -> std::result::Result<Vec<VolumePreset>, String> {
    let file: PresetFile = serde_json::from_str(text).map_err(|e| e.to_string())?;
    for v in &file.volumes {
        for r in &v.renders {
            r.settings(&v.volume)
                .map_err(|e| format!("{}/{}: {e}", v.volume, r.label))?;
            if r.direction.is_some() != r.up.is_some() {
                return Err(format!(
                    "{}/{}: give both direction and up, or neither",
                    v.volume, r.label
                ));
            }
        }
    }
    Ok(file.volumes)
}

/// The presets for a volume name, if any.
pub fn preset_for(name: &str) -> Option<VolumePreset> {
    presets().into_iter().find(|p| p.volume == name)
}

/// The bundled sample's gallery preset for `mode`, as `voxray render
/// --sample`, `voxray view`, the web page and the Python package's
/// `voxray.sample()` start from it: with no mode, the README picture (the
/// "bone" render); composite: bone; mip and iso: their renders; other modes
/// have none (their defaults apply).
pub fn sample_preset(mode: Option<Mode>) -> Result<Option<(RenderSettings, View)>> {
    let Some(p) = preset_for("lobster") else {
        return Ok(None);
    };
    let pick = match mode {
        None | Some(Mode::Composite) => p.renders.iter().find(|r| r.label == "bone"),
        Some(m) => p.renders.iter().find(|r| r.mode().ok() == Some(m)),
    };
    pick.map(|r| r.settings("lobster")).transpose()
}

impl RenderPreset {
    pub fn mode(&self) -> Result<Mode> {
        Mode::parse(&self.mode).ok_or_else(|| {
            Error::invalid(format!(
                "preset {}: unknown mode '{}'",
                self.label, self.mode
            ))
        })
    }

    pub fn transfer_function(&self, name: &str) -> Result<Option<TransferFunction>> {
        Ok(match &self.tf {
            None => None,
            Some(TfSpec::Name(n)) => Some(TransferFunction::resolve(n)?),
            Some(TfSpec::Points { colors, opacity }) => {
                let range = self.window.map(|[a, b]| (a, b)).unwrap_or((0.0, 255.0));
                let c: Vec<(f32, [f32; 3])> =
                    colors.iter().map(|p| (p[0], [p[1], p[2], p[3]])).collect();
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

impl RenderPreset {
    /// The detail region in pixels of a square image `n` wide.
    pub fn detail_rect(&self, n: u32) -> Option<crate::Rect> {
        self.detail.map(|[x, y, w]| {
            let side = ((w * n as f32).round() as u32).clamp(1, n);
            let at = |f: f32| ((f * n as f32).round() as u32).min(n - side);
            crate::Rect {
                x: at(x),
                y: at(y),
                w: side,
                h: side,
            }
        })
    }

    /// The camera for a square image of `volume`.
    pub fn camera(&self, volume: &Volume) -> Result<voxray_core::Camera> {
        let (_, view) = self.settings(&volume.name)?;
        let size = volume.box_size();
        Ok(match (self.direction, self.up) {
            (Some(d), Some(u)) => {
                let centre = size * 0.5;
                let dir = voxray_core::Vec3::new(d[0], d[1], d[2]).normalize();
                let distance =
                    voxray_core::Camera::fit_distance(size.length() * 0.5, view.fov, 1.0);
                let mut c = voxray_core::Camera::look_at(
                    centre + dir * distance,
                    centre,
                    voxray_core::Vec3::new(u[0], u[1], u[2]),
                    view.fov,
                )?;
                view.validate()?;
                c.half_height /= view.zoom;
                c
            }
            _ => voxray_core::Camera::orbit(size, &view, 1.0)?,
        })
    }
}

/// Renders for a volume without a stored preset: a MIP and a shaded
/// composite whose window starts above the most common (background) value.
pub fn automatic(volume: &Volume) -> Vec<RenderPreset> {
    let (lo, hi) = volume.value_range();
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
        direction: None,
        up: None,
        detail: None,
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

/// One picture of the gallery.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Shot {
    pub volume: String,
    pub title: String,
    pub label: String,
    pub mode: String,
    /// The PNG, relative to the sheet.
    pub file: String,
    /// The transfer function as ParaView JSON, where the preset defines its own.
    pub tf_file: Option<String>,
    /// A `voxray render` command that makes the same picture.
    pub command: String,
    pub ms: f64,
    /// The stored preset (false: chosen automatically from the histogram).
    pub preset: bool,
}

fn range_arg(r: [f32; 2]) -> String {
    format!("{}:{}", r[0], r[1])
}

/// The `voxray render` flags for a preset (the transfer function given as `tf_arg`).
fn command(input: &str, p: &RenderPreset, tf_arg: Option<&str>, size: u32) -> String {
    let mut c = format!("voxray render {input} -o {}.png --mode {}", p.label, p.mode);
    if let Some(t) = tf_arg {
        c += &format!(" --tf {t}");
    }
    if let Some(w) = p.window {
        c += &format!(" --window {}", range_arg(w));
    }
    if let Some(w) = p.clip_range {
        c += &format!(" --clip-range {}", range_arg(w));
    }
    if p.shade {
        c += " --shade";
    }
    if let Some([a, d, s, h]) = p.phong {
        c += &format!(" --ambient {a} --diffuse {d} --specular {s} --shininess {h}");
    }
    if let Some(i) = p.iso {
        c += &format!(" --iso {i}");
    }
    if let Some([r, g, b]) = p.iso_color {
        c += &format!(" --iso-color {r},{g},{b}");
    }
    if let Some(s) = p.step {
        c += &format!(" --step {s}");
    }
    if let Some(x) = p.alpha_exponent {
        c += &format!(" --alpha-exponent {x}");
    }
    if let Some([r, g, b]) = p.background {
        c += &format!(" --background {r},{g},{b}");
    }
    if p.ortho {
        c += " --projection ortho";
    }
    match (p.direction, p.up) {
        (Some(d), Some(u)) => {
            c += &format!(
                " --zoom {} --size {size}x{size}  (camera: from direction {},{},{} with up {},{},{}, which the orbit flags cannot give)",
                p.zoom, d[0], d[1], d[2], u[0], u[1], u[2]
            )
        }
        _ => {
            c += &format!(
                " --azimuth {} --elevation {} --zoom {} --size {size}x{size}",
                p.azimuth, p.elevation, p.zoom
            )
        }
    }
    c
}

/// Renders every preset of a volume (its stored ones, else automatic ones)
/// on the CPU into `out/images/` (and transfer functions into `out/tf/`).
pub fn render_volume(
    volume: &Volume,
    input: &str,
    presets: &[VolumePreset],
    out: &std::path::Path,
    size: u32,
) -> Result<Vec<Shot>> {
    let stored = presets.iter().find(|p| p.volume == volume.name).cloned();
    let (title, renders, is_preset) = match stored {
        Some(p) => (p.title, p.renders, true),
        None => (volume.name.clone(), automatic(volume), false),
    };
    let images = out.join("images");
    let tfs = out.join("tf");
    std::fs::create_dir_all(&images).map_err(|e| Error::io(&images, e))?;
    let renderer = voxray_cpu::CpuRenderer::new(volume)?;
    let mut shots = Vec::new();
    for p in &renders {
        let (settings, _) = p.settings(&volume.name)?;
        let camera = p.camera(volume)?;
        let t = std::time::Instant::now();
        let image = renderer.render(&settings, &camera, size, size)?.image;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let name = format!("{}-{}", volume.name, p.label);
        image.save_png(images.join(format!("{name}.png")))?;
        let (tf_file, tf_arg) = match (&p.tf, &settings.transfer_function) {
            (Some(TfSpec::Points { .. }), Some(tf)) => {
                std::fs::create_dir_all(&tfs).map_err(|e| Error::io(&tfs, e))?;
                let w = p.window.unwrap_or([0.0, 255.0]);
                tf.save_paraview(tfs.join(format!("{name}.json")), (w[0] as f64, w[1] as f64))?;
                (
                    Some(format!("tf/{name}.json")),
                    Some(format!("tf/{name}.json")),
                )
            }
            (Some(TfSpec::Name(n)), _) => (None, Some(n.clone())),
            _ => (None, None),
        };
        shots.push(Shot {
            volume: volume.name.clone(),
            title: title.clone(),
            label: p.label.clone(),
            mode: p.mode.clone(),
            file: format!("images/{name}.png"),
            tf_file,
            command: command(input, p, tf_arg.as_deref(), size),
            ms,
            preset: is_preset,
        });
    }
    Ok(shots)
}

/// Credits by volume name, from `catalog.json` beside the volumes' folder.
pub fn credits(data_dir: &std::path::Path) -> std::collections::BTreeMap<String, String> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(text) = std::fs::read_to_string(data_dir.join("catalog.json")) else {
        return out;
    };
    if let Ok(serde_json::Value::Array(items)) = serde_json::from_str::<serde_json::Value>(&text) {
        for it in items {
            if let (Some(n), Some(c)) = (it["name"].as_str(), it["licence_attribution"].as_str()) {
                out.insert(n.to_string(), c.to_string());
            }
        }
    }
    out
}

/// The contact sheet: one row per volume, its pictures side by side, each
/// with the command that makes it.
pub fn sheet(shots: &[Shot], credits: &std::collections::BTreeMap<String, String>) -> String {
    use crate::report::esc;
    use std::fmt::Write as _;
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>voxray gallery</title><style>\n\
body { font: 15px/1.45 system-ui, -apple-system, \"Segoe UI\", Roboto, sans-serif; color: #ddd; background: #111; margin: 2em auto; max-width: 1500px; padding: 0 1.5em; }\n\
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin: 1.6em 0 0.4em; border-bottom: 1px solid #333; }\n\
.row { display: flex; flex-wrap: wrap; gap: 12px; } figure { margin: 0; width: 360px; }\n\
figure img { width: 360px; height: 360px; display: block; background: #000; }\n\
figcaption { font-size: 12px; color: #aaa; } code { font-size: 11px; color: #9cf; word-break: break-all; }\n\
.credit { font-size: 12px; color: #888; } a { color: #9cf; }\n\
</style></head><body>\n<h1>voxray gallery</h1>\n<p>Each volume with the transfer function and view stored as its preset (crates/voxray-study/presets/gallery.json); volumes without one get an automatic MIP and composite. Rendered on the CPU; under each picture the command that makes it.</p>\n",
    );
    let mut i = 0;
    while i < shots.len() {
        let v = &shots[i].volume;
        let group: Vec<&Shot> = shots[i..].iter().take_while(|s| &s.volume == v).collect();
        i += group.len();
        let _ = write!(
            h,
            "<h2 id=\"{}\">{}{}</h2>\n<div class=\"row\">",
            esc(v),
            esc(&group[0].title),
            if group[0].preset { "" } else { " (automatic)" }
        );
        for s in &group {
            let _ = write!(
                h,
                "<figure><a href=\"{f}\"><img src=\"{f}\" alt=\"{v} {l}\" loading=\"lazy\"></a><figcaption><b>{l}</b> ({m}, {ms:.0} ms){tf}<br><code>{c}</code></figcaption></figure>",
                f = esc(&s.file),
                v = esc(v),
                l = esc(&s.label),
                m = esc(&s.mode),
                ms = s.ms,
                tf = s
                    .tf_file
                    .as_ref()
                    .map(|t| format!(" · <a href=\"{}\">transfer function (ParaView JSON)</a>", esc(t)))
                    .unwrap_or_default(),
                c = esc(&s.command)
            );
        }
        h += "</div>\n";
        if let Some(c) = credits.get(v.as_str()) {
            let _ = writeln!(h, "<p class=\"credit\">Data: {}</p>", esc(c));
        }
    }
    h += "</body></html>\n";
    h
}
