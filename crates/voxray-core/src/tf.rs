//! Transfer functions: piecewise-linear colour points and opacity points (with
//! ParaView's midpoint and sharpness), positions normalised to [0, 1] over the
//! window, baked into a 256-entry RGBA table that the renderers interpolate.
//!
//! Opacity is per unit step (one smallest-spacing length of ray).

use crate::error::{Error, Result};
use serde_json::{json, Value};
use std::path::Path;

/// Number of entries in a baked table.
pub const TABLE_SIZE: usize = 256;

/// A colour point of a transfer function.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColorPoint {
    /// Position in [0, 1] over the window.
    pub x: f32,
    /// RGB, each 0..1.
    pub rgb: [f32; 3],
}

/// An opacity point of a transfer function.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpacityPoint {
    /// Position in [0, 1] over the window.
    pub x: f32,
    /// Opacity at `x`, 0..1: per unit step (one voxel) when opacity correction is on.
    pub alpha: f32,
    /// ParaView's shaping of the stretch to the next point: where the value is
    /// half-way (0..1, default 0.5) and how sharp the step is (0 linear, 1 a step).
    #[serde(default = "half")]
    pub midpoint: f32,
    /// How sharp the stretch to the next point is: 0 linear, 1 a step (default 0).
    #[serde(default)]
    pub sharpness: f32,
}

fn half() -> f32 {
    0.5
}

impl OpacityPoint {
    /// A point of opacity `alpha` at `x`, linear to the next (midpoint 0.5, sharpness 0).
    pub fn new(x: f32, alpha: f32) -> Self {
        OpacityPoint {
            x,
            alpha,
            midpoint: 0.5,
            sharpness: 0.0,
        }
    }
}

/// Colour and opacity over a window (serde: name, colors, opacity; the
/// points sorted by x, as `sort` leaves them). A built-in preset's name
/// (`"ct-bone"`) deserializes to that preset, so settings files and the
/// gallery's presets can name one instead of spelling out its points.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TransferFunction {
    /// Its name (a preset's own for presets), as the editor shows it and ParaView files store it.
    pub name: String,
    /// Colour points, sorted by x.
    pub colors: Vec<ColorPoint>,
    /// Opacity points, sorted by x.
    pub opacity: Vec<OpacityPoint>,
}

/// What JSON gives, sorted into a `TransferFunction` on the way in (the
/// table baking relies on sorted points).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TfFields {
    name: String,
    colors: Vec<ColorPoint>,
    opacity: Vec<OpacityPoint>,
}

impl<'de> serde::Deserialize<'de> for TransferFunction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        // By hand rather than an untagged enum, so that a misspelt field keeps
        // serde's own message ("unknown field `colour`") instead of "no variant matched".
        struct Either;
        impl<'de> serde::de::Visitor<'de> for Either {
            type Value = TransferFunction;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a preset's name or {name, colors, opacity}")
            }
            fn visit_str<E: serde::de::Error>(
                self,
                name: &str,
            ) -> std::result::Result<Self::Value, E> {
                preset(name).ok_or_else(|| {
                    E::custom(format!(
                        "unknown transfer function preset '{name}' (presets: {})",
                        preset_names().join(", ")
                    ))
                })
            }
            fn visit_map<M: serde::de::MapAccess<'de>>(
                self,
                m: M,
            ) -> std::result::Result<Self::Value, M::Error> {
                use serde::Deserialize as _;
                TfFields::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                    .map(Into::into)
            }
        }
        d.deserialize_any(Either)
    }
}

impl From<TfFields> for TransferFunction {
    fn from(f: TfFields) -> Self {
        let mut tf = TransferFunction {
            name: f.name,
            colors: f.colors,
            opacity: f.opacity,
        };
        tf.sort();
        tf
    }
}

