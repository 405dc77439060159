//! The report's plots, drawn with plotters as SVG (no fonts to bundle; the
//! browser sets the text).

use crate::metrics::capped;
use crate::study::{Measurement, Study, Sweep};
use plotters::prelude::*;

/// Colour of the i-th series (Okabe–Ito, readable by colour-blind readers).
pub fn series_color(i: usize) -> RGBColor {
    const C: [(u8, u8, u8); 8] = [
        (0, 114, 178),
        (213, 94, 0),
        (0, 158, 115),
        (204, 121, 167),
        (230, 159, 0),
        (86, 180, 233),
        (0, 0, 0),
        (240, 228, 66),
    ];
    let (r, g, b) = C[i % C.len()];
    RGBColor(r, g, b)
}

/// What a plot shows on its y axis.
#[derive(Clone, Copy)]
enum Y {
    Time,
    Psnr,
    Ssim,
}

impl Y {
    fn of(self, m: &Measurement) -> f64 {
        match self {
            Y::Time => m.median_ms,
            Y::Psnr => capped(m.psnr_db),
            Y::Ssim => m.ssim,
        }
    }
    fn desc(self) -> &'static str {
        match self {
            Y::Time => "time per frame (ms, median)",
            Y::Psnr => "PSNR against the reference (dB)",
            Y::Ssim => "SSIM against the reference",
        }
    }
}

fn err(e: impl std::fmt::Display) -> voxray_core::Error {
    voxray_core::Error::invalid(format!("cannot draw a plot: {e}"))
}

fn pad_log(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = (lo.max(1e-6), hi.max(1e-6));
    (lo / 1.3, hi * 1.3)
}

fn pad_lin(lo: f64, hi: f64) -> (f64, f64) {
    let d = (hi - lo).max(1e-3);
    (lo - 0.06 * d, hi + 0.06 * d)
}

/// A y quantity against the step, one line per step series.
fn against_step(study: &Study, y: Y, title: &str) -> voxray_core::Result<String> {
    let series: Vec<_> = study
        .series
        .iter()
        .enumerate()
        .filter(|(_, s)| s.sweep == Sweep::Step)
        .collect();
    let all: Vec<&Measurement> = series
        .iter()
        .flat_map(|(_, s)| s.members.iter().map(|&i| &study.measurements[i]))
        .collect();
    let (xlo, xhi) = minmax(all.iter().map(|m| m.setting.step as f64));
    let (ylo, yhi) = minmax(all.iter().map(|m| y.of(m)));
    let mut steps: Vec<f64> = all.iter().map(|m| m.setting.step as f64).collect();
    steps.sort_by(|a, b| a.total_cmp(b));
    steps.dedup();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (xlo, xhi) = pad_log(xlo, xhi);
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64);
        macro_rules! body {
            ($chart:expr) => {{
                let chart = &mut $chart;
                chart
                    .configure_mesh()
                    .x_desc("ray step (voxels)")
                    .y_desc(y.desc())
                    .x_label_formatter(&|x| num(*x))
                    .y_label_formatter(&|v| match y {
                        Y::Time => num(*v),
                        Y::Psnr => format!("{v:.0}"),
                        Y::Ssim => format!("{v:.2}"),
                    })
                    .bold_line_style(GRID)
                    .light_line_style(NO_LINE)
                    .axis_style(AXIS)
                    .draw()
                    .map_err(err)?;
                for (ci, s) in &series {
                    let color = series_color(*ci);
                    let pts: Vec<(f64, f64)> = s
                        .members
                        .iter()
                        .map(|&i| {
                            let m = &study.measurements[i];
                            (m.setting.step as f64, y.of(m))
                        })
                        .collect();
                    chart
                        .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                        .map_err(err)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                    chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                        .map_err(err)?;
                }
                chart
                    .configure_series_labels()
                    .position(match y {
                        Y::Time => SeriesLabelPosition::UpperRight,
                        _ => SeriesLabelPosition::LowerLeft,
                    })
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .draw()
                    .map_err(err)?;
            }};
        }
        match y {
            Y::Time => {
                let (ylo, yhi) = pad_log(ylo, yhi);
                let mut chart = builder
                    .build_cartesian_2d(
                        (xlo..xhi).log_scale().with_key_points(steps.clone()),
                        (ylo..yhi).log_scale().with_key_points(log_ticks(ylo, yhi)),
                    )
                    .map_err(err)?;
                body!(chart);
            }
            _ => {
                let (ylo, yhi) = pad_lin(ylo, yhi);
                let mut chart = builder
                    .build_cartesian_2d(
                        (xlo..xhi).log_scale().with_key_points(steps.clone()),
                        ylo..yhi,
                    )
                    .map_err(err)?;
                body!(chart);
            }
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// Indices of the measurements on the Pareto front of (time, PSNR): none
/// other is both faster and at least as good. Sorted by time.
pub fn pareto_front(ms: &[Measurement]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..ms.len()).collect();
    idx.sort_by(|&a, &b| {
        ms[a]
            .median_ms
            .total_cmp(&ms[b].median_ms)
            .then(capped(ms[b].psnr_db).total_cmp(&capped(ms[a].psnr_db)))
    });
    let mut front = Vec::new();
    let mut best = f64::NEG_INFINITY;
    for i in idx {
        let q = capped(ms[i].psnr_db);
        if q > best {
            best = q;
            front.push(i);
        }
    }
    front
}

