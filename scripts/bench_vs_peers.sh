#!/usr/bin/env bash
# Times voxray (CPU and GPU backends) and VTK 9.7.2 (FixedPoint CPU mapper and
# GPU mapper, from shared/bench/peers) side by side on several scenes, in one
# run, alternating renderers so that machine drift hits all alike, and compares
# their images.
#   scripts/bench_vs_peers.sh [ROUNDS] [--scenes a,b,...] [--out DIR] [--frames N] [--frames-512 N]
#   scripts/bench_vs_peers.sh --again [--out DIR]   (table, PSNRs, plot again from DIR's results.json)
# ROUNDS defaults to 1 (one round of every scene took 12 minutes on this 2-core
# machine, setup and build included). The scenes (`--list` names them;
# scripts/bench_scenes.py defines them):
#   ml-256     SCENE.md's scene: Marschner-Lobb 256³, 512², every mode
#   foot-bone  foot.nrrd (256³ CT) at 512², sparse bone transfer function:
#              composite, shaded composite, MIP
#   foot-soft  the same CT with a dense soft-tissue transfer function:
#              composite, shaded composite
#   ml-512     SCENE.md's field at 512³, 1024², every mode (4 frames by default)
# All share SCENE.md's camera rule, step 0.5, trilinear. VTK renders every scene
# with scripts/peer_vtk_scene.py (for the Marschner-Lobb ones the field of the
# peers' volgen.py, as peer_vtk.py; unlike it, a headlight with a white ambient
# colour, without which FixedPoint draws no ambient term). The transfer functions
# are the ParaView JSON files in scripts/scenes/: the CT scenes' are read by
# voxray (`bench FILE --scene-camera --tf`) and VTK alike; ml*.json are the
# built-in scene's (a test checks). Frame 0 of each renderer is compared by PSNR.
# Here the GPU is Mesa's software one: lavapipe for voxray (Vulkan), llvmpipe
# for VTK (OpenGL). Writes into DIR (default $CARGO_TARGET_DIR/bench-peers):
# table.md (also printed), results.json (every measurement, PSNRs), scaling.png
# (time per frame against voxels and pixels) and png/ (frame 0 of each run).
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=1
again=0
args=()
out=${CARGO_TARGET_DIR:-target}/bench-peers
while [ $# -gt 0 ]; do
  case $1 in
    --scenes|--frames|--frames-512) args+=("$1" "$2"); shift 2 ;;
    --scenes=*|--frames=*|--frames-512=*) args+=("$1"); shift ;;
    --out) out=$2; shift 2 ;;
    --out=*) out=${1#--out=}; shift ;;
    --list) exec python3 scripts/bench_scenes.py --list ;;
    --again) again=1; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    [0-9]*) rounds=$1; shift ;;
    *) echo "bench_vs_peers.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
peers_src=${VOXRAY_PEERS:-../shared/bench/peers}
if [ "$again" = 1 ]; then
  exec "${VOXRAY_PEERS_VENV:-$HOME/.cache/voxray-peers/venv}/bin/python" scripts/bench_scenes.py --out "$out" --again
fi
P=$("$peers_src/setup.sh" | tail -1)
"$P/venv/bin/python" -c "import matplotlib, PIL" 2>/dev/null || "$P/venv/bin/pip" install -q matplotlib
cargo build --release --quiet -p voxray-cli
voxray=${CARGO_TARGET_DIR:-target}/release/voxray
mkdir -p "$out"
rm -rf "$out/png" "$out/log.jsonl"
exec "$P/venv/bin/python" scripts/bench_scenes.py --voxray "$voxray" --peers "$P" --out "$out" \
  --rounds "$rounds" ${args[@]+"${args[@]}"}
