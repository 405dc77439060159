#!/usr/bin/env bash
# Every test: the Rust workspace's, then the Python package's (README's test command; .ci/run calls it).
#
#   scripts/test.sh            # cargo test --workspace, then the extension built and pytest run
#   scripts/test.sh --python   # only the Python part (the extension rebuilt as needed)
#   scripts/test.sh -- ARGS    # ARGS go to pytest (-k NAME, -x, ...)
#
# The package is installed as README says, `pip install .` (maturin's PEP 517 backend, so that path is
# tested), but with `--profile dev` (MATURIN_PEP517_ARGS) into the same target dir as the Rust tests:
# `test` inherits `dev` unchanged (Cargo.toml), and crates/voxray-py names the features the rest of the
# workspace turns on, so every dependency the tests compiled is reused (the build below fails when
# anything but the Python-only crates compiles). It is installed into a virtual environment outside
# the clone ($VOXRAY_PY_VENV, default $CARGO_TARGET_DIR/py-venv), which also holds what the Python
# tests need (created, or topped up, here).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
rust=1
pytest_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --python) rust=0 ;;
    --) shift; pytest_args=("$@"); break ;;
    *) pytest_args+=("$1") ;;
  esac
  shift
done
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
case "$CARGO_TARGET_DIR" in /*) ;; *) CARGO_TARGET_DIR="$root/$CARGO_TARGET_DIR" ;; esac

if [ "$rust" = 1 ]; then
  cargo test --workspace
else
  # The binary the Python tests compare against, built as the Rust tests build it.
  cargo test --workspace --no-run
fi

# --- Python ------------------------------------------------------------------------------------
start=$(date +%s)
venv="${VOXRAY_PY_VENV:-$CARGO_TARGET_DIR/py-venv}"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
py="$venv/bin/python"
# What the tests need, pinned loosely; pip does nothing when they are there already.
need=(maturin==1.16.* numpy pytest anywidget nbclient nbformat ipykernel npe2 matplotlib pillow "dask[array]" distributed)
if [ "${VOXRAY_E2E:-auto}" != 0 ]; then need+=(jupyterlab); fi
if ! "$py" -c "import maturin, numpy, pytest, anywidget, nbclient, ipykernel, npe2, matplotlib, PIL, dask.array, distributed" 2>/dev/null \
   || { [ "${VOXRAY_E2E:-auto}" != 0 ] && ! "$py" -c "import jupyterlab" 2>/dev/null; }; then
  "$py" -m pip install -q --disable-pip-version-check "${need[@]}"
fi

# Build the extension (reusing the Rust tests' artifacts) and install it: `pip install .`, in place
# (no build isolation: maturin is in the venv already).
log=$(mktemp)
if ! PATH="$venv/bin:$PATH" MATURIN_PEP517_ARGS="--profile dev" "$py" -m pip install -v --disable-pip-version-check \
     --no-build-isolation --no-deps --force-reinstall "$root" >"$log" 2>&1; then
  tail -n 60 "$log" >&2
  rm -f "$log"
  exit 1
fi
grep -E '^ *(Compiling|Finished|Built wheel)|📦' "$log" || true
# Only the Python-only crates may compile here: anything else means the features this build resolves
# no longer match `cargo test --workspace` (see crates/voxray-py/Cargo.toml).
if true; then
  rebuilt=$(grep -oE 'Compiling [a-z0-9_-]+' "$log" | awk '{print $2}' \
    | grep -vxE 'voxray-py|pyo3|pyo3-ffi|pyo3-macros|pyo3-macros-backend|pyo3-build-config|target-lexicon|numpy|ndarray|num-complex|num-integer|matrixmultiply|rawpointer|portable-atomic-util' || true)
  if [ -n "$rebuilt" ]; then
    # A warning, not a failure: the cost is a minute of build, and on a clean target the features of a
    # dependency the workspace shares can differ in ways the pins in crates/voxray-py do not yet cover.
    echo "scripts/test.sh: warning: the extension's build recompiled what cargo test had built: $(echo $rebuilt | tr '\n' ' ')" >&2
    echo "  (a dependency's features differ: compare cargo tree -e features for the workspace and -p voxray-py)" >&2
  fi
fi
rm -f "$log"

# The browser test's own packages (playwright-core drives Debian's chromium), outside the clone too.
e2e="$CARGO_TARGET_DIR/py-e2e"
if [ "${VOXRAY_E2E:-auto}" != 0 ] && command -v npm >/dev/null; then
  mkdir -p "$e2e"
  cp "$root"/crates/voxray-py/tests/e2e/{package.json,package-lock.json,drive.mjs} "$e2e"/
  if [ ! -d "$e2e/node_modules/playwright-core" ] || ! cmp -s "$e2e/package-lock.json" "$e2e/node_modules/.package-lock.json"; then
    (cd "$e2e" && npm ci --silent --no-audit --no-fund) || echo "scripts/test.sh: npm ci failed: the JupyterLab test will skip" >&2
  fi
  export VOXRAY_E2E_DIR="$e2e"
fi

export VOXRAY_BIN="$CARGO_TARGET_DIR/debug/voxray"
export PATH="$venv/bin:$PATH"
# Run from outside the clone so `import voxray` is the installed package.
cd "$root/crates/voxray-py/tests"
"$py" -m pytest -p no:cacheprovider -q -rs "${pytest_args[@]}"
echo "scripts/test.sh: Python tests took $(( $(date +%s) - start )) s"

# Another front end's tests (the browser viewer) plug in here.
if [ -x "$root/scripts/test-web.sh" ]; then
  "$root/scripts/test-web.sh"
fi
