#!/usr/bin/env python3
"""The cost curve of scripts/scale_curve.sh as a picture: time to the first frame
and per frame against the voxel count, log–log, voxray's paths beside VTK's.

  python3 scripts/plot_scale.py OUT/scale.json docs/scale-curve.png

Needs matplotlib (scripts/test.sh's venv has it)."""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = json.load(open(sys.argv[1]))
n = [r["n"] for r in rows]
vox = [x ** 3 for x in n]


def series(key, scale=1.0):
    pts = [(v, r[key] * scale) for v, r in zip(vox, rows) if r.get(key) is not None]
    return [p[0] for p in pts], [p[1] for p in pts]


fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
for key, label, style in [
    ("bricked_s", "voxray --bricked, OME-Zarr", "o-"),
    ("mapped_s", "voxray --bricked, raw NRRD in place (pyramid cached)", "s-"),
    ("mapped_first_s", "voxray --bricked, raw NRRD, first run (builds the pyramid)", "s:"),
    ("dense_s", "voxray dense (reads it whole)", "^-"),
]:
    x, y = series(key)
    a.plot(x, y, style, label=label)
vtk = [(v, r["vtk"]["read_s"] + r["vtk"]["first_s"]) for v, r in zip(vox, rows) if r.get("vtk")]
a.plot([p[0] for p in vtk], [p[1] for p in vtk], "x-", color="k", label="VTK FixedPoint: read + first frame")
ref = [vox[0], vox[-1]]
a.plot(ref, [rows[0]["bricked_s"], rows[0]["bricked_s"] * vox[-1] / vox[0]], "--", color="0.7", lw=1,
       label="∝ voxels (from voxray's 256³)")
a.set(xscale="log", yscale="log", xlabel="voxels", ylabel="seconds", title="Time to the first frame (whole command)")
a.legend(fontsize=7)
x, y = series("gpu_frame_ms", 1e-3)
b.plot(x, y, "o-", label="voxray GPU bricked (lavapipe), per frame turning")
vtkf = [(v, r["vtk"]["median_s"]) for v, r in zip(vox, rows) if r.get("vtk")]
b.plot([p[0] for p in vtkf], [p[1] for p in vtkf], "x-", color="k", label="VTK FixedPoint, per frame")
b.set(xscale="log", yscale="log", xlabel="voxels", ylabel="seconds", title="Time per frame after the first")
b.legend(fontsize=7)
for ax in (a, b):
    ax.set_xticks(vox, [f"{x}³" for x in n])
    ax.minorticks_off()
fig.suptitle("Marschner–Lobb field, composite, 512² image, step 0.5, 2-core machine", fontsize=10)
fig.savefig(sys.argv[2], dpi=110)
print(sys.argv[2])
