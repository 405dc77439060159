//! `voxray info`.

use crate::args::VolumeArgs;
use serde_json::json;
use voxray_core::Result;

const BINS: usize = 16;

pub fn run(args: &VolumeArgs, as_json: bool, time: Option<u32>) -> Result<()> {
    args.check_one_volume("info")?;
    let mut reads = Vec::new();
    let mut v = None;
    for _ in 0..time.unwrap_or(1).clamp(1, 1000) {
        // The previous read's memory goes back first, as a reading loop in
        // any program would: the allocator can hand it out again.
        drop(v.take());
        let t = std::time::Instant::now();
        v = Some(args.load()?);
        reads.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let v = v.expect("read at least once");
    reads.sort_by(|a, b| a.total_cmp(b));
    let read_ms = reads[reads.len() / 2];
    let hist = v.histogram(BINS);
    let phys = v.physical_size();
    let (lo, hi) = v.value_range();
    if as_json {
        let obj = json!({
            "name": v.name,
            "dims": v.dims,
            "spacing": v.spacing,
            "type": v.scalar_type().nrrd_name(),
            "value_range": [lo, hi],
            "physical_size": phys,
            "voxels": v.voxel_count(),
            "histogram": { "bins": BINS, "min": lo, "max": hi, "counts": hist },
            "threshold": v.threshold(),
            "orientation": v.orientation.map(|o| json!({
                "space": "LPS",
                "origin": o.origin,
                "directions": o.directions,
            })),
            "notes": v.notes.iter().map(|(k, t)| json!({"key": k, "text": t})).collect::<Vec<_>>(),
            "read_ms": read_ms,
            "read_min_ms": reads[0],
            "reads": reads.len(),
        });
        outln!("{obj}");
        return Ok(());
    }
    let [x, y, z] = v.dims;
    let [sx, sy, sz] = v.spacing;
    outln!("{}", v.name);
    outln!(
        "  dimensions   {x} × {y} × {z}  ({} voxels)",
        v.voxel_count()
    );
    outln!("  type         {}", v.scalar_type());
    outln!("  spacing      {sx} × {sy} × {sz}");
    outln!(
        "  physical     {:.4} × {:.4} × {:.4}",
        phys[0],
        phys[1],
        phys[2]
    );
    outln!("  value range  {lo} .. {hi}");
    if time.is_some() {
        outln!("  read in      {read_ms:.2} ms (median of {})", reads.len());
    }
    outln!(
        "  threshold    {}  (Otsu: background below, object above)",
        v.threshold()
    );
    match &v.orientation {
        Some(o) => {
            let [ox, oy, oz] = o.origin;
            outln!("  origin       {ox} {oy} {oz}  (LPS, patient space)");
            for (axis, d) in ["i", "j", "k"].iter().zip(o.directions) {
                outln!(
                    "  direction {axis}  {:>9.6} {:>9.6} {:>9.6}  ({})",
                    d[0],
                    d[1],
                    d[2],
                    voxray_core::volume::lps_name(d)
                );
            }
        }
        None => outln!("  orientation  none in the file (rendered in the box frame)"),
    }
    for (key, text) in &v.notes {
        outln!("  {key:<12} {text}");
    }
    outln!("  histogram    ({BINS} bins, bar length on a log scale)");
    let max = hist.iter().copied().max().unwrap_or(1).max(1) as f64;
    let width = (hi - lo) / BINS as f64;
    for (i, &n) in hist.iter().enumerate() {
        let len = if n == 0 {
            0
        } else {
            (1.0 + (n as f64).ln() / max.ln().max(1e-9) * 39.0).round() as usize
        };
        let from = lo + i as f64 * width;
        outln!(
            "    {:>12.4} .. {:<12.4} {:<40} {n}",
            from,
            from + width,
            "#".repeat(len.min(40))
        );
    }
    Ok(())
}
