#!/usr/bin/env bash
# Builds the viewer as a static web page: OUT/index.html, OUT/voxray_viewer_bg.wasm, its JavaScript glue and worker.js
# (OUT defaults to target/site, or $CARGO_TARGET_DIR/site). Serve OUT with any static server, e.g.
#   python3 -m http.server -d target/site 8000     # then open http://localhost:8000/
# Needs the wasm32-unknown-unknown target (rustup target add wasm32-unknown-unknown); installs wasm-bindgen-cli at
# the version Cargo.lock pins into $VOXRAY_WEB_TOOLS (default $CARGO_TARGET_DIR/web-tools) unless it is on PATH.
# Options: --out DIR, --profile NAME (default web: release with fat LTO; "dev" builds fast for debugging).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
target=${CARGO_TARGET_DIR:-$root/target}
# Not target/web: that is cargo's own folder for the web profile's host artifacts (build scripts, proc
# macros), which the `rm -rf` below would delete, rebuilding everything each time.
out=$target/site
profile=web
while [ $# -gt 0 ]; do
  case $1 in
    --out) out=$2; shift 2 ;;
    --profile) profile=$2; shift 2 ;;
    *) echo "build-web.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

# wasm-bindgen-cli must be the version of the wasm-bindgen crate in Cargo.lock.
version=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
[ -n "$version" ] || { echo "build-web.sh: no wasm-bindgen in Cargo.lock" >&2; exit 1; }
tools=${VOXRAY_WEB_TOOLS:-$target/web-tools}
bindgen=""
for b in "$tools/bin/wasm-bindgen" "$(command -v wasm-bindgen || true)"; do
  if [ -n "$b" ] && [ -x "$b" ] && [ "$("$b" --version 2>/dev/null)" = "wasm-bindgen $version" ]; then
    bindgen=$b
    break
  fi
done
if [ -z "$bindgen" ]; then
  echo "build-web.sh: installing wasm-bindgen-cli $version into $tools" >&2
  # --locked first; if the lock file names a crate version the registry no longer has (a mirror may lag), resolve
  # afresh. Optimised lightly: it builds in much less time and still binds the page in seconds.
  export CARGO_PROFILE_RELEASE_OPT_LEVEL=1 CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 CARGO_PROFILE_RELEASE_LTO=false
  cargo install wasm-bindgen-cli --version "=$version" --locked --root "$tools" --target-dir "$target/web-tools-build" \
    || cargo install wasm-bindgen-cli --version "=$version" --root "$tools" --target-dir "$target/web-tools-build"
  unset CARGO_PROFILE_RELEASE_OPT_LEVEL CARGO_PROFILE_RELEASE_CODEGEN_UNITS CARGO_PROFILE_RELEASE_LTO
  bindgen=$tools/bin/wasm-bindgen
fi

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  # The download can be slow or fail on a busy mirror: try a few times before giving up.
  for try in 1 2 3 4; do
    rustup target add wasm32-unknown-unknown && break
    [ "$try" = 4 ] && { echo "build-web.sh: could not add the wasm32-unknown-unknown target" >&2; exit 1; }
    echo "build-web.sh: rustup target add failed (try $try): retrying in 15 s" >&2
    sleep 15
  done
fi

start=$(date +%s)
# The viewer is an rlib for the CLI; only the web build makes it a cdylib (so native builds link nothing more).
cargo rustc --lib -p voxray-viewer --target wasm32-unknown-unknown --profile "$profile" --crate-type cdylib
dir=$profile
[ "$profile" = dev ] && dir=debug
wasm=$target/wasm32-unknown-unknown/$dir/voxray_viewer.wasm

case $(realpath -m "$out") in
  "$(realpath -m "$target")" | "$(realpath -m "$target/$profile")" | "$(realpath -m "$target/debug")" | "$(realpath -m "$target/release")")
    echo "build-web.sh: --out $out is one of cargo's own folders; give another" >&2; exit 2 ;;
esac
rm -rf "$out"
mkdir -p "$out"
"$bindgen" --target web --no-typescript --out-dir "$out" "$wasm"
if command -v wasm-opt >/dev/null && [ "$profile" = web ]; then
  # Optional (binaryen): smaller and often faster; the page works without it.
  wasm-opt -O2 --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext --enable-mutable-globals \
    "$out/voxray_viewer_bg.wasm" -o "$out/voxray_viewer_bg.wasm.opt" && mv "$out/voxray_viewer_bg.wasm.opt" "$out/voxray_viewer_bg.wasm"
fi
cp web/index.html web/worker.js "$out/"
bytes=$(stat -c %s "$out/voxray_viewer_bg.wasm")
gz=$(gzip -9 -c "$out/voxray_viewer_bg.wasm" | wc -c)
echo "build-web.sh: $out ($(( $(date +%s) - start )) s; voxray_viewer_bg.wasm $(( bytes / 1024 )) KiB, gzipped $(( gz / 1024 )) KiB)"
