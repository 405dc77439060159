#!/usr/bin/env python
"""The scenes of scripts/bench_vs_peers.sh: voxray (CPU, GPU backends) and VTK
(FixedPoint CPU mapper, GPU mapper) timed side by side, alternating, with frame 0
of each saved as PNG and compared (PSNR). Run by bench_vs_peers.sh with the
peers' venv python (VTK, numpy, matplotlib); see that script for the use.

  bench_scenes.py --voxray BIN --peers DIR --out DIR [--rounds N] [--scenes a,b]
                  [--frames N] [--frames-512 N] [--list]
  bench_scenes.py --out DIR --again     (table, PSNRs and plot again from DIR's results.json and png/)

Writes into --out: table.md (the markdown table, also printed), results.json
(every measurement, the PSNRs, the scenes), scaling.png (time per frame against
volume and image size, from the two Marschner-Lobb scenes), png/ (frame 0 of
every renderer, scene and mode) and log.jsonl (one line per run as it ends).
"""
import argparse, json, math, os, platform, statistics, subprocess, sys, time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
SCENES_DIR = os.path.join(HERE, "scenes")

ap = argparse.ArgumentParser()
ap.add_argument("--voxray")
ap.add_argument("--peers", help="the installed peers (setup.sh's folder)")
ap.add_argument("--out", help="the output folder (required but with --list)")
ap.add_argument("--rounds", type=int, default=1)
ap.add_argument("--scenes", default=None, help="comma-separated scene names (default: all)")
ap.add_argument("--frames", type=int, default=20, help="frames timed after frame 0, 256-voxel scenes")
ap.add_argument("--frames-512", type=int, default=4, help="frames timed after frame 0, 512³ at 1024²")
ap.add_argument("--data", default=None, help="folder of the shared volumes (default: $VOXRAY_SHARED_DATA/volumes or ../shared/data/volumes)")
ap.add_argument("--list", action="store_true", help="list the scenes and exit")
ap.add_argument("--again", action="store_true", help="no runs: remake the outputs from --out's results.json")
a = ap.parse_args()
previous = None
if a.again and not a.out:
    sys.exit("--again needs --out")
if a.again:
    with open(os.path.join(a.out, "results.json")) as f:
        previous = json.load(f)
    a.rounds, a.scenes = previous["rounds"], ",".join(previous["scenes"])
    a.frames = next((s["frames"] for s in previous["scenes"].values() if s["image"] <= 512), a.frames)
    a.frames_512 = next((s["frames"] for s in previous["scenes"].values() if s["image"] > 512), a.frames_512)
elif not (a.voxray and a.peers and a.out) and not a.list:
    sys.exit("give --voxray, --peers and --out (or --out and --again)")


def data_dir():
    if a.data:
        return a.data
    env = os.environ.get("VOXRAY_SHARED_DATA")
    for d in ([os.path.join(env, "volumes"), env] if env else []) + [os.path.join(REPO, "..", "shared", "data", "volumes")]:
        if os.path.isdir(d):
            return os.path.abspath(d)
    sys.exit("no shared data folder: set VOXRAY_SHARED_DATA or pass --data")


