#!/usr/bin/env bash
# Loop-closing benchmark on images (issue 15's figures): renders the tunnel (a closed 42.3 m
# corridor loop) for LAPS laps and replays it twice, with the global map off (the default) and
# on (tracking.loop_closing: true). Prints per run: ATE % of path and scale % (ate.json), the
# error at the join (each pair of the second lap's first metres against the pair of the first
# lap at the same place, relative pose against the truth), the loop closer's counters and CPU
# per keyframe, pairs/s and peak RSS; writes BUILD/bench/slam/loop/summary.txt.
# Not part of `make test` (minutes of CPU).
#   tests/slam/loop_bench.sh [BUILD] [LAPS]      env: SIZE=752x480 RATE=10
set -euo pipefail
build=${1:-build}
laps=${2:-1.15}
size=${SIZE:-752x480}
rate=${RATE:-10}
w=${size%x*}
h=${size#*x}
fathom=$build/bin/fathom
root=$build/bench/slam/loop
mkdir -p "$root"
# One lap: the tunnel's centreline is 14 m × 8 m with 1 m corner arcs (42.28 m) at 0.4 m/s.
lap_frames=$(python3 -c "import math; print(round((2*(14+8) - 4*(2 - math.pi/2)) / 0.4 * $rate))")
frames=$(python3 -c "print(round($lap_frames * $laps))")
data=$root/tunnel_${size}_${rate}hz_${frames}
"$fathom" render tunnel --out "$data" --frames "$frames" --width "$w" --height "$h" \
  --rate "$rate" --if-changed --quiet
summary=$root/summary_${size}.txt
: >"$summary"
for mode in off on; do
  out=$root/out_${size}_${frames}_${mode}
  config=$root/loop_${mode}.yaml
  if [[ $mode == on ]]; then
    printf 'tracking:\n  loop_closing: true\n' >"$config"
  else
    printf 'tracking:\n  loop_closing: false\n' >"$config"
  fi
  "$fathom" replay "$data" --out "$out" --no-survey --config "$config" --quiet
  python3 - "$mode" "$out" "$data/groundtruth.tum" "$lap_frames" <<'PY' | tee -a "$summary"
import json, math, sys
mode, out, gt_path, lap = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
s = json.load(open(out + "/stats.json")); a = json.load(open(out + "/ate.json"))
def mul(p, q):
    ax, ay, az, aw = p; bx, by, bz, bw = q
    return (aw*bx + ax*bw + ay*bz - az*by, aw*by - ax*bz + ay*bw + az*bx,
            aw*bz + ax*by - ay*bx + az*bw, aw*bw - ax*bx - ay*by - az*bz)
def conj(q): return (-q[0], -q[1], -q[2], q[3])
def rot(q, v): return mul(mul(q, (v[0], v[1], v[2], 0.0)), conj(q))[:3]
def relative(a, b):  # a⁻¹·b of two world_from_cam poses [t, q]
    qi = conj(a[1]); d = [b[0][i] - a[0][i] for i in range(3)]
    return rot(qi, d)
read = lambda f: [list(map(float, l.split())) for l in open(f) if not l.startswith("#")]
gt = {round(r[0] * 1e6): (r[1:4], tuple(r[4:8])) for r in read(gt_path)}
est = {round(r[0] * 1e6): (r[1:4], tuple(r[4:8])) for r in read(out + "/trajectory.tum")}
stamps = sorted(gt)
join = 0.0
for k in range(lap, min(len(stamps), lap + lap // 40)):  # the first metre of lap 2
    i, j = stamps[k - lap], stamps[k]
    if i not in est or j not in est: continue
    e = relative(est[i], est[j]); t = relative(gt[i], gt[j])
    join = max(join, math.dist(e, t))
l = s["loops"]
print(f"loops {mode}: {s['frames_tracked']}/{s['frames_in']} tracked, lost {s['times_lost']}, "
      f"{s['keyframes']} keyframes | ATE {a['ate_percent_of_path']:.4f} % of {a['path_length_m']:.1f} m, "
      f"max {a['ate_max_m'] * 1e3:.1f} mm, scale {a['scale_error_percent']:.4f} % | "
      f"join error {join * 1e3:.1f} mm | detected {l['detected']} verified {l['verified']} "
      f"rejected drift {l['rejected_drift']} consistency {l['rejected_consistency']} applied {l['applied']} corrections {l['corrections']} "
      f"revisits deferred {l.get('revisits_deferred', 0)} joined after loop {l.get('revisits_joined_after_loop', 0)} "
      f"| loop ms/keyframe median {l['per_keyframe_ms']['median']:.2f} "
      f"p90 {l['per_keyframe_ms']['p90']:.2f} | {s['pairs_per_second']:.1f} pairs/s, "
      f"process CPU {s['cpu_ms_per_pair']['process']:.1f} ms/pair, peak {s['peak_rss_mb']:.0f} MB")
PY
done
echo "machine: $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$summary"
