//! Writing a study out: report.html, results.csv, results.json and the plots.

use crate::metrics::capped;
use crate::study::{fmt_step, Measurement, Study, Sweep};
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;
use voxray_core::{Error, Result};

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Rounds to `d` decimals so the files do not carry float noise.
fn round(x: f64, d: i32) -> f64 {
    let f = 10f64.powi(d);
    (x * f).round() / f
}

/// The figures as CSV (`results.csv`): one row per measurement, with whether
/// it is on the speed–quality Pareto front and its image files.
pub fn csv(study: &Study) -> String {
    let front = crate::plots::pareto_front(&study.measurements);
    let mut s = String::from(
        "id,backend,interp,step,size,opacity_correction,preintegrated,median_ms,min_ms,max_ms,frames,samples_per_frame,samples_per_s,psnr_db,ssim,mean_alpha,alpha_bias,psnr_vs_native_db,pareto,image,diff\n",
    );
    for (i, m) in study.measurements.iter().enumerate() {
        let st = m.setting;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{:.3},{:.3},{:.3},{},{},{:.0},{},{:.5},{:.5},{:.5},{},{},{},{}",
            m.id,
            st.backend.name(),
            st.interp(),
            fmt_step(st.step),
            st.size,
            if st.opacity_correction { "on" } else { "off" },
            if st.preintegrated { "on" } else { "off" },
            m.median_ms,
            m.min_ms,
            m.max_ms,
            m.frames,
            m.samples_per_frame,
            m.samples_per_s,
            if m.psnr_db.is_infinite() {
                "inf".to_string()
            } else {
                format!("{:.3}", m.psnr_db)
            },
            m.ssim,
            m.mean_alpha,
            m.alpha_bias,
            m.psnr_vs_native_db
                .map(|p| format!("{:.3}", capped(p)))
                .unwrap_or_default(),
            front.contains(&i),
            m.files.image,
            m.files.diff
        );
    }
    s
}