# Every scene: the SCENE.md camera, step 0.5 voxel, trilinear, black background,
# Phong 0.2/0.7/0.3/20 when shaded, the transfer functions of scripts/scenes/*.json
# (window 0..255) and scripts/peer_vtk_scene.py for VTK. "ml": the Marschner-Lobb
# field of SCENE.md, voxray's built-in benchmark scene (`bench --volume-size N`,
# whose transfer functions a test checks against scenes/ml*.json) and volgen.py's
# field for VTK; "file": a shared volume, read by both sides, voxray with
# `bench FILE --scene-camera --tf scenes/X.json`.
MODES4 = ["composite", "composite-shaded", "mip", "iso"]
ML_TF = {"composite": "ml.json", "composite-shaded": "ml.json", "mip": "ml-mip.json", "iso": "ml.json"}
SCENES = {
    "ml-256": dict(kind="ml", size=256, image=512, modes=MODES4, tf=ML_TF, window="0:255", iso=128,
                   about="SCENE.md: Marschner-Lobb 256³ uint8, 512², its transfer functions"),
    "foot-bone": dict(kind="file", file="foot.nrrd", image=512, window="0:255",
                      modes=["composite", "composite-shaded", "mip"],
                      tf={"composite": "ct-bone.json", "composite-shaded": "ct-bone.json", "mip": "ct-bone-mip.json"},
                      about="foot.nrrd 256³ uint8 CT, 512², sparse bone TF (opacity above 100 only)"),
    "foot-soft": dict(kind="file", file="foot.nrrd", image=512, window="0:255",
                      modes=["composite", "composite-shaded"],
                      tf={"composite": "ct-soft.json", "composite-shaded": "ct-soft.json"},
                      about="foot.nrrd 256³ uint8 CT, 512², dense soft-tissue TF (low opacity from 6 up)"),
    "ml-512": dict(kind="ml", size=512, image=1024, modes=MODES4, tf=ML_TF, window="0:255", iso=128,
                   about="SCENE.md's field and transfer functions at 512³, 1024²"),
}
if a.list:
    for k, s in SCENES.items():
        print(f"{k}: {s['about']}; modes {', '.join(s['modes'])}")
    sys.exit(0)
names = a.scenes.split(",") if a.scenes else list(SCENES)
for n in names:
    if n not in SCENES:
        sys.exit(f"unknown scene '{n}' (scenes: {', '.join(SCENES)})")
if a.rounds < 1 or a.frames < 1 or a.frames_512 < 1:
    sys.exit("--rounds, --frames and --frames-512 must be at least 1")


def frames_of(s):
    return a.frames_512 if s["image"] > 512 else a.frames


PHONG = ["--ambient", "0.2", "--diffuse", "0.7", "--specular", "0.3", "--shininess", "20"]
os.makedirs(os.path.join(a.out, "png"), exist_ok=True)
PY = os.path.join(a.peers or "", "venv", "bin", "python")
env_vtk = dict(os.environ, MESA_SHADER_CACHE_DIR=os.path.join(a.peers or "", "cache", "mesa_shader_cache"))
env_vox = dict(os.environ, WGPU_BACKEND=os.environ.get("WGPU_BACKEND", "vulkan"))


def vtk_cmd(scene, mode, mapper, png):
    s = SCENES[scene]
    vmode = {"composite-shaded": "composite"}.get(mode, mode)
    cmd = ["--mapper", mapper, "--mode", vmode, "--image", str(s["image"]),
           "--frames", str(frames_of(s)), "--threads", "2"]
    if mode == "composite-shaded":
        cmd.append("--shade")
    if png:
        cmd += ["--png", png]
    if mode == "iso":
        cmd += ["--iso", str(s["iso"])]
    if s["kind"] == "ml":
        cmd += ["--field", "ml", "--size", str(s["size"])]
    else:
        cmd += ["--volume", os.path.join(data_dir(), s["file"])]
    cmd += ["--tf", os.path.join(SCENES_DIR, s["tf"][mode]), "--window", s["window"], "--peers", a.peers]
    return [PY, os.path.join(HERE, "peer_vtk_scene.py")] + cmd


def vox_cmd(scene, mode, backend, png_dir):
    s = SCENES[scene]
    cmd = [a.voxray, "bench", "--mode", mode, "--backend", backend, "--frames", str(frames_of(s)),
           "--size", f"{s['image']}x{s['image']}"]
    if png_dir:
        cmd += ["--png-dir", png_dir]
    if s["kind"] == "ml":
        return cmd + ["--volume-size", str(s["size"])]
    cmd += [os.path.join(data_dir(), s["file"]), "--scene-camera", "--tf", os.path.join(SCENES_DIR, s["tf"][mode]),
            "--window", s["window"], "--step", "0.5", "--interp", "linear"]
    if mode == "composite-shaded":
        cmd += PHONG
    return cmd


