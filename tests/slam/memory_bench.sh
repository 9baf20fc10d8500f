#!/usr/bin/env bash
# Memory benchmark of the whole replay pipeline: renders one lap of the tunnel (a closed loop
# corridor) and replays it looped to FRAMES pairs (default 10 000: about nine laps), tracking
# only (--no-survey). Prints the memory curve (resident MB, keyframes, map points every 500
# pairs) from stats.json, each lap's largest error against the truth and any revisit jump, and
# writes BUILD/bench/slam/memory/curve.txt. The map must stop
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
# Revisit jumps: each pose against the truth (composed into the map's frame, the first pose's),
# per lap the largest error and any frame whose rotation error changes by more than 0.7 degrees.
python3 - "$data/groundtruth.tum" "$out/trajectory.tum" <<'PY' | tee -a "$root/curve.txt"
import math, sys
def mul(a, b):
    ax, ay, az, aw = a; bx, by, bz, bw = b
    return (aw*bx + ax*bw + ay*bz - az*by, aw*by - ax*bz + ay*bw + az*bx,
            aw*bz + ax*by - ay*bx + az*bw, aw*bw - ax*bx - ay*by - az*bz)
def conj(q): return (-q[0], -q[1], -q[2], q[3])
def rot(q, v): return mul(mul(q, (v[0], v[1], v[2], 0.0)), conj(q))[:3]
read = lambda f: [list(map(float, l.split())) for l in open(f) if not l.startswith("#")]
gt, est = read(sys.argv[1]), read(sys.argv[2])
lap, dt = len(gt), gt[1][0] - gt[0][0]
q0i, t0 = conj(tuple(gt[0][4:8])), gt[0][1:4]
worst, jumps, last = {}, [], None
for e in est:
    k = round((e[0] - gt[0][0]) / dt); g = gt[k % lap]
    p = rot(q0i, [g[i + 1] - t0[i] for i in range(3)])
    dq = mul(conj(mul(q0i, tuple(g[4:8]))), tuple(e[4:8]))
    deg = 2 * math.degrees(math.acos(min(1.0, abs(dq[3]))))
    err = math.dist(p, e[1:4])
    worst[k // lap] = max(worst.get(k // lap, 0.0), err)
    if last is not None and abs(deg - last) > 0.7: jumps.append(f"pair {k} (lap position {k % lap}) {last:.1f} -> {deg:.1f} deg")
    last = deg
print("largest position error per lap (m): " + " ".join(f"{v:.3f}" for _, v in sorted(worst.items())))
print("rotation jumps > 0.7 deg: " + ("; ".join(jumps[:10]) if jumps else "none"))
PY
echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$root/curve.txt"