/// The study as JSON (`results.json`): the figures, the setup, the series and
/// the narrative's sentences.
pub fn json(study: &Study, narrative: &[String]) -> String {
    let front = crate::plots::pareto_front(&study.measurements);
    let rows: Vec<_> = study
        .measurements
        .iter()
        .enumerate()
        .map(|(i, m)| {
            json!({
                "id": m.id,
                "label": m.label,
                "backend": m.setting.backend.name(),
                "interp": m.setting.interp(),
                "step": m.setting.step,
                "size": m.setting.size,
                "opacity_correction": m.setting.opacity_correction,
                "preintegrated": m.setting.preintegrated,
                "median_ms": round(m.median_ms, 3),
                "min_ms": round(m.min_ms, 3),
                "max_ms": round(m.max_ms, 3),
                "frames": m.frames,
                "samples_per_frame": m.samples_per_frame,
                "samples_per_s": m.samples_per_s.round(),
                // +∞ (identical images) is written as the cap; `identical` says so.
                "psnr_db": round(capped(m.psnr_db), 3),
                "identical": m.psnr_db.is_infinite(),
                "ssim": round(m.ssim, 5),
                "mean_alpha": round(m.mean_alpha, 5),
                "alpha_bias": round(m.alpha_bias, 5),
                "psnr_vs_native_db": m.psnr_vs_native_db.map(|p| round(capped(p), 3)),
                "pareto": front.contains(&i),
                "files": m.files,
            })
        })
        .collect();
    let doc = json!({
        "volume": study.volume,
        "dims": study.dims,
        "spacing": study.spacing,
        "mode": study.mode,
        "transfer_function": study.transfer_function,
        "shade": study.shade,
        "view": {"azimuth": study.view[0], "elevation": study.view[1], "zoom": study.view[2]},
        "native": study.native,
        "quick": study.quick,
        "warmup_frames": study.warmup,
        "cpu": study.cpu,
        "threads": study.threads,
        "gpu": study.gpu,
        "psnr_cap_db": crate::metrics::PSNR_CAP_DB,
        "reference": {
            "step": study.reference.setting.step,
            "interp": "linear",
            "size": study.reference.setting.size,
            "ms": round(study.reference.ms, 3),
            "mean_alpha": round(study.reference.mean_alpha, 5),
            "image": study.reference.image,
            "detail": study.reference.detail,
            "volume": study.reference.volume.as_ref().map(|(name, dims)| json!({"name": name, "dims": dims})),
        },
        "detail": {"rect": study.detail, "zoom": study.detail_zoom},
        "base": study.measurements[study.base].id,
        "series": study.series.iter().map(|s| json!({
            "name": s.name,
            "sweep": s.sweep,
            "members": s.members.iter().map(|&i| &study.measurements[i].id).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "narrative": narrative,
        "measurements": rows,
    });
    let mut s = serde_json::to_string_pretty(&doc).expect("JSON of plain values");
    s.push('\n');
    s
}

const STYLE: &str = r#"
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #222; margin: 2em auto; max-width: 1400px; padding: 0 1.5em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
.setup { color: #555; } .setup td { padding: 0 1.2em 0 0; }
.narrative p { max-width: 62em; }
.plots { display: flex; flex-wrap: wrap; gap: 12px; } .plots img { width: 640px; max-width: 100%; border: 1px solid #eee; }
table.results { border-collapse: collapse; font-size: 13px; font-variant-numeric: tabular-nums; }
table.results th, table.results td { padding: 3px 8px; border-bottom: 1px solid #eee; text-align: right; white-space: nowrap; }
table.results th { background: #f6f6f6; position: sticky; top: 0; }
table.results td.l, table.results th.l { text-align: left; }
tr.pareto td:first-child::before { content: "★ "; color: #d55e00; }
tr.base { background: #eef6ff; }
.grid { display: grid; gap: 6px; align-items: start; margin-bottom: 1.5em; }
.grid figure { margin: 0; } .grid img { width: 100%; image-rendering: pixelated; display: block; background: #000; }
.grid figcaption { font-size: 12px; color: #444; }
.rowhead { font-weight: 600; font-size: 13px; align-self: center; }
.refbox { position: relative; display: inline-block; } .refbox img { display: block; width: 384px; }
.refbox .mark { position: absolute; border: 2px solid #ffb000; box-sizing: border-box; }
.refs { display: flex; gap: 16px; align-items: flex-start; flex-wrap: wrap; } .refs img.detail { width: 384px; image-rendering: pixelated; }
.small { font-size: 12px; color: #666; }
"#;

fn fmt_ms(t: f64) -> String {
    if t >= 100.0 {
        format!("{t:.0}")
    } else if t >= 10.0 {
        format!("{t:.1}")
    } else {
        format!("{t:.2}")
    }
}

fn fmt_db(p: f64) -> String {
    if p.is_infinite() {
        "∞".into()
    } else {
        format!("{p:.2}")
    }
}

fn figure(src: &str, caption: &str) -> String {
    format!(
        "<figure><a href=\"{s}\"><img src=\"{s}\" alt=\"{c}\" loading=\"lazy\"></a><figcaption>{c}</figcaption></figure>",
        s = esc(src),
        c = esc(caption)
    )
}

fn caption(m: &Measurement, sweep: Sweep) -> String {
    let head = match sweep {
        Sweep::Step => format!("step {}", fmt_step(m.setting.step)),
        Sweep::Size => format!("{}²", m.setting.size),
    };
    format!(
        "{head} · {} ms · {} dB · SSIM {:.3}",
        fmt_ms(m.median_ms),
        fmt_db(m.psnr_db),
        m.ssim
    )
}

/// The HTML report. Everything it shows is beside it; it loads nothing from
/// the network.
pub fn html(study: &Study, narrative: &[String], credit: Option<&str>) -> String {
    let mut h = String::new();
    let title = format!("voxray speed versus quality: {}", study.volume);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{}</title><style>{STYLE}</style></head><body>\n",
        esc(&title)
    );
    let _ = writeln!(h, "<h1>{}</h1>", esc(&title));
    let [x, y, z] = study.dims;
    let [sx, sy, sz] = study.spacing;
    let base = &study.measurements[study.base];
    let rows = [
        (
            "volume",
            format!(
                "{} — {x}×{y}×{z} voxels, spacing {sx}×{sy}×{sz}",
                study.volume
            ),
        ),
        (
            "rendering",
            format!(
                "{}{}{}; view azimuth {}°, elevation {}°, zoom {}",
                study.mode,
                study
                    .transfer_function
                    .as_ref()
                    .map(|t| format!(", transfer function {t}"))
                    .unwrap_or_default(),
                if study.shade { ", shaded" } else { "" },
                study.view[0],
                study.view[1],
                study.view[2]
            ),
        ),
        (
            "reference",
            format!(
                "step {}, linear, {n}×{n}, opacity correction on, CPU ({} ms){}",
                fmt_step(study.reference.setting.step),
                fmt_ms(study.reference.ms),
                match &study.reference.volume {
                    Some((name, d)) => format!(", rendered from {name} ({}×{}×{})", d[0], d[1], d[2]),
                    None => String::new(),
                },
                n = study.native
            ),
        ),
        ("base setting", base.label.clone()),
        (
            "timing",
            format!(
                "median of {} frames after {} warm-up frame(s), same view every frame{}",
                base.frames,
                study.warmup,
                if study.quick { "; quick grid" } else { "" }
            ),
        ),
        ("CPU", format!("{}, {} threads", study.cpu, study.threads)),
        (
            "GPU",
            study
                .gpu
                .clone()
                .unwrap_or_else(|| "none (CPU series only)".into()),
        ),
        (
            "data",
            "<a href=\"results.csv\">results.csv</a> · <a href=\"results.json\">results.json</a>"
                .into(),
        ),
    ];
    h += "<table class=\"setup\">";
    for (k, v) in rows {
        // The data row is already HTML.
        let v = if k == "data" { v } else { esc(&v) };
        let _ = write!(h, "<tr><td>{k}</td><td>{v}</td></tr>");
    }
    h += "</table>\n";

    h += "<h2>What the numbers show</h2>\n<div class=\"narrative\">";
    for p in narrative {
        let _ = write!(h, "<p>{}</p>", esc(p));
    }
    h += "</div>\n";

    h += "<h2>Plots</h2>\n<div class=\"plots\">";
    for name in [
        "time-vs-step.svg",
        "psnr-vs-step.svg",
        "ssim-vs-step.svg",
        "error-vs-time.svg",
    ] {
        let _ = write!(
            h,
            "<a href=\"plots/{name}\"><img src=\"plots/{name}\" alt=\"{name}\"></a>"
        );
    }
    h += "</div>\n";

    // Reference and its detail.
    let d = study.detail;
    let n = study.native as f64;
    let _ = write!(
        h,
        "<h2>Reference</h2>\n<div class=\"refs\"><div class=\"refbox\"><img src=\"{}\" alt=\"reference\"><div class=\"mark\" style=\"left:{:.3}%;top:{:.3}%;width:{:.3}%;height:{:.3}%\"></div></div><img class=\"detail\" src=\"{}\" alt=\"reference detail\"></div>\n<p class=\"small\">The framed square ({}×{} pixels at {}, {}) is where the reference has the most fine detail (largest sum of |Laplacian|); it is shown enlarged {}× (nearest neighbour) beside every rendering below.</p>\n",
        esc(&study.reference.image),
        100.0 * d.x as f64 / n,
        100.0 * d.y as f64 / n,
        100.0 * d.w as f64 / n,
        100.0 * d.h as f64 / n,
        esc(&study.reference.detail),
        d.w,
        d.h,
        d.x,
        d.y,
        study.detail_zoom
    );

    // The table.
    let front = crate::plots::pareto_front(&study.measurements);
    h += "<h2>All settings</h2>\n<p class=\"small\">★ on the Pareto front of time and PSNR; the blue row is the base setting. Time: median (min–max) in ms. PSNR and SSIM against the reference; images of another size are resized to the native size first (bilinear up, box average down). Mean α: average opacity (difference from the reference's).</p>\n";
    h += "<table class=\"results\"><tr><th class=\"l\">setting</th><th>backend</th><th>interp</th><th>step</th><th>size</th><th>opacity corr.</th><th>pre-int.</th><th>ms/frame</th><th>min–max</th><th>Msamples/s</th><th>PSNR dB</th><th>SSIM</th><th>mean α (bias)</th><th>PSNR vs native</th><th class=\"l\">images</th></tr>\n";
    for (i, m) in study.measurements.iter().enumerate() {
        let s = m.setting;
        let mut class = Vec::new();
        if front.contains(&i) {
            class.push("pareto");
        }
        if i == study.base {
            class.push("base");
        }
        let _ = writeln!(
            h,
            "<tr class=\"{}\" id=\"{}\"><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}²</td><td>{}</td><td>{}</td><td>{}</td><td>{}–{}</td><td>{:.1}</td><td>{}</td><td>{:.4}</td><td>{:.3} ({:+.3})</td><td>{}</td><td class=\"l\"><a href=\"{}\">image</a> · <a href=\"{}\">diff</a></td></tr>",
            class.join(" "),
            esc(&m.id),
            esc(&m.label),
            s.backend.name(),
            s.interp(),
            fmt_step(s.step),
            s.size,
            if s.opacity_correction { "on" } else { "off" },
            if s.preintegrated { "on" } else { "off" },
            fmt_ms(m.median_ms),
            fmt_ms(m.min_ms),
            fmt_ms(m.max_ms),
            m.samples_per_s / 1e6,
            fmt_db(m.psnr_db),
            m.ssim,
            m.mean_alpha,
            m.alpha_bias,
            m.psnr_vs_native_db.map(fmt_db).unwrap_or_default(),
            esc(&m.files.image),
            esc(&m.files.diff)
        );
    }
    h += "</table>\n";

    // Image grids, one block per series.
    let _ = write!(
        h,
        "<h2>Renderings and differences</h2>\n<p class=\"small\">For each series: the renderings (resized to {n}² where rendered at another size), their differences from the reference (largest channel difference ×{}, black → red → yellow → white), and both enlarged on the region of finest detail.</p>\n",
        crate::study::DIFF_GAIN,
        n = study.native
    );
    for s in &study.series {
        let cols = s.members.len();
        let _ = writeln!(h, "<h3>{}</h3>", esc(&s.name));
        let _ = write!(
            h,
            "<div class=\"grid\" style=\"grid-template-columns: 7em repeat({cols}, minmax(0, 1fr))\">"
        );
        let kinds: [(&str, fn(&Measurement) -> &str); 4] = [
            ("rendering", |m| &m.files.compared),
            ("difference", |m| &m.files.diff),
            ("detail", |m| &m.files.detail),
            ("detail difference", |m| &m.files.detail_diff),
        ];
        for (head, file) in kinds {
            let _ = write!(h, "<div class=\"rowhead\">{head}</div>");
            for &i in &s.members {
                let m = &study.measurements[i];
                h += &figure(file(m), &caption(m, s.sweep));
            }
        }
        h += "</div>\n";
    }
    if let Some(c) = credit {
        let _ = writeln!(h, "<p class=\"small\">Data: {}</p>", esc(c));
    }
    h += "<p class=\"small\">Made by <code>voxray study</code>.</p>\n</body></html>\n";
    h
}

/// Writes report.html, results.csv, results.json and plots/ into `out`
/// (the images are already there); returns the narrative.
pub fn write(study: &Study, out: &Path, credit: Option<&str>) -> Result<Vec<String>> {
    let narrative = crate::narrative::narrative(study);
    let plots = out.join("plots");
    std::fs::create_dir_all(&plots).map_err(|e| Error::io(&plots, e))?;
    for (name, svg) in crate::plots::all(study)? {
        write_file(&plots.join(name), &svg)?;
    }
    write_file(&out.join("results.csv"), &csv(study))?;
    write_file(&out.join("results.json"), &json(study, &narrative))?;
    write_file(&out.join("report.html"), &html(study, &narrative, credit))?;
    Ok(narrative)
}
