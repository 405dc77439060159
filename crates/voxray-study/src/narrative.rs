//! The report's narrative: sentences built from the measured figures.

use crate::metrics::capped;
use crate::study::{fmt_step, Backend, Measurement, Setting, Study, Sweep};
use voxray_core::Interpolation;

/// A quality threshold readers know: above about 40 dB PSNR differences are
/// hard to see.
const GOOD_PSNR_DB: f64 = 40.0;

fn ms(t: f64) -> String {
    if t >= 100.0 {
        format!("{t:.0} ms")
    } else if t >= 10.0 {
        format!("{t:.1} ms")
    } else {
        format!("{t:.2} ms")
    }
}

fn db(p: f64) -> String {
    if p.is_infinite() {
        "∞ dB".into()
    } else {
        format!("{p:.1} dB")
    }
}

fn ratio(a: f64, b: f64) -> String {
    let r = a / b;
    if r >= 10.0 {
        format!("{r:.0}×")
    } else {
        format!("{r:.1}×")
    }
}

/// The step series of one backend and interpolation, corrected.
fn step_series<'a>(
    study: &'a Study,
    backend: Backend,
    interpolation: Interpolation,
) -> Vec<&'a Measurement> {
    let mut v: Vec<&Measurement> = study
        .measurements
        .iter()
        .filter(|m| {
            let s = m.setting;
            s.backend == backend
                && s.interpolation == interpolation
                && s.size == study.native
                && s.opacity_correction
                && s.preintegrated == study.measurements[study.base].setting.preintegrated
        })
        .collect();
    v.sort_by(|a, b| a.setting.step.total_cmp(&b.setting.step));
    v
}

fn find<'a>(study: &'a Study, s: Setting) -> Option<&'a Measurement> {
    study.measurements.iter().find(|m| m.setting == s)
}

/// RMS error (of 255) from PSNR.
fn rmse(psnr_db: f64) -> f64 {
    if psnr_db.is_infinite() {
        0.0
    } else {
        255.0 * 10f64.powf(-psnr_db / 20.0)
    }
}

/// The knee of the error–time curve of a step series (Kneedle: with time and
/// RMS error each scaled to [0, 1], the point farthest from the chord
/// through the two ends). Past it, a finer step buys little error for much
/// time; before it, a coarser step saves little time for much error.
/// Needs three points.
pub fn knee(series: &[&Measurement]) -> Option<usize> {
    if series.len() < 3 {
        return None;
    }
    let xs: Vec<f64> = series.iter().map(|m| m.median_ms).collect();
    let ys: Vec<f64> = series.iter().map(|m| rmse(m.psnr_db)).collect();
    let span = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            })
    };
    let ((xlo, xhi), (ylo, yhi)) = (span(&xs), span(&ys));
    if xhi <= xlo || yhi <= ylo {
        return None;
    }
    let p: Vec<(f64, f64)> = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| ((x - xlo) / (xhi - xlo), (y - ylo) / (yhi - ylo)))
        .collect();
    let (a, b) = (p[0], p[p.len() - 1]);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt().max(1e-12);
    (1..p.len() - 1)
        .map(|i| (i, ((p[i].0 - a.0) * dy - (p[i].1 - a.1) * dx).abs() / len))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Paragraphs of plain text.
