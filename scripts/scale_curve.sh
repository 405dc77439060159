#!/usr/bin/env bash
# The cost curve of volumes that grow: for each edge N (default 256 512 1024 2048), the benchmark scene's
# Marschner–Lobb field at N³ written once as an OME-Zarr pyramid (`voxray synth`, plane by plane) and as a raw
# NRRD (uncompressed: what VTK reads fastest and voxray memory-maps), then in one run
#   - voxray render --bricked of the OME-Zarr folder (read a brick at a time, the level rule at 512²): the wall time
#     of the whole command (open, statistics, bricks read, the frame) and its peak memory;
#   - voxray render --bricked of the raw NRRD (read in place): the first run, which builds the pyramid into the
#     cache folder ($data/cache), and a later one, which reuses it;
#   - voxray render of the raw NRRD (read whole, dense), up to 1024³ (past that it would hold all 8 GiB);
#   - the bricked GPU renderer's time per frame while turning (crates/voxray-gpu/examples/bricked_frames.rs, the
#     same scene, the median of frames 4 to 11; lavapipe here);
#   - VTK FixedPoint (scripts/peer_vtk_scene.py, the peers' venv): reading the NRRD, the first frame, the median
#     of the next frames (limited to --vtk-memory of address space, so that a size it cannot hold fails alone);
#   - at the largest size, `voxray convert` of the raw NRRD into OME-Zarr (streamed): time and peak memory.
# Prints one table (markdown) and writes it to OUT/scale.md, the raw figures to OUT/scale.json and the curve to
# OUT/scale-curve.png (scripts/plot_scale.py; README's docs/scale-curve.png).
#
#   scripts/scale_curve.sh [--sizes "256 512 1024 2048"] [--out DIR] [--data DIR] [--vtk-memory 21G]
#
# Needs a build of voxray and of the example ($VOXRAY, default $CARGO_TARGET_DIR/debug/voxray: the dev profile is
# optimised; `cargo build -p voxray-cli && cargo build -p voxray-gpu --example bricked_frames`), the peers
# (shared/bench/peers/setup.sh) at $PEERS (default ~/.cache/voxray-peers), /usr/bin/time, and disk under --data
# (default ~/.cache/voxray-scale): 2048³ takes 8 GiB as raw NRRD, 3.1 GB as OME-Zarr, 1.2 GB of pyramid cache,
# and while its NRRD is first written the synth holds the 8 GiB in memory (once).
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="256 512 1024 2048"
out=target/scale
data=$HOME/.cache/voxray-scale
vtk_memory=21G
while [ $# -gt 0 ]; do
  case "$1" in
    --sizes) sizes=$2; shift ;;
    --out) out=$2; shift ;;
    --data) data=$2; shift ;;
    --vtk-memory) vtk_memory=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
