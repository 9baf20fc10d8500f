#!/usr/bin/env bash
# `make soak HOURS=N [SOAK_OUT=DIR]`: builds fathomd, fathom, the virtual rig and fathom-soak,
# COPIES them (and the viewer bundle) into $SOAK_OUT/bin so that rebuilds during the run do not
# replace them, and runs fathom-soak for N hours. The curve is written as it goes
# ($SOAK_OUT/curve.csv, events.csv); summary.txt at the end. Exit 0 when nothing grew.
set -euo pipefail
build=${1:-build}
hours=${2:-0.05}
root=$(cd "$(dirname "$0")/../.." && pwd)
out=${SOAK_OUT:-$root/$build/soak}
cmake --build "$build" -j "${JOBS:-2}" --target fathomd fathom fathom-virtual-rig fathom-soak
mkdir -p "$out/bin"
for b in fathomd fathom fathom-virtual-rig fathom-soak; do cp -f "$build/bin/$b" "$out/bin/$b"; done
if [[ -d "$build/ui_web" ]]; then rm -rf "$out/ui_web" && cp -r "$build/ui_web" "$out/ui_web"; fi
echo "soak: $hours h into $out (curve.csv grows as it runs)"
exec "$out/bin/fathom-soak" --bin "$out/bin" --out "$out/run" --hours "$hours" ${SOAK_ARGS:-}
