#!/usr/bin/env bash
# Fuzz every reader (cargo-fuzz, nightly): scripts/fuzz.sh RUNS [TARGET...]
# Seeds each corpus from the reader fixtures, runs each target for RUNS
# executions (or until it finds a crash), and prints one line per target with
# the executions and executions per second libFuzzer reports. Crashes are left
# in fuzz/artifacts/TARGET/; copy each into
# crates/voxray-core/tests/fuzz_regressions/TARGET/, which `cargo test` replays.
# The readers hold no unsafe code, so no sanitizer is needed (-s none); overflow
# checks and debug assertions are on (-a).
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-1000000}"; shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(fuzz_nrrd fuzz_nifti fuzz_metaimage fuzz_npy fuzz_vtk fuzz_vti fuzz_pvm fuzz_dicom fuzz_tiff fuzz_zarr_meta fuzz_zarr_region fuzz_ranges fuzz_mapped)
fx=crates/voxray-core/tests/fixtures
seed() {
  local t=$1 d=fuzz/corpus/$1
  mkdir -p "$d"
  case $t in
    fuzz_nrrd) cp $fx/a/r_*.nrrd crates/voxray-core/data/lobster.nrrd "$d"/ 2>/dev/null || true; rm -f "$d/lobster.nrrd" ;;
    fuzz_nifti) cp $fx/a/n*.nii* "$d"/ ;;
    fuzz_metaimage) cp $fx/a/m_*.mha "$d"/ ;;
    fuzz_npy) cp $fx/a/np_*.npy "$d"/ ;;
    fuzz_vtk) cp $fx/a/v_legacy*.vtk "$d"/ ;;
    fuzz_vti) cp $fx/a/v_*.vti "$d"/ ;;
    fuzz_pvm) cp $fx/a/p_*.pvm "$d"/ ;;
    fuzz_dicom) find $fx/b/dicom -type f -size -64k | head -40 | while read -r f; do cp "$f" "$d/$(echo "$f" | tr / _)"; done || true ;;
    fuzz_tiff) cp $fx/b/tiff/*.tif "$d"/ ;;
    fuzz_zarr_meta) find $fx/b/zarr -type f -size -16k | head -60 | while read -r f; do cp "$f" "$d/$(echo "$f" | tr / _)"; done || true ;;
    # fuzz_region's input: u16 length, the .zarray, a box (origin 0 0 0, size 5 4 3), chunk 0.
    fuzz_zarr_region) find $fx/b/zarr -name .zarray | while read -r m; do
        c=$(find "$(dirname "$m")" -type f ! -name '.*' | head -1)
        [ -n "$c" ] && python3 -c 'import struct,sys; m=open(sys.argv[1],"rb").read(); c=open(sys.argv[2],"rb").read(); sys.stdout.buffer.write(struct.pack("<H",len(m))+m+struct.pack("<6H",0,0,0,5,4,3)+c)' "$m" "$c" > "$d/$(echo "$m" | tr / _)"
      done || true ;;
    fuzz_ranges) cp crates/voxray-core/tests/fixtures/ranges/*.ranges "$d"/ ;;
    # The first byte picks the name: 0 .nrrd, 1 .nii, 2 .mha.
    fuzz_mapped) for f in $fx/a/r_*.nrrd $fx/a/n1_*.nii $fx/a/m_*.mha; do
        case $f in *.nrrd) p=0 ;; *.nii) p=1 ;; *) p=2 ;; esac
        { printf "\\$(printf '%03o' $p)"; cat "$f"; } > "$d/$(basename "$f")"
      done ;;
  esac
}
cd fuzz
for t in "${targets[@]}"; do (cd .. && seed "$t"); done
cargo +nightly fuzz build -s none -a -O >/dev/null  # every target at once
failed=0
for t in "${targets[@]}"; do
  log=$(mktemp)
  set +e
  cargo +nightly fuzz run -s none -a -O "$t" "corpus/$t" -- -runs="$runs" -rss_limit_mb=2048 \
    -timeout=10 -max_len=262144 -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  speed=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  echo "$t: exit $rc, $execs executions, $speed exec/s"
  [ $rc -eq 0 ] || { tail -30 "$log"; failed=1; }
  rm -f "$log"
done
exit $failed
