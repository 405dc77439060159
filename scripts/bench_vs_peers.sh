#!/usr/bin/env bash
# Times voxray's CPU renderer and VTK (shared/bench/peers) on the benchmark scene,
# side by side in one run, alternating so that machine drift hits both alike.
#   scripts/bench_vs_peers.sh [ROUNDS]      (default 2; needs ../shared/bench/peers)
# Prints one line per measurement and a markdown table of medians at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
peers_src=${VOXRAY_PEERS:-../shared/bench/peers}
P=$("$peers_src/setup.sh" | tail -1)
cargo build --release --quiet
voxray=${CARGO_TARGET_DIR:-target}/release/voxray
out=$(mktemp -d)
for r in $(seq "$rounds"); do
  for m in composite composite-shaded mip iso; do
    case $m in
      composite) vtk=(--mapper fixed --mode composite) ;;
      composite-shaded) vtk=(--mapper fixed --mode composite --shade) ;;
      mip) vtk=(--mapper fixed --mode mip) ;;
      iso) vtk=(--mapper gpu --mode iso) ;;
    esac
    (cd "$P" && venv/bin/python peer_vtk.py "${vtk[@]}" --size 256 --image 512 --frames 20) \
      | tail -1 | python3 -c "import json,sys; d=json.load(sys.stdin); print('vtk', '$m', d['median_s']*1e3)" | tee -a "$out/all"
    "$voxray" bench --mode "$m" --frames 20 2>/dev/null | grep '^{' \
      | python3 -c "import json,sys; d=json.load(sys.stdin); print('voxray', '$m', d['median_ms'])" | tee -a "$out/all"
  done
done
python3 - "$out/all" <<'PY'
import sys, statistics, collections
t = collections.defaultdict(list)
for line in open(sys.argv[1]):
    who, mode, ms = line.split(); t[(who, mode)].append(float(ms))
print("| mode | VTK ms/frame | voxray cpu ms/frame | VTK / voxray |")
print("|---|---|---|---|")
for mode in ["composite", "composite-shaded", "mip", "iso"]:
    v, x = statistics.median(t[("vtk", mode)]), statistics.median(t[("voxray", mode)])
    print(f"| {mode} | {v:.0f} | {x:.0f} | {v/x:.2f} |")
PY
