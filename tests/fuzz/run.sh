#!/usr/bin/env bash
# `make fuzz [FUZZ_SECONDS=60] [FUZZ_TARGETS="png http"]`: builds the libFuzzer harnesses
# (preset "fuzz": clang 14, ASan + UBSan, build-fuzz/) and runs each for FUZZ_SECONDS on one
# core, starting from its corpus in tests/fuzz/corpus/<name>/. New inputs go to
# build-fuzz/corpus/<name>/; those that add coverage are then merged into the tree's corpus
# (-merge=1), and every crash is written into the tree as corpus/<name>/crash-<sha1> so that
# `make test` replays it from then on. A summary line per harness (executions, cov, ft, crashes)
# goes to build-fuzz/fuzz-summary.txt. Exit 1 when a harness crashed.
set -uo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
seconds=${FUZZ_SECONDS:-60}
targets=${FUZZ_TARGETS:-protocol config calibration fmap png survey_files dataset http}
if ! command -v clang++-14 >/dev/null; then
  echo "fuzz: SKIPPED: clang++-14 is not installed (toolchain/packages-apt.txt: clang-14, libclang-rt-14-dev)"
  exit 77
fi
if [[ -z ${FUZZ_NO_BUILD:-} ]]; then  # FUZZ_NO_BUILD=1: run what build-fuzz/bin holds
  cmake --preset fuzz >/dev/null || exit 1
  build_targets=()
  for t in $targets; do build_targets+=("fuzz_$t"); done
  cmake --build build-fuzz -j "${JOBS:-2}" --target "${build_targets[@]}" || exit 1
fi
summary=build-fuzz/fuzz-summary.txt
: >> "$summary"
status=0
for t in $targets; do
  corpus=tests/fuzz/corpus/$t
  work=build-fuzz/corpus/$t
  mkdir -p "$work" "$corpus"
  log=build-fuzz/fuzz-$t.log
  # Known noise of the harnesses' own temporary files is not a leak of the code under test.
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
    build-fuzz/bin/fuzz_"$t" -max_total_time="$seconds" -print_final_stats=1 -timeout=10 \
    -rss_limit_mb=2048 -max_len=65536 -artifact_prefix="$corpus/" "$work" "$corpus" \
    >"$log" 2>&1
  rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  crashes=$(grep -c "Test unit written to" "$log")
  # Keep what added coverage (the tree's corpus stays small: -merge only adds new features).
  build-fuzz/bin/fuzz_"$t" -merge=1 -max_len=65536 "$corpus" "$work" >>"$log" 2>&1
  line="fuzz $t: ${seconds} s, ${execs:-?} executions, cov ${cov:-?} ft ${ft:-?}, crashes $crashes (exit $rc), corpus $(ls "$corpus" | wc -l) files"
  echo "$line" | tee -a "$summary"
  if [[ $rc -ne 0 ]]; then
    status=1
    grep -m1 -A12 'ERROR: \|runtime error\|deadly signal' "$log" | sed 's/^/  /'
  fi
done
exit $status