impl TransferFunction {
    /// Builds a transfer function from points in data units over `range`
    /// (the window they are meant for); positions are normalised onto it.
    pub fn from_data_points(
        name: &str,
        range: (f32, f32),
        colors: &[(f32, [f32; 3])],
        opacity: &[(f32, f32)],
    ) -> Self {
        let n = |x: f32| {
            if range.1 > range.0 {
                (x - range.0) / (range.1 - range.0)
            } else {
                0.0
            }
        };
        let mut tf = TransferFunction {
            name: name.to_string(),
            colors: colors
                .iter()
                .map(|&(x, rgb)| ColorPoint { x: n(x), rgb })
                .collect(),
            opacity: opacity
                .iter()
                .map(|&(x, a)| OpacityPoint::new(n(x), a))
                .collect(),
        };
        tf.sort();
        tf
    }

    /// Sorts both point lists by x (what `bake` and the lookups rely on).
    pub fn sort(&mut self) {
        self.colors.sort_by(|a, b| a.x.total_cmp(&b.x));
        self.opacity.sort_by(|a, b| a.x.total_cmp(&b.x));
    }

    /// Colour at normalised position `t` (piecewise linear in RGB, constant past the ends).
    pub fn color_at(&self, t: f32) -> [f32; 3] {
        let c = &self.colors;
        match c.len() {
            0 => [t.clamp(0.0, 1.0); 3],
            // One point (whatever its position, NaN included) is the colour everywhere.
            1 => c[0].rgb,
            _ if t <= c[0].x => c[0].rgb,
            n if t >= c[n - 1].x => c[n - 1].rgb,
            _ => {
                let i = c.windows(2).position(|w| t < w[1].x).unwrap_or(c.len() - 2);
                let (a, b) = (c[i], c[i + 1]);
                let f = if b.x > a.x {
                    (t - a.x) / (b.x - a.x)
                } else {
                    1.0
                };
                [0, 1, 2].map(|k| a.rgb[k] + (b.rgb[k] - a.rgb[k]) * f)
            }
        }
    }

    /// Opacity at normalised position `t`, with ParaView's midpoint/sharpness shaping.
    pub fn opacity_at(&self, t: f32) -> f32 {
        let p = &self.opacity;
        match p.len() {
            0 => t.clamp(0.0, 1.0),
            1 => p[0].alpha,
            _ if t <= p[0].x => p[0].alpha,
            n if t >= p[n - 1].x => p[n - 1].alpha,
            _ => {
                let i = p.windows(2).position(|w| t < w[1].x).unwrap_or(p.len() - 2);
                let (a, b) = (p[i], p[i + 1]);
                let f = if b.x > a.x {
                    (t - a.x) / (b.x - a.x)
                } else {
                    1.0
                };
                shaped(f, a.alpha, b.alpha, a.midpoint, a.sharpness)
            }
        }
    }

    /// The 256-entry RGBA table: entry i holds the colour and opacity at t = i/255.
    pub fn bake(&self) -> [[f32; 4]; TABLE_SIZE] {
        let mut table = [[0.0; 4]; TABLE_SIZE];
        for (i, e) in table.iter_mut().enumerate() {
            let t = i as f32 / (TABLE_SIZE - 1) as f32;
            let c = self.color_at(t);
            *e = [c[0], c[1], c[2], self.opacity_at(t).clamp(0.0, 1.0)];
        }
        table
    }

    /// Reads the first (or the named) preset from a ParaView colour-map JSON
    /// file. Positions are rescaled from the file's own range onto [0, 1].
    pub fn load_paraview(path: impl AsRef<Path>, name: Option<&str>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse_paraview(&text, name).map_err(|m| Error::file(path, m))
    }

