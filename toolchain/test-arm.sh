#!/usr/bin/env bash
# `make test-arm`: cross-builds the stereo front end (slam/base, slam/camera, slam/feature) and
# its tests for aarch64 (Cortex-A72, NEON), runs them under qemu-aarch64, checks that the
# kernels are NEON code, and compares the front end's output with the x86-64 build's.
#   toolchain/test-arm.sh [X86_BUILD_DIR]    (default build/; the aarch64 build is build-arm/)
# Exits 77 (skipped) when the cross compiler, qemu or the arm64 packages cannot be had. Ends
# with 'N passed, N failed'. Timings under qemu say nothing about the Pi's speed.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
x86_build=$(cd "$root" && realpath -m "${1:-build}")
arm_build=$root/build-arm
list=$root/toolchain/packages-arm64.txt
cd "$root"

skip() {
  echo "test-arm: SKIPPED: $*"
  echo "test-arm: 0 passed, 0 failed, 1 skipped"
  exit 77
}

# 1. The cross compiler and qemu (the 'host' lines of packages-arm64.txt).
mapfile -t host_pkgs < <(sed -e 's/#.*//' "$list" | awk '$2 == "host" {print $1}')
missing=()
for p in "${host_pkgs[@]}"; do
  [[ $(dpkg-query -W -f='${Status}' "$p" 2>/dev/null) == "install ok installed" ]] || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [[ $(id -u) -eq 0 ]] || sudo="sudo"
  echo "test-arm: installing ${missing[*]}"
  { $sudo apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
      "${missing[@]}" >/dev/null; } || skip "cannot install ${missing[*]}"
fi

# 2. The sysroot: Debian 12's arm64 packages, unpacked (nothing installed).
toolchain/arm64-sysroot.sh "$arm_build/sysroot"
rc=$?
((rc == 77)) && skip "the arm64 packages cannot be had (above)"
((rc == 0)) || { echo "test-arm: 0 passed, 1 failed (the sysroot)"; exit 1; }

passed=0
failed=0
check() {  # check NAME COMMAND...: one line, counted
  if "${@:2}"; then
    echo "test-arm: ok   $1"
    passed=$((passed + 1))
  else
    echo "test-arm: FAIL $1"
    failed=$((failed + 1))
  fi
}

# 3. The aarch64 build (warnings are errors, as in CI).
cmake --preset arm64-qemu >/dev/null && cmake --build "$arm_build" -j "${JOBS:-2}" ||
  { echo "test-arm: 0 passed, 1 failed (the aarch64 build)"; exit 1; }

# 4. The kernels are AArch64 NEON code (v registers) and no x86 kernel is built in: the AVX2
#    and AVX-512 files compile to nothing but their stubs off x86-64.
objdir=$arm_build/slam/feature/CMakeFiles/fathom_slam_feature.dir
camdir=$arm_build/slam/camera/CMakeFiles/fathom_slam_camera.dir
neon_count() {  # NEON instructions (vector register operands) in an object file
  aarch64-linux-gnu-objdump -d "$1" | grep -cE $'\t''[a-z0-9.]+'$'\t''.*\bv[0-9]+\.(16b|8b|8h|4h|4s|2s|2d)'
}
neon_ok() {
  local o=$1 min=$2 n
  n=$(neon_count "$o")
  echo "test-arm:      $(basename "$o"): $n NEON instructions"
  ((n >= min))
}
no_x86() {  # the *_avx2 / *_avx512 files: stubs only (no vector code); no x86 flag anywhere
  local o n
  while IFS= read -r o; do
    n=$(neon_count "$o")
    echo "test-arm:      $(basename "$o"): $(aarch64-linux-gnu-nm "$o" | grep -c ' T ') functions, $n NEON"
    ((n == 0)) || return 1
  done < <(find "$arm_build/slam" -name '*_avx*.cc.o')
  ! grep -qE -- '-m(avx|sse|fma|f16c)|FATHOM_[A-Z_]*AVX' "$arm_build/compile_commands.json"
}
check "FAST and 6/5 kernels are NEON (fast.cc)" neon_ok "$objdir/fast.cc.o" 200
check "orientation, smoothing, pyramid are NEON (orb.cc)" neon_ok "$objdir/orb.cc.o" 200
check "SAD is NEON (stereo_matcher.cc)" neon_ok "$objdir/stereo_matcher.cc.o" 50
check "grey remap is NEON (rectification.cc)" neon_ok "$camdir/rectification.cc.o" 20
check "no AVX2 / AVX-512 code in the aarch64 build" no_x86

# 5. The x86-64 reference output, then every aarch64 test under qemu (ctest runs them through
#    CMAKE_CROSSCOMPILING_EMULATOR), the digest test comparing with the x86 output.
reference=$arm_build/frontend_x86.txt
if cmake --build "$x86_build" --target tests_arm_frontend_digest_test >/dev/null &&
  FATHOM_FRONTEND_DUMP=$reference "$x86_build/tests/tests_arm_frontend_digest_test" \
    --gtest_filter='*SameOutputTwice*' >/dev/null; then
  export FATHOM_FRONTEND_REFERENCE=$reference
else
  echo "test-arm: FAIL the x86-64 reference output ($x86_build)"
  failed=$((failed + 1))
fi
export FATHOM_FRONTEND_DUMP=$arm_build/frontend_aarch64.txt
rm -f "$FATHOM_FRONTEND_DUMP.against"
log=$arm_build/ctest.log
ctest --test-dir "$arm_build" --output-on-failure --no-tests=error -j "${JOBS:-2}" 2>&1 |
  tee "$log"
sed 's/^/test-arm: x86-64 vs aarch64 /' "$FATHOM_FRONTEND_DUMP.against" 2>/dev/null
ctest_passed=$(grep -cE '^ *[0-9]+/[0-9]+ Test +#[0-9]+: .* Passed' "$log")
ctest_failed=$(grep -cE '^ *[0-9]+/[0-9]+ Test +#[0-9]+: .*(\*\*\*|Failed|Timeout|Exception)' "$log")
ctest_skipped=$(grep -cE '^ *[0-9]+/[0-9]+ Test +#[0-9]+: .* Skipped' "$log")
passed=$((passed + ctest_passed))
failed=$((failed + ctest_failed))
if ((ctest_passed + ctest_failed + ctest_skipped == 0)); then
  failed=$((failed + 1))
fi

echo "test-arm: $passed passed, $failed failed, $ctest_skipped skipped"
((failed == 0))
