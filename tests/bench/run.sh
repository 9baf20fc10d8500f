#!/usr/bin/env bash
# Runs every Google Benchmark binary the build lists (build/benchmarks.txt), medians over 5 runs.
# Output goes to the terminal and to build/bench/<name>.json for the issue notes.
set -euo pipefail
build=${1:-build}
mkdir -p "$build/bench"
while read -r name; do
  [[ -n "$name" ]] || continue
  echo "== $name"
  "$build/bin/$name" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
    --benchmark_out="$build/bench/$name.json" --benchmark_out_format=json
done < "$build/benchmarks.txt"