    /// `load_paraview` from the JSON text itself; errors are messages without the file.
    pub fn parse_paraview(text: &str, name: Option<&str>) -> std::result::Result<Self, String> {
        let v: Value = serde_json::from_str(text).map_err(|e| format!("not valid JSON: {e}"))?;
        let presets: Vec<&Value> = match &v {
            Value::Array(a) => a.iter().collect(),
            Value::Object(_) => vec![&v],
            _ => return Err("expected a list of ParaView colour-map presets".into()),
        };
        let preset = match name {
            Some(n) => presets
                .iter()
                .find(|p| p.get("Name").and_then(Value::as_str) == Some(n))
                .ok_or_else(|| format!("no preset named '{n}' in the file"))?,
            None => presets
                .iter()
                .find(|p| p.get("RGBPoints").is_some())
                .ok_or("no preset with RGBPoints in the file")?,
        };
        let nums = |key: &str| -> std::result::Result<Option<Vec<f64>>, String> {
            match preset.get(key) {
                None => Ok(None),
                Some(Value::Array(a)) => a
                    .iter()
                    .map(|x| {
                        x.as_f64()
                            .ok_or(format!("{key} holds something that is not a number"))
                    })
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map(Some),
                Some(_) => Err(format!("{key} is not a list of numbers")),
            }
        };
        let rgb = nums("RGBPoints")?.ok_or("preset has no RGBPoints")?;
        if rgb.is_empty() || rgb.len() % 4 != 0 {
            return Err(format!(
                "RGBPoints must hold x, r, g, b quadruples, it has {} numbers",
                rgb.len()
            ));
        }
        let opacity = nums("Points")?;
        if let Some(o) = &opacity {
            if o.is_empty() || o.len() % 4 != 0 {
                return Err(format!(
                    "Points must hold x, alpha, midpoint, sharpness quadruples, it has {} numbers",
                    o.len()
                ));
            }
        }
        // ParaView rescales every point to the data range; voxray rescales to the window.
        let xs = rgb
            .chunks(4)
            .map(|c| c[0])
            .chain(opacity.iter().flat_map(|o| o.chunks(4).map(|c| c[0])));
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
        let norm = |x: f64| {
            if hi > lo {
                ((x - lo) / (hi - lo)) as f32
            } else {
                0.0
            }
        };
        let mut tf = TransferFunction {
            name: preset
                .get("Name")
                .and_then(Value::as_str)
                .unwrap_or("unnamed")
                .to_string(),
            colors: rgb
                .chunks(4)
                .map(|c| ColorPoint {
                    x: norm(c[0]),
                    rgb: [c[1] as f32, c[2] as f32, c[3] as f32],
                })
                .collect(),
            opacity: match opacity {
                Some(o) => o
                    .chunks(4)
                    .map(|c| OpacityPoint {
                        x: norm(c[0]),
                        alpha: c[1] as f32,
                        midpoint: (c[2] as f32).clamp(0.0, 1.0),
                        sharpness: (c[3] as f32).clamp(0.0, 1.0),
                    })
                    .collect(),
                // A colour map alone: a linear opacity ramp, as ParaView starts with.
                None => vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(1.0, 1.0)],
            },
        };
        tf.sort();
        Ok(tf)
    }

    /// The ParaView JSON of this transfer function with positions in data
    /// units over `range` (the window it is used with).
    pub fn to_paraview_json(&self, range: (f64, f64)) -> String {
        let d = |x: f32| range.0 + x as f64 * (range.1 - range.0);
        let rgb: Vec<f64> = self
            .colors
            .iter()
            .flat_map(|c| [d(c.x), c.rgb[0] as f64, c.rgb[1] as f64, c.rgb[2] as f64])
            .collect();
        let pts: Vec<f64> = self
            .opacity
            .iter()
            .flat_map(|p| {
                [
                    d(p.x),
                    p.alpha as f64,
                    p.midpoint as f64,
                    p.sharpness as f64,
                ]
            })
            .collect();
        let v =
            json!([{ "ColorSpace": "RGB", "Name": self.name, "RGBPoints": rgb, "Points": pts }]);
        serde_json::to_string_pretty(&v).unwrap()
    }

    /// Writes `to_paraview_json(range)` to `path`.
    pub fn save_paraview(&self, path: impl AsRef<Path>, range: (f64, f64)) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_paraview_json(range)).map_err(|e| Error::io(path, e))
    }

    /// 8-bit RGB, `w`×`h` (`voxray tf show`): the colour bar (top third) and,
    /// below it, the opacity curve on [0, 1] as a white line, the area under it
    /// filled with the colour, over a checkerboard.
    pub fn draw(&self, w: u32, h: u32) -> Vec<u8> {
        let table = self.bake();
        let bar = h / 3;
        let mut out = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let e = crate::math::table_lookup(&table, x as f32 * 255.0 / (w - 1) as f32);
                let px = if y < bar {
                    [e[0], e[1], e[2]]
                } else if y == bar {
                    [0.0; 3]
                } else {
                    let level = 1.0 - (y - bar - 1) as f32 / (h - bar - 2) as f32;
                    let checker = if ((x / 8) + (y / 8)) % 2 == 0 {
                        0.35
                    } else {
                        0.25
                    };
                    let line = (level - e[3]).abs() < 1.5 / (h - bar) as f32;
                    if line {
                        [1.0; 3]
                    } else if level < e[3] {
                        [e[0], e[1], e[2]]
                    } else {
                        [checker; 3]
                    }
                };
                out.extend(px.map(crate::image::to_u8));
            }
        }
        out
    }

    /// A built-in preset by name, or a ParaView JSON file (`file.json` or `file.json:PresetName`).
    pub fn resolve(spec: &str) -> Result<Self> {
        if let Some(p) = preset(spec) {
            return Ok(p);
        }
        let (file, name) = match spec.rsplit_once(':') {
            Some((f, n)) if f.ends_with(".json") => (f, Some(n)),
            _ => (spec, None),
        };
        if Path::new(file).exists() || file.ends_with(".json") {
            return Self::load_paraview(file, name);
        }
        Err(Error::invalid(format!(
            "unknown transfer function '{spec}': not a preset ({}) and not a JSON file",
            preset_names().join(", ")
        )))
    }
}

