#!/usr/bin/env bash
# Memory benchmark of the whole replay pipeline: renders one lap of the tunnel (a closed loop
# corridor) and replays it looped to FRAMES pairs (default 10 000: about nine laps), tracking
# only (--no-survey). Prints the memory curve (resident MB, keyframes, map points every 500
# pairs) from stats.json and writes BUILD/bench/slam/memory/curve.txt. The map must stop
# growing once the first lap is mapped, and the peak must stay under 1 GB.
# Not part of `make test` (minutes of CPU).
#   tests/slam/memory_bench.sh [BUILD] [FRAMES]      env: SIZE=752x480 RATE=10
set -euo pipefail
build=${1:-build}
frames=${2:-10000}
size=${SIZE:-752x480}
rate=${RATE:-10}
w=${size%x*}
h=${size#*x}
fathom=$build/bin/fathom
root=$build/bench/slam/memory
mkdir -p "$root"
# One lap: the tunnel's centreline is 14 m × 8 m with 1 m corner arcs (42.28 m) at 0.4 m/s.
lap_frames=$(python3 -c "import math; print(round((2*(14+8) - 4*(2 - math.pi/2)) / 0.4 * $rate))")
data=$root/tunnel_${size}_${rate}hz_lap
out=$root/out_${size}_${frames}
"$fathom" render tunnel --out "$data" --frames "$lap_frames" --width "$w" --height "$h" \
  --rate "$rate" --if-changed --quiet
"$fathom" replay "$data" --out "$out" --no-survey --loop-to "$frames" --quiet
python3 - "$out/stats.json" "$lap_frames" <<'PY' | tee "$root/curve.txt"
import json, sys
s = json.load(open(sys.argv[1])); lap = int(sys.argv[2])
print(f"tunnel lap of {lap} pairs looped to {s['frames_in']} pairs: tracked {s['frames_tracked']}, "
      f"lost {s['times_lost']} times, {s['pairs_per_second']:.1f} pairs/s, peak {s['peak_rss_mb']:.0f} MB")
print(f"{'pairs':>7} {'lap':>5} {'rss_MB':>8} {'keyframes':>10} {'points':>8} {'kf_created':>10} {'kf_culled':>9}")
for frame, rss, kf, pts, created, culled in s["memory"]:
    print(f"{frame:7d} {frame / lap:5.2f} {rss:8.1f} {kf:10d} {pts:8d} {created:10d} {culled:9d}")
PY
echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$root/curve.txt"
