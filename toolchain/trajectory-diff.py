#!/usr/bin/env python3
"""The difference between two TUM trajectories of the same replay (x86-64 and aarch64 builds).

  trajectory-diff.py A.tum B.tum [--max-translation-m M] [--max-rotation-deg D]

Poses are matched by timestamp (the same dataset gives the same stamps); prints the number of
poses in each and in common, the largest and the median translation difference (m) and rotation
difference (degrees, the angle of R_a^T R_b). Exits 1 when a maximum is given and exceeded, or
when the two trajectories do not hold the same stamps (one build lost frames the other tracked).
"""
import argparse
import math
import sys


def read_tum(path):
    poses = {}
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            v = line.split()
            if len(v) != 8:
                sys.exit(f"{path}:{n}: expected 8 numbers (t tx ty tz qx qy qz qw), got {len(v)}")
            # stamps to the microsecond: "1" and "1.000000000" are the same pair
            poses[round(float(v[0]) * 1e6)] = [float(x) for x in v[1:]]
    return poses


def rotation_deg(qa, qb):
    # angle between two unit quaternions (x y z w): 2 acos |<qa, qb>|
    na = math.sqrt(sum(c * c for c in qa))
    nb = math.sqrt(sum(c * c for c in qb))
    dot = abs(sum(a * b for a, b in zip(qa, qb))) / (na * nb)
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--max-translation-m", type=float)
    p.add_argument("--max-rotation-deg", type=float)
    args = p.parse_args()
    a, b = read_tum(args.a), read_tum(args.b)
    common = sorted(set(a) & set(b))
    if not common:
        sys.exit(f"no common timestamps between {args.a} and {args.b}")
    dt = sorted(math.dist(a[t][:3], b[t][:3]) for t in common)
    dr = sorted(rotation_deg(a[t][3:], b[t][3:]) for t in common)
    path_m = sum(math.dist(a[s][:3], a[t][:3]) for s, t in zip(common, common[1:]))
    print(f"poses {len(a)} / {len(b)}, common {len(common)}, path {path_m:.3f} m; "
          f"translation max {dt[-1]:.6f} m, median {dt[len(dt) // 2]:.6f} m; "
          f"rotation max {dr[-1]:.5f} deg, median {dr[len(dr) // 2]:.5f} deg")
    bad = len(common) != len(a) or len(common) != len(b)
    if bad:
        print("the two trajectories hold different timestamps")
    if args.max_translation_m is not None and dt[-1] > args.max_translation_m:
        print(f"translation difference {dt[-1]:.6f} m > {args.max_translation_m} m")
        bad = True
    if args.max_rotation_deg is not None and dr[-1] > args.max_rotation_deg:
        print(f"rotation difference {dr[-1]:.5f} deg > {args.max_rotation_deg} deg")
        bad = True
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