target=${CARGO_TARGET_DIR:-target}
voxray=${VOXRAY:-$target/debug/voxray}
frames_bin=${FRAMES_BIN:-$target/debug/examples/bricked_frames}
peers=${PEERS:-$HOME/.cache/voxray-peers}
[ -x "$voxray" ] || { echo "no build at $voxray (cargo build -p voxray-cli, or set VOXRAY)" >&2; exit 2; }
[ -x "$frames_bin" ] || { echo "no example at $frames_bin (cargo build -p voxray-gpu --example bricked_frames)" >&2; exit 2; }
[ -x "$peers/venv/bin/python" ] || { echo "no peers at $peers (shared/bench/peers/setup.sh)" >&2; exit 2; }
mkdir -p "$out" "$data"
export VOXRAY_CACHE_DIR=$data/cache
tf=scripts/scenes/ml.json
common=(--mode composite --tf "$tf" --window 0:255 --size 512x512 --azimuth 40 --elevation 25)
timed() { # seconds and peak KiB of a command, as "S KIB"
  /usr/bin/time -f "%e %M" -o "$out/time.txt" "$@" >/dev/null 2>"$out/err.txt" || { cat "$out/err.txt" >&2; return 1; }
  cat "$out/time.txt"
}
# The field at $1³ as a raw NRRD at $2: voxray writes an uncompressed NIfTI, whose voxels go under an NRRD header.
raw_nrrd() {
  local n=$1 dest=$2 nii=$data/ml_$1.tmp.nii
  "$voxray" synth --size "$n" "$nii" >/dev/null
  python3 -c '
import shutil, struct, sys
nii, dest, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
with open(nii, "rb") as f:
    f.seek(108)
    offset = int(struct.unpack("<f", f.read(4))[0])
    f.seek(offset)
    with open(dest + ".part", "wb") as o:
        o.write(f"NRRD0004\ntype: uint8\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 1 1 1\nencoding: raw\n\n".encode())
        shutil.copyfileobj(f, o, 64 << 20)
' "$nii" "$dest" "$n"
  mv "$dest.part" "$dest"
  rm -f "$nii"
}
echo "[" > "$out/scale.json"
first=1
largest=$(echo $sizes | tr ' ' '\n' | sort -n | tail -1)
for n in $sizes; do
  zarr=$data/ml_$n.ome.zarr
  nrrd=$data/ml_$n.raw.nrrd
  [ -d "$zarr" ] || "$voxray" synth --size "$n" "$zarr" >/dev/null
  [ -f "$nrrd" ] || raw_nrrd "$n" "$nrrd"
  sync
  echo "== $n³" >&2
  read -r b_s b_kb < <(timed "$voxray" render "$zarr" --bricked "${common[@]}" --quiet -o "$out/bricked_$n.png")
  level=$("$voxray" render "$zarr" --bricked "${common[@]}" -o "$out/bricked_$n.png" 2>&1 | sed -n 's/^voxray: level \([0-9]*\) (\([^;]*\);.*/\1 (\2)/p' | head -1)
  rm -rf "$VOXRAY_CACHE_DIR/pyramid"
  read -r m1_s m1_kb < <(timed "$voxray" render "$nrrd" --bricked "${common[@]}" --quiet -o "$out/mapped_$n.png")
  read -r m2_s m2_kb < <(timed "$voxray" render "$nrrd" --bricked "${common[@]}" --quiet -o "$out/mapped_$n.png")
  cmp -s "$out/mapped_$n.png" "$out/bricked_$n.png" && same=true || same=false
  if [ "$n" -le 1024 ]; then
    read -r d_s d_kb < <(timed "$voxray" render "$nrrd" "${common[@]}" --quiet -o "$out/dense_$n.png")
  else
    d_s=null d_kb=null
  fi
  gpu_ms=$(VOXRAY_TF=$tf VOXRAY_WINDOW=0:255 "$frames_bin" "$zarr" 512 12 2>/dev/null \
           | sed -n 's/^frame \([0-9]*\): \([0-9.]*\) ms.*/\1 \2/p' | awk '$1 >= 4 {print $2}' | sort -n \
           | awk '{a[NR]=$1} END {print (NR ? a[int((NR+1)/2)] : "null")}')
  vtk=$( (ulimit -v $(( $(numfmt --from=iec "$vtk_memory") / 1024 )); /usr/bin/time -f "%M" -o "$out/vtk_time.txt" \
        "$peers/venv/bin/python" scripts/peer_vtk_scene.py --mapper fixed --mode composite --volume "$nrrd" \
        --tf "$tf" --window 0:255 --image 512 --frames 4 --peers "$peers" --png "$out/vtk_$n.png" 2>"$out/vtk_err_$n.txt" | tail -1) || true)
  if [ -n "$vtk" ]; then
    vtk=$(python3 -c 'import json,sys; v=json.loads(sys.argv[1]); v["peak_mib"]=int(open(sys.argv[2]).read().split()[-1])/1024; print(json.dumps(v))' "$vtk" "$out/vtk_time.txt")
  else
    vtk=null
  fi
  c_s=null c_kb=null
  if [ "$n" = "$largest" ]; then
    rm -rf "$data/converted.ome.zarr"
    read -r c_s c_kb < <(timed "$voxray" convert "$nrrd" "$data/converted.ome.zarr")
    rm -rf "$data/converted.ome.zarr"
  fi
  [ $first = 1 ] || echo "," >> "$out/scale.json"
  first=0
  printf '{"n": %s, "bricked_s": %s, "bricked_kib": %s, "level": "%s", "mapped_first_s": %s, "mapped_first_kib": %s, "mapped_s": %s, "mapped_kib": %s, "mapped_same_png": %s, "dense_s": %s, "dense_kib": %s, "gpu_frame_ms": %s, "convert_s": %s, "convert_kib": %s, "vtk": %s}\n' \
    "$n" "$b_s" "$b_kb" "$level" "$m1_s" "$m1_kb" "$m2_s" "$m2_kb" "$same" "$d_s" "$d_kb" "$gpu_ms" "$c_s" "$c_kb" "$vtk" >> "$out/scale.json"
