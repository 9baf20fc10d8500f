#!/usr/bin/env bash
# `make demo`: starts the virtual rig and fathomd on it and prints the viewer URL.
# Parts that are not built yet are named, and whatever exists end to end is started instead.
set -uo pipefail
build=${1:-build}
bin="$build/bin"
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"

pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done; wait 2>/dev/null; }
trap cleanup EXIT INT TERM

if [[ ! -x "$bin/fathom-virtual-rig" ]]; then
  echo "demo: the virtual rig ($bin/fathom-virtual-rig) is not built yet; nothing to run end to end."
  "$bin/fathom" --version
  exit 0
fi
mkdir -p /tmp/fathom-virtual
rm -f /tmp/fathom-virtual/rig.yaml
# 1280x1024 colour Bayer, like the reference camera, at 10 Hz (drivers/virtual/README.md).
"$bin/fathom-virtual-rig" --scene tunnel --time realtime --rate 10 --width 1280 --height 1024 \
  --format BayerRG8 --calibration-out /tmp/fathom-virtual/rig.yaml &
pids+=($!)
for _ in $(seq 50); do [[ -f /tmp/fathom-virtual/rig.yaml ]] && break; sleep 0.2; done
if [[ ! -x "$bin/fathomd" ]]; then
  echo "demo: fathomd is not built yet; the virtual rig serves two GigE Vision cameras on"
  echo "      127.0.0.1 and 127.0.0.2. Try: $bin/fathom capture --config firmware/config/virtual-rig.yaml"
  wait "${pids[0]}"
  exit 0
fi
"$bin/fathomd" --config firmware/config/virtual-rig.yaml &
pids+=($!)
for _ in $(seq 50); do [[ -f /tmp/fathom-virtual/control_token ]] && break; sleep 0.2; done
echo "demo: viewer at http://localhost:8080/  (control token: $(cat /tmp/fathom-virtual/control_token 2>/dev/null || echo 'see fathom token'); Ctrl-C stops the demo)"
wait "${pids[1]}"
