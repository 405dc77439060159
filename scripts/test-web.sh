#!/usr/bin/env bash
# The web page's tests: builds it (scripts/build-web.sh), then drives it in headless Chromium with playwright-core
# (tests/web/test.mjs): the sample renders and matches the native CPU render, keys, drag, slider, the file input,
# a bad file, ?url=, the PNG download, no console errors.
# Needs Debian's chromium (or $CHROMIUM), node and npm; the native CLI renders the reference pictures ($VOXRAY_BIN,
# else built here in the test profile, which `cargo test --workspace` has usually built already).
# Pictures and results.json go to $VOXRAY_WEB_OUT (default $CARGO_TARGET_DIR/web-test).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
out=${VOXRAY_WEB_OUT:-$CARGO_TARGET_DIR/web-test}
chromium=${CHROMIUM:-/usr/bin/chromium}
for tool in node npm; do
  command -v $tool >/dev/null || { echo "test-web.sh: needs $tool (apt-get install nodejs npm)" >&2; exit 1; }
done
[ -x "$chromium" ] || { echo "test-web.sh: needs Chromium at $chromium (apt-get install chromium, or set CHROMIUM)" >&2; exit 1; }
export CHROMIUM=$chromium

scripts/build-web.sh --out "$CARGO_TARGET_DIR/web"
if [ -z "${VOXRAY_BIN:-}" ]; then
  cargo build --profile test -p voxray-cli --bin voxray
  VOXRAY_BIN=$CARGO_TARGET_DIR/debug/voxray
fi
# playwright-core only (the optional vtk.js and esbuild are for scripts/bench-web.sh).
(cd tests/web && npm ci --omit=optional --no-audit --no-fund --loglevel=error)
node tests/web/test.mjs --site "$CARGO_TARGET_DIR/web" --voxray "$VOXRAY_BIN" --out "$out"
