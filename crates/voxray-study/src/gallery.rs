//! The gallery: presets (transfer function, window, view, per mode) chosen
//! by eye for the shared volumes, stored in `presets/gallery.json`, and the
//! HTML contact sheet that shows them.

use serde::Deserialize;
use voxray_core::{
    Error, Mode, Projection, RenderSettings, Result, TransferFunction, View, Volume,
};

const PRESETS_JSON: &str = include_str!("../presets/gallery.json");

/// One picture of a volume: the render settings and the view in the
/// schema every part of voxray shares (`RenderSettings` and `View`'s serde
/// form: field names as in Rust, every field optional; a transfer function
/// is a preset's name or `{name, colors, opacity}` with positions in 0..1
/// over the window), plus what only the gallery needs.
#[derive(Clone, Debug, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderPreset {
    /// Short name, unique within the volume ("bone", "mip", …).
    pub label: String,
    /// Everything the renderer takes besides the camera.
    pub settings: RenderSettings,
    /// The orbit camera (azimuth, elevation, zoom, projection, fov).
    #[serde(default)]
    pub view: View,
    /// Instead of azimuth and elevation: the direction from the volume's
    /// centre to the eye, and the view up, in world axes (for volumes whose
    /// up axis is z, which the orbit camera cannot roll to).
    #[serde(default)]
    pub direction: Option<[f32; 3]>,
    /// The view up that goes with `direction`.
    #[serde(default)]
    pub up: Option<[f32; 3]>,
    /// The region a study shows enlarged: left, top and side as fractions of
    /// the image (for the lobster, its legs).
    #[serde(default)]
    pub detail: Option<[f32; 3]>,
}

/// The presets of one volume, by its name (the file stem).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VolumePreset {
    /// The volume's name (its file stem), as `Volume::name` gives it.
    pub volume: String,
    /// The volume's heading on the contact sheet ("Lobster (CT, 301×324×56)").
    pub title: String,
    /// Its pictures, in the order the sheet shows them.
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
    /// The render mode.
    pub fn mode(&self) -> Result<Mode> {
        Ok(self.settings.mode)
    }

    /// The render settings and view this preset stands for, checked as
    /// every renderer checks them.
    pub fn settings(&self, volume: &str) -> Result<(RenderSettings, View)> {
        let bad = |e: Error| Error::invalid(format!("preset {volume}/{}: {e}", self.label));
        self.settings.validate().map_err(bad)?;
        self.view.validate().map_err(bad)?;
        Ok((self.settings.clone(), self.view))
    }

    /// Whether the transfer function is one of the built-in presets (the
    /// gallery names it) rather than the preset's own (written out as a file).
    fn builtin_tf(&self) -> Option<&str> {
        let tf = self.settings.transfer_function.as_ref()?;
        (voxray_core::tf::preset(&tf.name).as_ref() == Some(tf)).then_some(tf.name.as_str())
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
        settings: RenderSettings {
            mode: Mode::Mip,
            window: Some((lo, hi)),
            ..RenderSettings::default()
        },
        view: View {
            azimuth: 30.0,
            elevation: 20.0,
            zoom: 1.3,
            ..View::default()
        },
        direction: None,
        up: None,
        detail: None,
    };
    let tf = TransferFunction::from_data_points(
        &format!("{}-composite", volume.name),
        (start, hi),
        &[
            (start, [0.27, 0.0, 0.33]),
            (start + (hi - start) * 0.5, [0.13, 0.57, 0.55]),
            (hi, [0.99, 0.91, 0.14]),
        ],
        &[(start, 0.0), (hi, 0.6)],
    );
    vec![
        base.clone(),
        RenderPreset {
            label: "composite".into(),
            settings: RenderSettings {
                mode: Mode::Composite,
                transfer_function: Some(tf),
                window: Some((start, hi)),
                shade: true,
                ..RenderSettings::default()
            },
            ..base
        },
    ]
}