def last_json(text):
    for line in reversed(text.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            return json.loads(line)
    return None


runs = []
log = None if a.again else open(os.path.join(a.out, "log.jsonl"), "a")


def run(scene, mode, who, rnd):
    png_path = os.path.join(a.out, "png", f"{scene}_{mode}_{who}.png") if rnd == 1 else None
    if who.startswith("vtk"):
        cmd, env = vtk_cmd(scene, mode, who.split("-")[1], png_path), env_vtk
    else:
        tmp = os.path.join(a.out, "png", "tmp") if png_path else None
        cmd, env = vox_cmd(scene, mode, who.split("-")[1], tmp), env_vox
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
        out, err, rc = p.stdout, p.stderr, p.returncode
    except subprocess.TimeoutExpired as e:
        out, err, rc = e.stdout or "", (e.stderr or "") + "\ntimed out", -9
        out = out if isinstance(out, str) else out.decode()
        err = err if isinstance(err, str) else err.decode()
    wall = time.perf_counter() - t0
    d = last_json(out) if rc == 0 else None
    rec = {"scene": scene, "mode": mode, "renderer": who, "round": rnd, "wall_s": round(wall, 2),
           "cmd": [os.path.relpath(c, REPO) if os.path.isabs(c) and c.startswith(REPO) else c for c in cmd]}
    if d is None or "error" in d:
        rec["error"] = (d or {}).get("error") or f"exit {rc}: {err.strip()[-600:]}"
        ms = None
    else:
        if who.startswith("vtk"):
            ms = d["median_s"] * 1e3
            rec["first_ms"] = d["first_s"] * 1e3
        else:
            ms = d["median_ms"]
            rec["first_ms"] = d["first_ms"]
            if png_path:
                src = os.path.join(tmp, f"bench_{mode}_{who.split('-')[1]}.png")
                os.replace(src, png_path)
        rec["median_ms"] = ms
        rec["raw"] = d
    if png_path and os.path.exists(png_path):
        rec["png"] = os.path.relpath(png_path, a.out)
    runs.append(rec)
    log.write(json.dumps(rec) + "\n"); log.flush()
    status = f"{ms:9.1f} ms" if ms is not None else "   failed: " + rec["error"].splitlines()[-1][:120]
    print(f"round {rnd}  {scene:<10} {mode:<17} {who:<11} {status}   ({wall:.0f} s)", file=sys.stderr, flush=True)


t_start = time.perf_counter()
load0 = os.getloadavg()
for rnd in range(1, 0 if a.again else a.rounds + 1):
    for scene in names:
        for mode in SCENES[scene]["modes"]:
            # VTK's FixedPoint mapper has no isosurface mode.
            order = (["vtk-fixed"] if mode != "iso" else []) + ["voxray-cpu", "vtk-gpu", "voxray-gpu"]
            for who in order:
                run(scene, mode, who, rnd)
total_s = time.perf_counter() - t_start
load1 = os.getloadavg()
if previous:
    runs, total_s = previous["runs"], previous["total_s"]
    load0, load1 = previous["loadavg_start"], previous["loadavg_end"]
try:
    os.rmdir(os.path.join(a.out, "png", "tmp"))
except OSError:
    pass

# ------------------------------------------------------------------ images
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402


def load_rgb(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64)


def psnr(p, q):
    """PSNR (dB, peak 255) over every pixel and channel; and over the pixels
    where either image is not black (the object alone)."""
    x, y = load_rgb(p), load_rgb(q)
    if x.shape != y.shape:
        return None, None
    d2 = (x - y) ** 2
    mse = d2.mean()
    obj = (x.max(axis=2) > 0) | (y.max(axis=2) > 0)
    mse_obj = d2[obj].mean() if obj.any() else 0.0
    f = lambda m: round(10 * math.log10(255.0 ** 2 / m), 2) if m > 0 else float("inf")
    return f(mse), f(mse_obj)


PAIRS = [("voxray-cpu", "vtk-fixed"), ("voxray-gpu", "vtk-gpu"), ("voxray-cpu", "voxray-gpu"), ("vtk-fixed", "vtk-gpu")]
psnrs = []
for scene in names:
    for mode in SCENES[scene]["modes"]:
        for p, q in PAIRS:
            fp = os.path.join(a.out, "png", f"{scene}_{mode}_{p}.png")
            fq = os.path.join(a.out, "png", f"{scene}_{mode}_{q}.png")
            if os.path.exists(fp) and os.path.exists(fq):
                whole, obj = psnr(fp, fq)
                psnrs.append({"scene": scene, "mode": mode, "a": p, "b": q, "psnr_db": whole, "psnr_object_db": obj})


def psnr_of(scene, mode, p, q):
    for r in psnrs:
        if (r["scene"], r["mode"], r["a"], r["b"]) == (scene, mode, p, q):
            return r["psnr_db"]
    return None


# ------------------------------------------------------------------ table
def med(scene, mode, who, key="median_ms"):
    v = [r[key] for r in runs if (r["scene"], r["mode"], r["renderer"]) == (scene, mode, who) and r.get(key) is not None]
    return statistics.median(v) if v else None


def med_raw(scene, mode, who, key):
    v = [r["raw"][key] for r in runs if (r["scene"], r["mode"], r["renderer"]) == (scene, mode, who)
         and r.get("raw") and r["raw"].get(key) is not None]
    return statistics.median(v) if v else None


fmt_ms = lambda v: f"{v:.0f}" if v is not None and v >= 100 else (f"{v:.1f}" if v is not None else "–")
ratio = lambda p, q: f"{p / q:.2f}×" if p is not None and q else "–"
msps = lambda v: f"{v / 1e6:.0f}" if v is not None else "–"
db = lambda v: ("∞" if v == float("inf") else f"{v:.1f}") if v is not None else "–"

lines = []
lines.append(f"voxray against VTK {'9.7.2'}, {a.rounds} round(s), medians of the per-run median ms/frame "
             f"(frame 0 apart); ratio = VTK ÷ voxray (above 1: voxray faster). "
             f"GPU here: Mesa software (lavapipe for voxray, llvmpipe for VTK). "
             f"PSNR: frame 0 of voxray against VTK's, 8-bit RGB, whole image.")
lines.append("")
lines.append("| scene | mode | frames | VTK FixedPoint ms | voxray CPU ms | ratio | VTK GPU ms | voxray GPU ms | ratio "
             "| voxray CPU Msamples/s | voxray GPU Msamples/s | PSNR CPU: voxray vs FixedPoint | PSNR GPU: voxray vs VTK GPU |")
lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for scene in names:
    s = SCENES[scene]
    for mode in s["modes"]:
        vc, xc = med(scene, mode, "vtk-fixed"), med(scene, mode, "voxray-cpu")
        vg, xg = med(scene, mode, "vtk-gpu"), med(scene, mode, "voxray-gpu")
        lines.append(
            f"| {scene} | {mode} | {frames_of(s)} | {fmt_ms(vc) if mode != 'iso' else 'n/a'} | {fmt_ms(xc)} | {ratio(vc, xc)} "
            f"| {fmt_ms(vg)} | {fmt_ms(xg)} | {ratio(vg, xg)} "
            f"| {msps(med_raw(scene, mode, 'voxray-cpu', 'samples_per_s'))} | {msps(med_raw(scene, mode, 'voxray-gpu', 'samples_per_s'))} "
            f"| {db(psnr_of(scene, mode, 'voxray-cpu', 'vtk-fixed'))} | {db(psnr_of(scene, mode, 'voxray-gpu', 'vtk-gpu'))} |")
lines.append("")
lines.append("Scenes: " + "; ".join(f"**{k}**: {SCENES[k]['about']}, {frames_of(SCENES[k])} frames" for k in names) + ".")
if any(SCENES[n]["kind"] == "ml" for n in names):
    lines.append("")
    lines.append("MIP on the Marschner-Lobb scenes: voxray draws the transfer function's colour at the ray maximum "
                 "opaque, VTK multiplies it by the opacity there (SCENE.md's ramp 0 → 1, so by max/255): "
                 "their PSNR measures that convention, not a fault. The foot's MIP transfer function has opacity 1 "
                 "wherever its colour is not black, where the two conventions agree.")
lines.append("")
lines.append("PSNR (dB) of every pair, whole image / object pixels only (where either image is not black):")
lines.append("")
lines.append("| scene | mode | " + " | ".join(f"{p} vs {q}" for p, q in PAIRS) + " |")
lines.append("|---|---|" + "---|" * len(PAIRS))
for scene in names:
    for mode in SCENES[scene]["modes"]:
        cells = []
        for p, q in PAIRS:
            r = next((r for r in psnrs if (r["scene"], r["mode"], r["a"], r["b"]) == (scene, mode, p, q)), None)
            cells.append(f"{db(r['psnr_db'])} / {db(r['psnr_object_db'])}" if r else "–")
        lines.append(f"| {scene} | {mode} | " + " | ".join(cells) + " |")
failed = [r for r in runs if "error" in r and not r["error"].startswith("isosurface")]
if failed:
    lines.append("")
    lines.append("Failed runs: " + "; ".join(f"{r['scene']} {r['mode']} {r['renderer']} round {r['round']}: {r['error'].splitlines()[-1][:200]}" for r in failed))
lines.append("")
lines.append(f"One run of {a.rounds} round(s) took {total_s / 60:.1f} min; load average {load0[0]:.1f} at the start, "
             f"{load1[0]:.1f} at the end ({os.cpu_count()} cores).")
table = "\n".join(lines)
with open(os.path.join(a.out, "table.md"), "w") as f:
    f.write(table + "\n")
print(table)

# ------------------------------------------------------------------ plot
plot = None
ml = [n for n in names if SCENES[n]["kind"] == "ml"]
if ml:
    try:
        import matplotlib
        import matplotlib.ticker
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        modes = MODES4
        fig, axes = plt.subplots(2, len(modes), figsize=(4.2 * len(modes), 7.5), squeeze=False)
        colors = {"vtk-fixed": "tab:blue", "voxray-cpu": "tab:orange", "vtk-gpu": "tab:green", "voxray-gpu": "tab:red"}
        label = {"vtk-fixed": "VTK FixedPoint", "voxray-cpu": "voxray CPU", "vtk-gpu": "VTK GPU (llvmpipe)", "voxray-gpu": "voxray GPU (lavapipe)"}
        ml = sorted(ml, key=lambda n: SCENES[n]["size"])
        for j, mode in enumerate(modes):
            top, bot = axes[0][j], axes[1][j]
            for who in colors:
                xs, ys, ns = [], [], []
                for n in ml:
                    ms = med(n, mode, who)
                    # Samples the frame spans (the same camera for every renderer): voxray's count.
                    spf = med_raw(n, mode, "voxray-gpu", "samples_per_frame") or med_raw(n, mode, "voxray-cpu", "samples_per_frame")
                    if ms is None:
                        continue
                    s = SCENES[n]
                    xs.append(s["size"] ** 3 * s["image"] ** 2); ys.append(ms)
                    ns.append(ms * 1e6 / spf if spf else None)
                if xs:
                    top.plot(xs, ys, "o-", color=colors[who], label=label[who])
                    if all(v is not None for v in ns):
                        bot.plot(xs, ns, "o-", color=colors[who], label=label[who])
            ticks = [SCENES[n]["size"] ** 3 * SCENES[n]["image"] ** 2 for n in ml]
            tl = [f"{SCENES[n]['size']}³ vox\n{SCENES[n]['image']}² px" for n in ml]
            for ax in (top, bot):
                ax.set_xscale("log"); ax.set_yscale("log")
                ax.set_xticks(ticks); ax.set_xticklabels(tl)
                ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
                ax.yaxis.set_minor_locator(matplotlib.ticker.LogLocator(base=10, subs=(2.0, 5.0)))
                ax.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
                ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
                ax.tick_params(axis="y", which="minor", labelsize=7)
                ax.set_xlim(ticks[0] / 3, ticks[-1] * 3)
                ax.grid(True, which="both", alpha=0.3)
            if len(ticks) > 1:
                # Samples per frame grow as pixels × ray length: ×8 from 256³/512² to 512³/1024².
                y0 = [med(ml[0], mode, w) for w in colors if med(ml[0], mode, w)]
                if y0:
                    g = min(y0)
                    top.plot(ticks, [g, g * 8], ":", color="grey", label="× 8 (samples per frame)")
            top.set_title(mode)
            top.set_ylabel("ms per frame (median)")
            bot.set_ylabel("ns per sample spanned")
        axes[0][0].legend(fontsize=8, loc="upper left")
        fig.suptitle("Time per frame against volume and image size (SCENE.md's field; medians)")
        fig.tight_layout()
        plot = os.path.join(a.out, "scaling.png")
        fig.savefig(plot, dpi=90)
    except Exception as e:  # the table and JSON stand without the plot
        print(f"no plot: {e}", file=sys.stderr)

# ------------------------------------------------------------------ JSON
def git(*args):
    try:
        return subprocess.run(["git", "-C", REPO] + list(args), capture_output=True, text=True).stdout.strip()
    except OSError:
        return None


summary = []
for scene in names:
    for mode in SCENES[scene]["modes"]:
        row = {"scene": scene, "mode": mode, "frames": frames_of(SCENES[scene])}
        for who in ["vtk-fixed", "voxray-cpu", "vtk-gpu", "voxray-gpu"]:
            row[who + "_ms"] = med(scene, mode, who)
            row[who + "_first_ms"] = med(scene, mode, who, "first_ms")
        for who in ["voxray-cpu", "voxray-gpu"]:
            row[who + "_samples_per_s"] = med_raw(scene, mode, who, "samples_per_s")
            row[who + "_samples_per_frame"] = med_raw(scene, mode, who, "samples_per_frame")
        row["cpu_ratio"] = row["vtk-fixed_ms"] / row["voxray-cpu_ms"] if row["vtk-fixed_ms"] and row["voxray-cpu_ms"] else None
        row["gpu_ratio"] = row["vtk-gpu_ms"] / row["voxray-gpu_ms"] if row["vtk-gpu_ms"] and row["voxray-gpu_ms"] else None
        summary.append(row)
result = {
    "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "git": git("rev-parse", "HEAD"), "git_dirty": bool(git("status", "--porcelain")),
    "host": platform.node(), "cores": os.cpu_count(), "rounds": a.rounds, "total_s": round(total_s, 1),
    "loadavg_start": load0, "loadavg_end": load1,
    "scenes": {k: dict(SCENES[k], frames=frames_of(SCENES[k])) for k in names},
    "summary": summary, "psnr": psnrs, "runs": runs, "table": "table.md", "plot": plot and os.path.basename(plot),
}
if previous:  # the runs' own time and commit
    result.update({k: previous[k] for k in ("when", "git", "git_dirty", "host", "cores") if k in previous})
with open(os.path.join(a.out, "results.json"), "w") as f:
    json.dump(result, f, indent=1)
print(f"\nwrote {a.out}/table.md, results.json" + (", scaling.png" if plot else "") + ", png/", file=sys.stderr)
