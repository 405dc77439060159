#!/usr/bin/env bash
# The cost curve of volumes that grow: for each edge N (default 256 512 1024), the benchmark scene's
# Marschner–Lobb field at N³ written once as an OME-Zarr pyramid and as NRRD (`voxray synth`), then in one run
#   - voxray render --bricked of the OME-Zarr folder (read a brick at a time, the level rule at 512²): the wall time
#     of the whole command (open, statistics, bricks read, the frame) and its peak memory;
#   - voxray render of the NRRD (read whole, dense): the same;
#   - VTK FixedPoint (scripts/peer_vtk_scene.py, the peers' venv): reading the NRRD, the first frame, the median
#     of the next frames.
# Prints one table (markdown) and writes it to OUT/scale.md with the raw figures in OUT/scale.json.
#
#   scripts/scale_curve.sh [--sizes "256 512 1024"] [--out DIR] [--data DIR]
#
# Needs a release build (cargo build --release; or $VOXRAY), the peers (shared/bench/peers/setup.sh) at
# $PEERS (default ~/.cache/voxray-peers), /usr/bin/time, and disk for the volumes under --data
# (default ~/.cache/voxray-scale; 1024³ takes about 1.3 GB as NRRD and less as OME-Zarr).
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="256 512 1024"
out=target/scale
data=$HOME/.cache/voxray-scale
while [ $# -gt 0 ]; do
  case "$1" in
    --sizes) sizes=$2; shift ;;
    --out) out=$2; shift ;;
    --data) data=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
voxray=${VOXRAY:-${CARGO_TARGET_DIR:-target}/release/voxray}
peers=${PEERS:-$HOME/.cache/voxray-peers}
[ -x "$voxray" ] || { echo "no release build at $voxray (cargo build --release, or set VOXRAY)" >&2; exit 2; }
[ -x "$peers/venv/bin/python" ] || { echo "no peers at $peers (shared/bench/peers/setup.sh)" >&2; exit 2; }
mkdir -p "$out" "$data"
tf=scripts/scenes/ml.json
common=(--mode composite --tf "$tf" --window 0:255 --size 512x512 --azimuth 40 --elevation 25)
timed() { # seconds and peak KiB of a command, as "S KIB"
  /usr/bin/time -f "%e %M" -o "$out/time.txt" "$@" >/dev/null 2>"$out/err.txt" || { cat "$out/err.txt" >&2; return 1; }
  cat "$out/time.txt"
}
echo "[" > "$out/scale.json"
first=1
for n in $sizes; do
  zarr=$data/ml_$n.ome.zarr
  nrrd=$data/ml_$n.nrrd
  [ -d "$zarr" ] || "$voxray" synth --size "$n" "$zarr" >/dev/null
  [ -f "$nrrd" ] || "$voxray" synth --size "$n" "$nrrd" >/dev/null
  sync
  read -r b_s b_kb < <(timed "$voxray" render "$zarr" --bricked "${common[@]}" --quiet -o "$out/bricked_$n.png")
  level=$("$voxray" render "$zarr" --bricked "${common[@]}" -o "$out/bricked_$n.png" 2>&1 | sed -n 's/^voxray: level \([0-9]*\) (\([^;]*\);.*/\1 (\2)/p' | head -1)
  read -r d_s d_kb < <(timed "$voxray" render "$nrrd" "${common[@]}" --quiet -o "$out/dense_$n.png")
  vtk=$("$peers/venv/bin/python" scripts/peer_vtk_scene.py --mapper fixed --mode composite --volume "$nrrd" \
        --tf "$tf" --window 0:255 --image 512 --frames 4 --peers "$peers" 2>/dev/null | tail -1)
  [ $first = 1 ] || echo "," >> "$out/scale.json"
  first=0
  printf '{"n": %s, "bricked_s": %s, "bricked_kib": %s, "level": "%s", "dense_s": %s, "dense_kib": %s, "vtk": %s}\n' \
    "$n" "$b_s" "$b_kb" "$level" "$d_s" "$d_kb" "$vtk" >> "$out/scale.json"
done
echo "]" >> "$out/scale.json"
python3 - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
rows = json.load(open(f"{out}/scale.json"))
lines = ["| volume | voxray --bricked (OME-Zarr): first frame, peak memory, level | voxray dense (NRRD): first frame, peak memory | VTK FixedPoint (NRRD): read + first frame, then per frame | VTK ÷ bricked |",
         "|---|---|---|---|---|"]
for r in rows:
    v = r["vtk"]
    vtk_first = v["read_s"] + v["first_s"]
    lines.append(f"| {r['n']}³ | {r['bricked_s']:.2f} s, {r['bricked_kib']/1024:.0f} MiB, level {r['level']} | "
                 f"{r['dense_s']:.2f} s, {r['dense_kib']/1024:.0f} MiB | {v['read_s']:.2f} + {v['first_s']:.2f} s, "
                 f"then {v['median_s']*1000:.0f} ms | {vtk_first / r['bricked_s']:.1f}× |")
text = "\n".join(lines)
open(f"{out}/scale.md", "w").write(text + "\n")
print(text)
EOF