/// One picture of the gallery.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Shot {
    /// The volume's name.
    pub volume: String,
    /// The volume's heading on the sheet (its name where it has no stored presets).
    pub title: String,
    /// The preset's label ("bone", "mip", …).
    pub label: String,
    /// The render mode (`Mode::name`).
    pub mode: String,
    /// The PNG, relative to the sheet.
    pub file: String,
    /// The transfer function as ParaView JSON, where the preset defines its own.
    pub tf_file: Option<String>,
    /// A `voxray render` command that makes the same picture.
    pub command: String,
    /// Time of the CPU render, in milliseconds.
    pub ms: f64,
    /// The stored preset (false: chosen automatically from the histogram).
    pub preset: bool,
}

fn range_arg((lo, hi): (f32, f32)) -> String {
    format!("{lo}:{hi}")
}

/// The `voxray render` flags for a preset (the transfer function given as
/// `tf_arg`): the mode, and every setting that differs from the default.
fn command(input: &str, p: &RenderPreset, tf_arg: Option<&str>, size: u32) -> String {
    let (s, v) = (&p.settings, &p.view);
    let (ds, dv) = (RenderSettings::default(), View::default());
    let mut c = format!(
        "voxray render {input} -o {}.png --mode {}",
        p.label,
        s.mode.name()
    );
    if let Some(t) = tf_arg {
        c += &format!(" --tf {t}");
    }
    if s.interpolation != ds.interpolation {
        c += &format!(" --interp {}", s.interpolation.name());
    }
    if let Some(w) = s.window {
        c += &format!(" --window {}", range_arg(w));
    }
    if let Some(w) = s.clip_range {
        c += &format!(" --clip-range {}", range_arg(w));
    }
    if s.shade {
        c += " --shade";
        let ph = s.phong;
        if ph != ds.phong {
            c += &format!(
                " --ambient {} --diffuse {} --specular {} --shininess {}",
                ph.ambient, ph.diffuse, ph.specular, ph.shininess
            );
        }
    }
    if let Some(i) = s.iso_value {
        c += &format!(" --iso {i}");
    }
    if let Some([r, g, b]) = s.iso_color {
        c += &format!(" --iso-color {r},{g},{b}");
    }
    if s.step != ds.step {
        c += &format!(" --step {}", s.step);
    }
    if s.alpha_exponent != ds.alpha_exponent {
        c += &format!(" --alpha-exponent {}", s.alpha_exponent);
    }
    if s.background != ds.background {
        let [r, g, b] = s.background;
        c += &format!(" --background {r},{g},{b}");
    }
    if v.projection == Projection::Orthographic {
        c += " --projection ortho";
    }
    if v.fov != dv.fov {
        c += &format!(" --fov {}", v.fov);
    }
    if let Some(a) = v.anatomical {
        c += &format!(" --view {}", a.name());
    }
    match (p.direction, p.up) {
        (Some(d), Some(u)) => {
            c += &format!(
                " --zoom {} --size {size}x{size}  (camera: from direction {},{},{} with up {},{},{}, which the orbit flags cannot give)",
                v.zoom, d[0], d[1], d[2], u[0], u[1], u[2]
            )
        }
        _ => {
            c += &format!(
                " --azimuth {} --elevation {} --zoom {} --size {size}x{size}",
                v.azimuth, v.elevation, v.zoom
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
        let (tf_file, tf_arg) = match (&settings.transfer_function, p.builtin_tf()) {
            (Some(_), Some(n)) => (None, Some(n.to_string())),
            (Some(tf), None) => {
                std::fs::create_dir_all(&tfs).map_err(|e| Error::io(&tfs, e))?;
                let (lo, hi) = settings.window.unwrap_or((0.0, 255.0));
                tf.save_paraview(tfs.join(format!("{name}.json")), (lo as f64, hi as f64))?;
                (
                    Some(format!("tf/{name}.json")),
                    Some(format!("tf/{name}.json")),
                )
            }
            _ => (None, None),
        };
        shots.push(Shot {
            volume: volume.name.clone(),
            title: title.clone(),
            label: p.label.clone(),
            mode: settings.mode.name().to_string(),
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
