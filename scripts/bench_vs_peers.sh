#!/usr/bin/env bash
# Times voxray (CPU and GPU backends) and VTK (FixedPoint CPU mapper and GPU
# mapper, from shared/bench/peers) on the benchmark scene, side by side in one
# run, alternating so that machine drift hits all alike.
#   scripts/bench_vs_peers.sh [ROUNDS]      (default 2; needs ../shared/bench/peers)
# Here the GPU is Mesa's software one: lavapipe for voxray (Vulkan), llvmpipe
# for VTK (OpenGL). Prints one line per measurement and a markdown table of
# medians at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
peers_src=${VOXRAY_PEERS:-../shared/bench/peers}
P=$("$peers_src/setup.sh" | tail -1)
cargo build --release --quiet
voxray=${CARGO_TARGET_DIR:-target}/release/voxray
out=$(mktemp -d)
vtk() { # who mode args...
  local who=$1 m=$2; shift 2
  (cd "$P" && venv/bin/python peer_vtk.py "$@" --size 256 --image 512 --frames 20) \
    | tail -1 | python3 -c "import json,sys; d=json.load(sys.stdin); print('$who', '$m', d['median_s']*1e3)" | tee -a "$out/all"
}
vox() { # who mode backend
  "$voxray" bench --mode "$2" --backend "$3" --frames 20 2>/dev/null | grep '^{' \
    | python3 -c "import json,sys; d=json.load(sys.stdin); print('$1', '$2', d['median_ms'])" | tee -a "$out/all"
}
for r in $(seq "$rounds"); do
  for m in composite composite-shaded mip iso; do
    case $m in
      composite) a=(--mode composite) ;;
      composite-shaded) a=(--mode composite --shade) ;;
      mip) a=(--mode mip) ;;
      iso) a=(--mode iso) ;;
    esac
    # VTK's FixedPoint mapper has no isosurface mode.
    [ "$m" != iso ] && vtk vtk-cpu "$m" --mapper fixed "${a[@]}"
    vox voxray-cpu "$m" cpu
    vtk vtk-gpu "$m" --mapper gpu "${a[@]}"
    vox voxray-gpu "$m" gpu
  done
done
python3 - "$out/all" <<'PY'
import sys, statistics, collections
t = collections.defaultdict(list)
for line in open(sys.argv[1]):
    who, mode, ms = line.split(); t[(who, mode)].append(float(ms))
med = lambda k: statistics.median(t[k]) if t[k] else float("nan")
print("| mode | VTK FixedPoint | voxray cpu | ratio | VTK GPU (llvmpipe) | voxray gpu (lavapipe) | ratio |")
print("|---|---|---|---|---|---|---|")
for m in ["composite", "composite-shaded", "mip", "iso"]:
    vc, xc, vg, xg = med(("vtk-cpu", m)), med(("voxray-cpu", m)), med(("vtk-gpu", m)), med(("voxray-gpu", m))
    print(f"| {m} | {vc:.0f} ms | {xc:.0f} ms | {vc/xc:.2f}× | {vg:.0f} ms | {xg:.0f} ms | {vg/xg:.2f}× |")
PY
