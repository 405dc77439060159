//! The rules of `voxray render`'s options, for every front end that takes
//! them by name (the command line, the Python package): values written as
//! text (ranges, colours, sizes, lists), which options act in which mode,
//! and the raw reader's flags. Errors name the option as the command line
//! spells it (`--window`), so every front end gives the same message.

use std::collections::BTreeSet;
use std::path::Path;

use voxray_core::formats::{RawSpec, ReadOptions};
use voxray_core::{Error, Mode, Result, ScalarType};

use crate::Backend;

/// The options a user gave (not left at their defaults), by id: the flag's
/// name with underscores (`shade`, `clip_range`, `iso_color`, ...).
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Given(BTreeSet<String>);

impl Given {
    pub fn new<S: Into<String>>(ids: impl IntoIterator<Item = S>) -> Given {
        Given(ids.into_iter().map(Into::into).collect())
    }
    pub fn insert(&mut self, id: impl Into<String>) {
        self.0.insert(id.into());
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
/// does nothing in is refused (an option that is accepted must act).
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
    if !(a.is_finite() && b.is_finite()) || a > b {
        return Err(Error::invalid(format!(
            "{what} must be MIN:MAX with MIN ≤ MAX, got '{s}'"
        )));
    }
    Ok((a, b))
}

/// `R,G,B` with each component in [0, 1] (`--background`, `--iso-color`).
pub fn parse_color(s: &str, what: &str) -> Result<[f32; 3]> {
    let v = parse_list::<f32>(s, 3, what)?;
    if v.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(Error::invalid(format!(
            "{what} components must be in [0, 1], got '{s}'"
        )));
    }
    Ok([v[0], v[1], v[2]])
}

/// `WxH`, 1×1 to 16384×16384 (`--size`).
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
    pub big_endian: bool,
    pub offset: u64,
    pub series: Option<String>,
    pub level: Option<usize>,
    pub channel: Option<usize>,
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
