#!/usr/bin/env python3
"""Sort-last frames on Dask at scale (README's "Rendering on a cluster"): the
benchmark's Marschner-Lobb field at SIZE³ as OME-Zarr (`voxray synth`), rendered
by voxray.dask on a LocalCluster of 1, 2 and 4 worker processes, each frame's
time and the bytes moved between workers (distributed's own counters), beside
the single-machine render of the same frame and a model of both.

    scripts/dask_scale.py --size 1024 --out docs/dask-scale   # writes .json and .png

Needs the voxray package with dask, distributed and matplotlib (scripts/test.sh's
venv has them) and the voxray binary (VOXRAY_BIN, default target/release/voxray).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--image", type=int, default=512)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--mode", default="composite")
    ap.add_argument("--out", default="docs/dask-scale")
    ap.add_argument("--data", default=None, help="where the OME-Zarr lives (default a temporary folder)")
    ap.add_argument("--replot", action="store_true", help="redraw OUT.png (and the model) from OUT.json")
    a = ap.parse_args()
    path = pathlib.Path(a.out)
    if a.replot:
        out = json.loads(path.with_suffix(".json").read_text())
        model(out)
        path.with_suffix(".json").write_text(json.dumps(out, indent=1) + "\n")
        plot(out, path)
        return

    import distributed
    import voxray
    import voxray.dask as vdask

    root = pathlib.Path(__file__).resolve().parents[1]
    binary = os.environ.get("VOXRAY_BIN") or str(root / "target" / "release" / "voxray")
    data = pathlib.Path(a.data or f"/tmp/voxray-dask-scale-{a.size}.ome.zarr")
    if not data.exists():
        print(f"writing {data} (voxray synth --size {a.size})", flush=True)
        subprocess.run([binary, "synth", "--size", str(a.size), str(data)], check=True)
    opts = dict(mode=a.mode, size=(a.image, a.image), step=0.5, azimuth=30, elevation=20)
    if a.mode == "composite":
        opts["tf"] = "viridis"
    partial_bytes = a.image * a.image * 16

    # The single machine: the whole volume in this process, the CPU renderer.
    whole = voxray.open(data)
    r = voxray.Renderer(whole, backend="cpu")
    r.render(**opts)
    single = []
    for _ in range(a.frames):
        t = time.perf_counter()
        want = r.render(**opts)
        single.append(time.perf_counter() - t)
    del r
    print(f"single machine: {min(single) * 1e3:.0f} ms a frame", flush=True)

    rows = []
    for w in [int(x) for x in a.workers.split(",")]:
        with distributed.LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=50) as cluster, \
                distributed.Client(cluster) as c:
            vol = vdask.DaskVolume(data, c, persist=True)
            got = vol.render(**opts)  # loads the chunks, warms the workers
            diff = int(np.abs(got.astype(np.int16) - want.astype(np.int16)).max())
            times, moved = [], []
            for _ in range(a.frames):
                before = sum(c.run(lambda dask_worker: dask_worker.transfer_outgoing_bytes_total).values())
                t = time.perf_counter()
                vol.render(**opts)
                times.append(time.perf_counter() - t)
                after = sum(c.run(lambda dask_worker: dask_worker.transfer_outgoing_bytes_total).values())
                moved.append(after - before)
            held = c.run(lambda dask_worker: sum(
                v.nbytes for v in dask_worker.data.values() if hasattr(v, "nbytes")))
            parts = int(np.prod([len(b) - 1 for b in vol.borders]))
            rows.append(dict(workers=w, ms=min(times) * 1e3, ms_all=[t * 1e3 for t in times],
                             moved_bytes=int(np.median(moved)), parts=parts,
                             worker_bytes_max=int(max(held.values())), max_diff=diff))
            print(f"{w} workers: {min(times) * 1e3:.0f} ms a frame, {np.median(moved) / 2**20:.1f} MiB moved "
                  f"between workers ({parts} parts), {max(held.values()) / 2**20:.0f} MiB held by the busiest "
                  f"worker, max difference {diff}", flush=True)

    cores = os.cpu_count() or 1
    t1 = min(single)
    out = dict(size=a.size, image=a.image, step=0.5, mode=a.mode, frames=a.frames, cores=cores,
               machine=platform.processor() or platform.machine(), single_ms=t1 * 1e3,
               partial_bytes=partial_bytes, rows=rows)
    model(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".json").write_text(json.dumps(out, indent=1) + "\n")
    plot(out, path)


def model(out) -> None:
    """The model, fitted on one worker and checked on the others. Time: the
    single render's work plus a fixed cost per part (its blocks' table over the
    whole grid, a whole-frame partial, its merge), spread over min(workers,
    cores) cores: T(w) = (T_single + P·c) / min(w, cores), c from T(1). Bytes:
    each of the P − 1 merges takes one partial (W·H·16 bytes) from another
    worker unless both inputs sit on one; parts placed at random over w workers
    put them on different ones with chance 1 − 1/w: (P − 1)(1 − 1/w) partials,
    between (w − 1) and (P − 1). Both grow with W·H (the partial) and P."""
    rows, cores, t1, pb = out["rows"], out["cores"], out["single_ms"], out["partial_bytes"]
    one = next((r for r in rows if r["workers"] == 1), rows[0])
    c = max(one["ms"] - t1, 0.0) / one["parts"]
    out["model_part_ms"] = c
    for row in rows:
        w, p = row["workers"], row["parts"]
        row["model_ms"] = (t1 + p * c) / min(w, cores)
        row["model_moved"] = (p - 1) * (1 - 1 / w) * pb
        row["model_moved_max"] = (p - 1) * pb
        row["model_moved_min"] = (w - 1) * pb


def plot(out, path: pathlib.Path) -> None:
    rows, cores, t1, partial_bytes = out["rows"], out["cores"], out["single_ms"] / 1e3, out["partial_bytes"]
    size, image, mode = out["size"], out["image"], out["mode"]
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    ws = [row["workers"] for row in rows]
    ax1.plot(ws, [row["ms"] for row in rows], "o-", label="voxray.dask (measured)")
    ax1.plot(ws, [row["model_ms"] for row in rows], "--",
             label=f"model: (single + P·{out['model_part_ms']:.0f} ms) / min(w, {cores} cores)")
    ax1.axhline(t1 * 1e3, color="grey", lw=0.8, label="single machine")
    ax1.set_xlabel("worker processes")
    ax1.set_ylabel("ms per frame")
    ax1.set_xticks(ws)
    ax1.legend(fontsize=7)
    ax1.set_title(f"{size}³ uint8, {image}², {mode}, step 0.5, {cores} cores", fontsize=9)
    ax2.plot(ws, [row["moved_bytes"] / 2**20 for row in rows], "o-", label="moved between workers")
    ax2.plot(ws, [row["model_moved"] / 2**20 for row in rows], "--", label="model: (P − 1)(1 − 1/w) partials")
    ax2.plot(ws, [row["model_moved_max"] / 2**20 for row in rows], "-.", label="bound: (P − 1) partials")
    ax2.plot(ws, [row["model_moved_min"] / 2**20 for row in rows], ":", label="(workers − 1) partials")
    ax2.set_xlabel("worker processes")
    ax2.set_ylabel("MiB per frame")
    ax2.set_xticks(ws)
    ax2.legend(fontsize=7)
    ax2.set_title(f"one partial = {partial_bytes / 2**20:.0f} MiB; the volume = {size**3 / 2**20:.0f} MiB", fontsize=9)
    fig.tight_layout()
    fig.savefig(path.with_suffix(".png"), dpi=110)
    print(f"wrote {path.with_suffix('.json')} and {path.with_suffix('.png')}")


if __name__ == "__main__":
    main()