pub fn narrative(study: &Study) -> Vec<String> {
    let mut out = Vec::new();
    let base = &study.measurements[study.base];
    let linear = step_series(study, Backend::Cpu, Interpolation::Linear);
    let nearest = step_series(study, Backend::Cpu, Interpolation::Nearest);

    // The knee.
    if let Some(k) = knee(&linear) {
        let m = linear[k];
        let mut p = format!(
            "Step size: with linear sampling on the CPU the curve of error against time bends at step {} (the knee): {} PSNR, SSIM {:.3}, {} per frame.",
            fmt_step(m.setting.step),
            db(m.psnr_db),
            m.ssim,
            ms(m.median_ms)
        );
        if let Some(f) = linear.get(k.wrapping_sub(1)).filter(|_| k > 0) {
            p += &format!(
                " Going finer to step {} costs {} the time for {:+.1} dB;",
                fmt_step(f.setting.step),
                ratio(f.median_ms, m.median_ms),
                capped(f.psnr_db) - capped(m.psnr_db)
            );
        }
        if let Some(c) = linear.get(k + 1) {
            p += &format!(
                " going coarser to step {} saves {} of the time and loses {:.1} dB.",
                fmt_step(c.setting.step),
                format!("{:.0}%", 100.0 * (1.0 - c.median_ms / m.median_ms)),
                capped(m.psnr_db) - capped(c.psnr_db)
            );
        }
        out.push(p);
    }
    if !linear.is_empty() {
        let good: Vec<&&Measurement> = linear
            .iter()
            .filter(|m| m.psnr_db >= GOOD_PSNR_DB)
            .collect();
        out.push(match good.last() {
            Some(g) => format!(
                "PSNR stays at or above {GOOD_PSNR_DB:.0} dB (differences hard to see) up to step {} ({} per frame, {} faster than step {}).",
                fmt_step(g.setting.step),
                ms(g.median_ms),
                ratio(linear[0].median_ms, g.median_ms),
                fmt_step(linear[0].setting.step)
            ),
            None => format!(
                "No step in the grid reaches {GOOD_PSNR_DB:.0} dB PSNR; the finest, step {}, scores {}.",
                fmt_step(linear[0].setting.step),
                db(linear[0].psnr_db)
            ),
        });
    }

    // Nearest against linear.
    let pairs: Vec<(&Measurement, &Measurement)> = linear
        .iter()
        .filter_map(|l| {
            nearest
                .iter()
                .find(|n| n.setting.step == l.setting.step)
                .map(|n| (*l, *n))
        })
        .collect();
    if let Some(&(l, n)) = pairs
        .iter()
        .find(|(l, _)| l.setting.step == base.setting.step)
        .or(pairs.first())
    {
        let speed: Vec<f64> = pairs
            .iter()
            .map(|(l, n)| l.median_ms / n.median_ms)
            .collect();
        let (lo, hi) = speed
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let faster = l.median_ms / n.median_ms;
        out.push(format!(
            "Nearest against linear: at step {} nearest sampling takes {} against {} ({}), and costs {:.1} dB PSNR ({} against {}) and {:.3} SSIM ({:.3} against {:.3}); over all steps linear takes {:.2}× to {:.2}× the time of nearest.",
            fmt_step(l.setting.step),
            ms(n.median_ms),
            ms(l.median_ms),
            if faster >= 1.0 {
                format!("{} faster", ratio(l.median_ms, n.median_ms))
            } else {
                format!("{} slower", ratio(n.median_ms, l.median_ms))
            },
            capped(l.psnr_db) - capped(n.psnr_db),
            db(n.psnr_db),
            db(l.psnr_db),
            l.ssim - n.ssim,
            n.ssim,
            l.ssim,
            lo,
            hi
        ));
    }

    // Low resolution enlarged against native.
    if let Some(sizes) = study.series.iter().find(|s| {
        s.sweep == Sweep::Size && study.measurements[s.members[0]].setting.backend == Backend::Cpu
    }) {
        let native = find(
            study,
            Setting {
                size: study.native,
                ..base.setting
            },
        )
        .unwrap_or(base);
        let mut parts = Vec::new();
        for &i in &sizes.members {
            let m = &study.measurements[i];
            if m.setting.size >= study.native {
                continue;
            }
            // The native-size rendering that takes about as long.
            let same_time = linear
                .iter()
                .min_by(|a, b| {
                    (a.median_ms / m.median_ms)
                        .ln()
                        .abs()
                        .total_cmp(&(b.median_ms / m.median_ms).ln().abs())
                })
                .copied();
            let mut p = format!(
                "rendering at {s}² and enlarging bilinearly to {n}² takes {} ({} faster than native) and scores {} / SSIM {:.3} against the reference ({} / {:.3} native)",
                ms(m.median_ms),
                ratio(native.median_ms, m.median_ms),
                db(m.psnr_db),
                m.ssim,
                db(native.psnr_db),
                native.ssim,
                s = m.setting.size,
                n = study.native
            );
            let close = |t: &&Measurement| (t.median_ms / m.median_ms).ln().abs() < 1.5f64.ln();
            if let Some(t) = same_time.filter(close) {
                let better = capped(t.psnr_db) > capped(m.psnr_db);
                p += &format!(
                    "; native size at step {} takes about as long ({}) and scores {}, so {} is the better way to save that time",
                    fmt_step(t.setting.step),
                    ms(t.median_ms),
                    db(t.psnr_db),
                    if better { "a coarser step" } else { "a smaller image" }
                );
            } else if let Some(t) = same_time.filter(|t| t.median_ms > m.median_ms) {
                p += &format!(
                    "; it is faster than any native-size step in the grid (the fastest, step {}, takes {} and scores {})",
                    fmt_step(t.setting.step),
                    ms(t.median_ms),
                    db(t.psnr_db)
                );
            }
            parts.push(p);
        }
        if !parts.is_empty() {
            out.push(format!(
                "Low resolution enlarged against native (step {}): {}.",
                fmt_step(base.setting.step),
                parts.join("; ")
            ));
        }
        if let Some(big) = sizes
            .members
            .iter()
            .map(|&i| &study.measurements[i])
            .find(|m| m.setting.size > study.native)
        {
            out.push(format!(
                "Rendering at {s}² and averaging down to {n}² (2×2 supersampling) costs {} the time of native and changes PSNR by {:+.1} dB (the reference is not supersampled, so this measures how much the antialiasing changes the picture, not an error).",
                ratio(big.median_ms, native.median_ms),
                capped(big.psnr_db) - capped(native.psnr_db),
                s = big.setting.size,
                n = study.native
            ));
        }
    }

    // Opacity correction.
    let mut unc: Vec<&Measurement> = study
        .measurements
        .iter()
        .filter(|m| !m.setting.opacity_correction)
        .collect();
    unc.sort_by(|a, b| a.setting.step.total_cmp(&b.setting.step));
    if !unc.is_empty() {
        let describe = |u: &Measurement| -> Option<String> {
            let c = find(
                study,
                Setting {
                    opacity_correction: true,
                    ..u.setting
                },
            )?;
            let pct = 100.0 * u.alpha_bias / study.reference.mean_alpha.max(1e-9);
            Some(format!(
                "at step {} the uncorrected image is {:.1}% {} opaque than the reference (mean α {:.3} against {:.3}; corrected {:.3}) and scores {} against {} corrected",
                fmt_step(u.setting.step),
                pct.abs(),
                if pct >= 0.0 { "more" } else { "less" },
                u.mean_alpha,
                study.reference.mean_alpha,
                c.mean_alpha,
                db(u.psnr_db),
                db(c.psnr_db)
            ))
        };
        let mut parts: Vec<String> = Vec::new();
        if let Some(p) = describe(unc[0]) {
            parts.push(p);
        }
        if unc.len() > 1 {
            if let Some(p) = describe(unc[unc.len() - 1]) {
                parts.push(p);
            }
        }
        if !parts.is_empty() {
            out.push(format!(
                "Opacity correction: the transfer function's opacity is per unit step, so without correction steps below 1 pile up too much opacity and steps above 1 too little; {}.",
                parts.join("; ")
            ));
        }
    }

    // Cubic against linear, step by step.
    let cubic = step_series(study, Backend::Cpu, Interpolation::Cubic);
    if !cubic.is_empty() {
        let parts: Vec<String> = cubic
            .iter()
            .filter_map(|c| {
                let l = linear.iter().find(|l| l.setting.step == c.setting.step)?;
                Some(format!(
                    "step {}: {} / SSIM {:.3} cubic against {} / {:.3} linear ({} the time)",
                    fmt_step(c.setting.step),
                    db(c.psnr_db),
                    c.ssim,
                    db(l.psnr_db),
                    l.ssim,
                    ratio(c.median_ms, l.median_ms)
                ))
            })
            .collect();
        if !parts.is_empty() {
            let against = match &study.reference.volume {
                Some((name, d)) => format!(
                    "against a reference rendered from {name} ({}×{}×{}), the field sampled finer",
                    d[0], d[1], d[2]
                ),
                None => "the reference is linear and the B-spline smooths, so part of its difference is the filter's, not an error; `--reference` renders it from a finer sampling of the field instead".to_string(),
            };
            out.push(format!(
                "Cubic B-spline against linear ({against}): {}.",
                parts.join("; ")
            ));
        }
    }

    // Pre-integration against sampling, step by step.
    let pairs: Vec<(&Measurement, &Measurement)> = study
        .measurements
        .iter()
        .filter(|m| {
            m.setting.preintegrated
                && m.setting.opacity_correction
                && m.setting.size == study.native
                && m.setting.backend == Backend::Cpu
        })
        .filter_map(|p| {
            let s = find(
                study,
                Setting {
                    preintegrated: false,
                    ..p.setting
                },
            )?;
            Some((p, s))
        })
        .collect();
    if !pairs.is_empty() {
        let mut pairs = pairs;
        pairs.sort_by(|a, b| a.0.setting.step.total_cmp(&b.0.setting.step));
        let parts: Vec<String> = pairs
            .iter()
            .map(|(p, s)| {
                format!(
                    "step {}: {} pre-integrated against {} sampled ({} the time)",
                    fmt_step(p.setting.step),
                    db(p.psnr_db),
                    db(s.psnr_db),
                    ratio(p.median_ms, s.median_ms)
                )
            })
            .collect();
        out.push(format!(
            "Pre-integration (a table of each segment's integral between two samples, so features thinner than a step still count): {}.",
            parts.join("; ")
        ));
    }

    // GPU against CPU.
    if let (Some(gpu), Some(name)) = (
        find(
            study,
            Setting {
                backend: Backend::Gpu,
                ..base.setting
            },
        ),
        study.gpu.as_ref(),
    ) {
        out.push(format!(
            "GPU against CPU at the base setting ({}): {} on {} against {} on {} CPU threads ({}); the GPU image scores {} against the reference ({} on the CPU).",
            base.label,
            ms(gpu.median_ms),
            name,
            ms(base.median_ms),
            study.threads,
            if gpu.median_ms < base.median_ms {
                format!("{} faster", ratio(base.median_ms, gpu.median_ms))
            } else {
                format!("{} slower", ratio(gpu.median_ms, base.median_ms))
            },
            db(gpu.psnr_db),
            db(base.psnr_db)
        ));
    }

    // The Pareto front.
    let front = crate::plots::pareto_front(&study.measurements);
    if !front.is_empty() {
        let names: Vec<String> = front
            .iter()
            .map(|&i| {
                let m = &study.measurements[i];
                format!("{} ({}, {})", m.label, ms(m.median_ms), db(m.psnr_db))
            })
            .collect();
        out.push(format!(
            "The Pareto front (no other setting is both faster and better) runs, fastest first: {}.",
            names.join("; ")
        ));
    }
    out
}
