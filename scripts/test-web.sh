#!/usr/bin/env bash
# The web page's tests: builds it (scripts/build-web.sh), then drives it in headless Chromium with playwright-core
# (tests/web/test.mjs): the sample renders and matches the native CPU render (CPU, WebGL2, WebGPU), keys, menus,
# drag, spin and adaptive quality, the step slider, the file input and drag and drop in several formats, bad files,
# a volume past the GPU's 3-D texture size, ?url=, the PNG download, no console errors.
# Needs, and on a Debian machine run as root installs when missing (apt-get: chromium, nodejs, npm; rustup: the
# wasm32 target; cargo: wasm-bindgen-cli at Cargo.lock's version, into $CARGO_TARGET_DIR/web-tools): set
# VOXRAY_WEB_NO_INSTALL=1 to fail instead. $CHROMIUM names another browser binary. The native CLI renders the
# reference pictures ($VOXRAY_BIN, else built here in the test profile, which `cargo test --workspace` has built).
# Pictures (web-page.png: README's screenshot) and results.json go to $VOXRAY_WEB_OUT (default
# $CARGO_TARGET_DIR/web-results).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
out=${VOXRAY_WEB_OUT:-$CARGO_TARGET_DIR/web-results}
chromium=${CHROMIUM:-/usr/bin/chromium}

# apt-get install, waiting while another apt holds the lock (a CI image may be updating itself).
apt_install() {
  if [ -n "${VOXRAY_WEB_NO_INSTALL:-}" ] || [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
    echo "test-web.sh: needs $* (apt-get install $*)" >&2
    exit 1
  fi
  echo "test-web.sh: installing $*" >&2
  for try in 1 2 3 4 5 6; do
    if DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null \
      || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "$@" >/dev/null; }; then
      return 0
    fi
    echo "test-web.sh: apt-get failed (try $try; the lock may be held): retrying in 20 s" >&2
    sleep 20
  done
  echo "test-web.sh: could not install $*" >&2
  exit 1
}
command -v node >/dev/null && command -v npm >/dev/null || apt_install nodejs npm
# playwright-core 1.66 wants Node 20 or later (Debian 12's own nodejs is 18: take NodeSource's, or newer Debian's).
node_major=$(node -p 'process.versions.node.split(".")[0]')
[ "$node_major" -ge 20 ] || { echo "test-web.sh: needs Node 20 or later for playwright-core (this is $(node --version))" >&2; exit 1; }
if [ ! -x "$chromium" ]; then
  [ -z "${CHROMIUM:-}" ] || { echo "test-web.sh: no browser at \$CHROMIUM=$chromium" >&2; exit 1; }
  apt_install chromium
fi
export CHROMIUM=$chromium

start=$(date +%s)
# The web-test profile builds much faster than the shipped web one (no LTO); VOXRAY_WEB_PROFILE=web tests that.
scripts/build-web.sh --out "$CARGO_TARGET_DIR/site-test" --profile "${VOXRAY_WEB_PROFILE:-web-test}"
if [ -z "${VOXRAY_BIN:-}" ]; then
  cargo build --profile test -p voxray-cli --bin voxray
  VOXRAY_BIN=$CARGO_TARGET_DIR/debug/voxray
fi
# playwright-core only (the optional vtk.js and esbuild are for scripts/bench-web.sh).
(cd tests/web && npm ci --omit=optional --no-audit --no-fund --loglevel=error)
built=$(date +%s)
node tests/web/test.mjs --site "$CARGO_TARGET_DIR/site-test" --voxray "$VOXRAY_BIN" --out "$out"
echo "test-web.sh: $(( built - start )) s building, $(( $(date +%s) - built )) s in the browser"
