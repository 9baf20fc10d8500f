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
"$bin/fathom-virtual-rig" --scene tunnel --time realtime &
pids+=($!)
sleep 1
if [[ ! -x "$bin/fathomd" ]]; then
  echo "demo: fathomd is not built yet; the virtual rig serves two GigE Vision cameras on"
  echo "      127.0.0.1 and 127.0.0.2. Try: $bin/fathom capture --config firmware/config/virtual-rig.yaml"
  wait "${pids[0]}"
  exit 0
fi
"$bin/fathomd" --config firmware/config/virtual-rig.yaml &
pids+=($!)
echo "demo: viewer at http://localhost:8080/  (Ctrl-C stops the demo)"
wait "${pids[1]}"