/// ParaView's (vtkPiecewiseFunction's) shaping between two opacity points:
/// the midpoint moves where the value is half-way, the sharpness bends the
/// curve from linear (0) toward a step (1) with a Hermite curve.
fn shaped(f: f32, v1: f32, v2: f32, midpoint: f32, sharpness: f32) -> f32 {
    let m = midpoint.clamp(1e-5, 1.0 - 1e-5);
    let mut x = if f < m {
        0.5 * f / m
    } else {
        0.5 + 0.5 * (f - m) / (1.0 - m)
    };
    if sharpness > 0.99 {
        return if x < 0.5 { v1 } else { v2 };
    }
    if sharpness < 0.01 {
        return v1 + (v2 - v1) * x;
    }
    if x < 0.5 {
        x = 0.5 * (x * 2.0).powf(1.0 + 10.0 * sharpness);
    } else if x > 0.5 {
        x = 1.0 - 0.5 * ((1.0 - x) * 2.0).powf(1.0 + 10.0 * sharpness);
    }
    let (ss, sss) = (x * x, x * x * x);
    let h1 = 2.0 * sss - 3.0 * ss + 1.0;
    let h2 = -2.0 * sss + 3.0 * ss;
    let h3 = sss - 2.0 * ss + x;
    let h4 = sss - ss;
    let t = (1.0 - sharpness) * (v2 - v1);
    let v = h1 * v1 + h2 * v2 + h3 * t + h4 * t;
    v.clamp(v1.min(v2), v1.max(v2))
}

fn c(x: f32, r: f32, g: f32, b: f32) -> ColorPoint {
    ColorPoint { x, rgb: [r, g, b] }
}
fn o(x: f32, a: f32) -> OpacityPoint {
    OpacityPoint::new(x, a)
}

/// Points given over a range in data units, as the presets of ParaView and
/// 3D Slicer are, normalised onto [0, 1].
fn over(
    lo: f32,
    hi: f32,
    colors: &[ColorPoint],
    opacity: &[OpacityPoint],
) -> (Vec<ColorPoint>, Vec<OpacityPoint>) {
    let n = |x: f32| (x - lo) / (hi - lo);
    (
        colors
            .iter()
            .map(|p| ColorPoint { x: n(p.x), ..*p })
            .collect(),
        opacity
            .iter()
            .map(|p| OpacityPoint { x: n(p.x), ..*p })
            .collect(),
    )
}

/// Names of the built-in presets, in the order `voxray tf list` shows them.
pub fn preset_names() -> Vec<&'static str> {
    PRESETS.iter().map(|(n, _)| *n).collect()
}