/// Error against time: every setting a point in its series' colour, the
/// Pareto front drawn through.
fn pareto(study: &Study) -> voxray_core::Result<String> {
    let ms = &study.measurements;
    let (xlo, xhi) = pad_log(
        minmax(ms.iter().map(|m| m.median_ms)).0,
        minmax(ms.iter().map(|m| m.median_ms)).1,
    );
    let (ylo, yhi) = pad_lin(
        minmax(ms.iter().map(|m| capped(m.psnr_db))).0,
        minmax(ms.iter().map(|m| capped(m.psnr_db))).1,
    );
    let front = pareto_front(ms);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Error against time (Pareto front)", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (xlo..xhi).log_scale().with_key_points(log_ticks(xlo, xhi)),
                ylo..yhi,
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time per frame (ms, median)")
            .y_desc("PSNR against the reference (dB)")
            .x_label_formatter(&|x| num(*x))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .bold_line_style(GRID)
            .light_line_style(NO_LINE)
            .axis_style(AXIS)
            .draw()
            .map_err(err)?;
        let pts: Vec<(f64, f64)> = front
            .iter()
            .map(|&i| (ms[i].median_ms, capped(ms[i].psnr_db)))
            .collect();
        chart
            .draw_series(LineSeries::new(
                pts.clone(),
                RGBColor(120, 120, 120).stroke_width(2),
            ))
            .map_err(err)?
            .label("Pareto front")
            .legend(|(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    RGBColor(120, 120, 120).stroke_width(2),
                )
            });
        chart
            .draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 7, RGBColor(60, 60, 60).stroke_width(2))),
            )
            .map_err(err)?;
        for (ci, s) in study.series.iter().enumerate() {
            let color = series_color(ci);
            let marker = s.sweep;
            let p: Vec<(f64, f64)> = s
                .members
                .iter()
                .map(|&i| (ms[i].median_ms, capped(ms[i].psnr_db)))
                .collect();
            match marker {
                Sweep::Step => chart
                    .draw_series(p.into_iter().map(|q| Circle::new(q, 4, color.filled())))
                    .map_err(err)?
                    .label(s.name.clone())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled())),
                Sweep::Size => chart
                    .draw_series(
                        p.into_iter()
                            .map(|q| TriangleMarker::new(q, 6, color.filled())),
                    )
                    .map_err(err)?
                    .label(s.name.clone())
                    .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, color.filled())),
            };
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

const GRID: RGBColor = RGBColor(225, 225, 225);
const AXIS: RGBColor = RGBColor(90, 90, 90);
const NO_LINE: RGBAColor = RGBAColor(0, 0, 0, 0.0);

/// 1-2-5 ticks covering [lo, hi] (for log axes).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut v = Vec::new();
    let mut e = lo.max(1e-9).log10().floor() as i32;
    while 10f64.powi(e) <= hi * 10.0 && v.len() < 60 {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(e);
            if t >= lo && t <= hi {
                v.push(t);
            }
        }
        e += 1;
    }
    v
}

/// A tick label: the shortest decimal, no float noise.
fn num(x: f64) -> String {
    let s = format!("{:.3}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

fn minmax(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v {
        if x.is_finite() {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if lo > hi {
        (0.0, 1.0)
    } else {
        (lo, hi)
    }
}

/// The plots as (file name, SVG text).
pub fn all(study: &Study) -> voxray_core::Result<Vec<(&'static str, String)>> {
    Ok(vec![
        (
            "time-vs-step.svg",
            against_step(study, Y::Time, "Time against step size")?,
        ),
        (
            "psnr-vs-step.svg",
            against_step(study, Y::Psnr, "PSNR against step size")?,
        ),
        (
            "ssim-vs-step.svg",
            against_step(study, Y::Ssim, "SSIM against step size")?,
        ),
        ("error-vs-time.svg", pareto(study)?),
    ])
}