done
echo "]" >> "$out/scale.json"
python3 - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
rows = json.load(open(f"{out}/scale.json"))
mib = lambda k: f"{k / 1024:.0f} MiB" if k < 4 << 20 else f"{k / 1024 / 1024:.1f} GiB"
lines = ["| volume | voxray --bricked (OME-Zarr): first frame, peak memory, level | voxray --bricked (raw NRRD, in place): first run (builds the pyramid), later runs | voxray dense (raw NRRD): first frame, peak memory | voxray GPU bricked, per frame | VTK FixedPoint (raw NRRD): read + first frame, then per frame, peak memory | VTK's first frame ÷ voxray's (OME-Zarr) |",
         "|---|---|---|---|---|---|---|"]
for r in rows:
    v = r["vtk"]
    dense = f"{r['dense_s']:.2f} s, {mib(r['dense_kib'])}" if r["dense_s"] is not None else "not run (it holds every voxel)"
    mapped = (f"{r['mapped_first_s']:.1f} s, {mib(r['mapped_first_kib'])}; then {r['mapped_s']:.2f} s, {mib(r['mapped_kib'])}"
              + ("" if r["mapped_same_png"] else " (its image differs from the OME-Zarr's)"))
    gpu = f"{r['gpu_frame_ms']:.0f} ms" if r["gpu_frame_ms"] is not None else "–"
    if v:
        vtk_first = v["read_s"] + v["first_s"]
        vtk_cell = f"{v['read_s']:.2f} + {v['first_s']:.2f} s, then {v['median_s']*1000:.0f} ms, {mib(v['peak_mib'] * 1024)}"
        ratio = f"{vtk_first / r['bricked_s']:.1f}×"
    else:
        vtk_cell, ratio = f"failed (vtk_err_{r['n']}.txt)", "–"
    lines.append(f"| {r['n']}³ | {r['bricked_s']:.2f} s, {mib(r['bricked_kib'])}, level {r['level']} | {mapped} | {dense} | {gpu} | {vtk_cell} | {ratio} |")
for r in rows:
    if r["convert_s"] is not None:
        lines += ["", f"`voxray convert` of the {r['n']}³ raw NRRD into OME-Zarr (streamed): {r['convert_s']:.1f} s, peak {mib(r['convert_kib'])}."]
text = "\n".join(lines)
open(f"{out}/scale.md", "w").write(text + "\n")
print(text)
EOF
# The curve as a picture (README's docs/scale-curve.png), where a Python with matplotlib is at hand.
plot_py=${PLOT_PYTHON:-$target/py-venv/bin/python}
[ -x "$plot_py" ] || plot_py=python3
"$plot_py" scripts/plot_scale.py "$out/scale.json" "$out/scale-curve.png" || echo "no plot: $plot_py lacks matplotlib" >&2