const PRESETS: &[(&str, &str)] = &[
    ("grey", "black to white, opacity a linear ramp"),
    (
        "ct-bone",
        "CT bone: soft tissue faint and red, bone opaque ivory (window e.g. -1000:2000 HU)",
    ),
    (
        "ct-skin-muscle",
        "CT skin and muscle: skin pale, muscle red, bone white (window e.g. -1000:1000 HU)",
    ),
    (
        "mr-default",
        "MR: dark background transparent, tissue warm to white",
    ),
    ("hot-metal", "black, red, yellow, white; opacity a ramp"),
    (
        "viridis",
        "perceptually uniform blue-green-yellow; opacity a ramp",
    ),
    (
        "cool-warm",
        "diverging blue-white-red (Moreland); opacity a ramp",
    ),
];

/// A one-line description of a preset.
pub fn preset_description(name: &str) -> Option<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, d)| *d)
}

/// A built-in preset.
pub fn preset(name: &str) -> Option<TransferFunction> {
    let ramp = || vec![o(0.0, 0.0), o(1.0, 1.0)];
    let (colors, opacity) = match name {
        "grey" | "gray" => (vec![c(0.0, 0.0, 0.0, 0.0), c(1.0, 1.0, 1.0, 1.0)], ramp()),
        // After 3D Slicer's CT-Bone, whose points are in Hounsfield units on [-3024, 3071].
        "ct-bone" => over(
            -1024.0,
            3071.0,
            &[
                c(-1024.0, 0.0, 0.0, 0.0),
                c(-16.0, 0.73, 0.25, 0.30),
                c(641.0, 0.91, 0.82, 0.55),
                c(3071.0, 1.0, 1.0, 1.0),
            ],
            &[
                o(-1024.0, 0.0),
                o(-16.0, 0.0),
                o(641.0, 0.72),
                o(3071.0, 0.71),
            ],
        ),
        // After 3D Slicer's CT-Muscle.
        "ct-skin-muscle" => over(
            -1024.0,
            3071.0,
            &[
                c(-1024.0, 0.0, 0.0, 0.0),
                c(-155.0, 0.55, 0.25, 0.15),
                c(218.0, 0.88, 0.60, 0.29),
                c(420.0, 1.0, 0.94, 0.95),
                c(3071.0, 0.83, 0.66, 1.0),
            ],
            &[
                o(-1024.0, 0.0),
                o(-155.0, 0.0),
                o(218.0, 0.68),
                o(420.0, 0.83),
                o(3071.0, 0.80),
            ],
        ),
        // After 3D Slicer's MR-Default on [0, 1024].
        "mr-default" => over(
            0.0,
            1024.0,
            &[
                c(0.0, 0.0, 0.0, 0.0),
                c(20.0, 0.17, 0.0, 0.0),
                c(40.0, 0.40, 0.15, 0.08),
                c(120.0, 0.78, 0.61, 0.38),
                c(220.0, 0.85, 0.84, 0.79),
                c(1024.0, 1.0, 1.0, 1.0),
            ],
            &[
                o(0.0, 0.0),
                o(20.0, 0.0),
                o(40.0, 0.15),
                o(120.0, 0.3),
                o(220.0, 0.375),
                o(1024.0, 0.5),
            ],
        ),
        "hot-metal" => (
            vec![
                c(0.0, 0.0, 0.0, 0.0),
                c(0.4, 0.8, 0.0, 0.0),
                c(0.7, 1.0, 0.7, 0.0),
                c(1.0, 1.0, 1.0, 1.0),
            ],
            ramp(),
        ),
        // Samples of matplotlib's viridis.
        "viridis" => (
            [
                (0.0, [0.267, 0.005, 0.329]),
                (0.125, [0.283, 0.141, 0.458]),
                (0.25, [0.254, 0.265, 0.530]),
                (0.375, [0.207, 0.372, 0.553]),
                (0.5, [0.164, 0.471, 0.558]),
                (0.625, [0.128, 0.567, 0.551]),
                (0.75, [0.135, 0.659, 0.518]),
                (0.875, [0.267, 0.749, 0.441]),
                (1.0, [0.993, 0.906, 0.144]),
            ]
            .iter()
            .map(|&(x, rgb)| ColorPoint { x, rgb })
            .collect(),
            ramp(),
        ),
        "cool-warm" => (
            vec![
                c(0.0, 0.23, 0.299, 0.754),
                c(0.5, 0.865, 0.865, 0.865),
                c(1.0, 0.706, 0.016, 0.150),
            ],
            ramp(),
        ),
        _ => return None,
    };
    let name = if name == "gray" { "grey" } else { name };
    let mut tf = TransferFunction {
        name: name.to_string(),
        colors,
        opacity,
    };
    tf.sort();
    Some(tf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_bakes_to_valid_table() {
        for name in preset_names() {
            let t = preset(name).unwrap().bake();
            assert!(
                t.iter().flatten().all(|v| (0.0..=1.0).contains(v)),
                "{name}"
            );
            assert!(t[255][3] > 0.0, "{name} has some opacity");
        }
    }

    #[test]
    fn one_point_at_any_position_is_the_value_everywhere() {
        // One point at NaN fell through to the two-point case (len − 2) and panicked.
        for x in [f32::NAN, 0.3, -1.0, f32::INFINITY] {
            let tf = TransferFunction {
                name: "one".into(),
                colors: vec![c(x, 0.1, 0.2, 0.3)],
                opacity: vec![OpacityPoint::new(x, 0.4)],
            };
            for e in tf.bake() {
                assert_eq!(e, [0.1, 0.2, 0.3, 0.4], "x {x}");
            }
        }
    }

    #[test]
    fn grey_is_the_identity_ramp() {
        let t = preset("grey").unwrap().bake();
        for (i, e) in t.iter().enumerate() {
            let x = i as f32 / 255.0;
            assert!((e[0] - x).abs() < 1e-6 && (e[3] - x).abs() < 1e-6);
        }
    }

    #[test]
    fn paraview_round_trip_in_data_units() {
        let tf = TransferFunction::from_data_points(
            "bench",
            (0.0, 255.0),
            &[
                (0.0, [0.5, 0.5, 0.5]),
                (128.0, [0.6, 0.6, 0.6]),
                (255.0, [1.0, 0.45, 0.1]),
            ],
            &[(0.0, 0.0), (128.0, 0.0), (255.0, 0.1)],
        );
        let text = tf.to_paraview_json((0.0, 255.0));
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v[0]["RGBPoints"][4].as_f64().unwrap().round(), 128.0);
        let back = TransferFunction::parse_paraview(&text, None).unwrap();
        assert_eq!(back.name, "bench");
        let (a, b) = (tf.bake(), back.bake());
        for i in 0..256 {
            for k in 0..4 {
                assert!((a[i][k] - b[i][k]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn paraview_positions_rescale_onto_the_window() {
        let text = r#"[{"Name":"x","RGBPoints":[-1000,0,0,0, 1000,1,1,1],"Points":[-1000,0,0.5,0, 0,0,0.5,0, 1000,1,0.5,0]}]"#;
        let tf = TransferFunction::parse_paraview(text, None).unwrap();
        assert_eq!(tf.colors[1].x, 1.0);
        assert_eq!(tf.opacity[1].x, 0.5);
        assert!((tf.opacity_at(0.75) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn paraview_errors_are_clear() {
        assert!(TransferFunction::parse_paraview("{", None)
            .unwrap_err()
            .contains("JSON"));
        assert!(
            TransferFunction::parse_paraview(r#"[{"RGBPoints":[0,1,1]}]"#, None)
                .unwrap_err()
                .contains("quadruples")
        );
        assert!(TransferFunction::parse_paraview(
            r#"[{"Name":"a","RGBPoints":[0,1,1,1]}]"#,
            Some("b")
        )
        .unwrap_err()
        .contains("'b'"));
    }

    #[test]
    fn sharpness_and_midpoint_follow_paraview() {
        // Sharpness 1 is a step at the midpoint.
        assert_eq!(shaped(0.2, 0.0, 1.0, 0.3, 1.0), 0.0);
        assert_eq!(shaped(0.4, 0.0, 1.0, 0.3, 1.0), 1.0);
        // Sharpness 0, midpoint 0.5 is linear.
        assert!((shaped(0.25, 0.0, 1.0, 0.5, 0.0) - 0.25).abs() < 1e-6);
        // The midpoint is where the value is half-way, whatever the sharpness.
        assert!((shaped(0.7, 0.0, 1.0, 0.7, 0.5) - 0.5).abs() < 1e-5);
    }
}
