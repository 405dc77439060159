#!/usr/bin/env bash
# voxray's web page (its CPU renderer, and its GPU one on WebGL2 and on WebGPU) against vtk.js 37.4.3 (vtkVolumeMapper)
# on the benchmark scene (../shared/bench/peers/SCENE.md), side by side in one headless Chromium (SwiftShader: the
# vtk.js peer's WebGL2 flags, and WebGPU), the order rotated each round, ROUNDS rounds:
#   scripts/bench-web.sh [ROUNDS=3] [extra tests/web/bench.mjs options, e.g. --modes composite,mip,composite-shaded]
# Builds the page (scripts/build-web.sh) unless $VOXRAY_WEB_SITE names a built one. Needs chromium, node, npm,
# python3 with numpy (the peers' volgen.py writes the volume) and the peers' folder ($VOXRAY_PEERS, default
# ../shared/bench/peers beside the clone). Results: $CARGO_TARGET_DIR/web-bench/results.json.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
rounds=${1:-3}
shift || true
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
peers=${VOXRAY_PEERS:-$root/../shared/bench/peers}
work=$CARGO_TARGET_DIR/web-bench
mkdir -p "$work/vtkjs/dist"
[ -f "$peers/js/src/bench.js" ] || { echo "bench-web.sh: no vtk.js peer at $peers/js" >&2; exit 1; }
site=${VOXRAY_WEB_SITE:-}
if [ -z "$site" ]; then
  scripts/build-web.sh --out "$CARGO_TARGET_DIR/site"
  site=$CARGO_TARGET_DIR/site
fi
(cd tests/web && npm ci --no-audit --no-fund --loglevel=error)
# The peer's page, bundled with the pinned vtk.js.
cp "$peers/js/page.html" "$work/vtkjs/"
NODE_PATH=$root/tests/web/node_modules tests/web/node_modules/.bin/esbuild "$peers/js/src/bench.js" \
  --bundle --minify --format=iife --log-level=warning --outfile="$work/vtkjs/dist/bench.js"
[ -f "$work/ml_256.raw" ] || python3 "$peers/volgen.py" --size 256 --field ml --out "$work/ml_256.raw" >/dev/null
node tests/web/bench.mjs --site "$site" --vtkjs "$work/vtkjs" --volume "$work/ml_256.raw" --rounds "$rounds" \
  --out "$work/results.json" "$@"
