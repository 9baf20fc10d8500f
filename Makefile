# The two set-up commands are `make demo` and `make test`; the rest are for developers.
# Everything builds into build/ with the CMake preset "default", or "ci" (warnings are errors)
# when $CI is set, as in .ci/run; `make PRESET=ci test` gives the CI build anywhere.
PRESET ?= $(if $(CI),ci,default)
BUILD  := build
JOBS   ?= 2

# ccache: rewrite absolute paths under the checkout to relative ones and leave the build folder
# out of the hash, so a fresh clone in another folder (CI) reuses what an earlier build cached.
export CCACHE_BASEDIR  := $(CURDIR)
export CCACHE_NOHASHDIR := 1

.PHONY: all deps configure build test test-arm deb test-install bench demo format lint clean \
        soak fuzz test-asan test-faults bench-photogrammetry

all: build

deps:
	@toolchain/install-deps.sh

$(BUILD)/build.ninja: CMakeLists.txt CMakePresets.json
	@cmake --preset $(PRESET) >/dev/null

configure: deps
	@cmake --preset $(PRESET) >/dev/null

build: configure
	@cmake --build $(BUILD) -j $(JOBS)

test: build
	@cd $(BUILD) && ctest --output-on-failure --no-tests=error -j $(JOBS) -LE faults

# The fault suites too long for make test (ctest label "faults": camera unplugs, slow card,
# signals during map save/load, power loss); tests/e2e/fathomd_faults_*.cc.
test-faults: build
	@cd $(BUILD) && ctest --output-on-failure --no-tests=error -L faults

# The unit suites (tests beside the code) and the fuzz corpus replays built with ASan+UBSan
# (preset asan, build-asan/, Debug; a whole second build: run it niced on a quiet machine).
ASAN_UNITS := '^tests/(e2e|browser|capture|slam|survey|frontend|arm|eval)/'
test-asan: deps
	@cmake --preset asan -DFATHOM_BUILD_BENCHMARKS=OFF >/dev/null
	@cmake --build build-asan -j $(JOBS)
	@cd build-asan && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest --output-on-failure --no-tests=error -j $(JOBS) -E $(ASAN_UNITS) -LE 'faults|fixture'

# libFuzzer harnesses (clang, preset fuzz, build-fuzz/), FUZZ_SECONDS each (tests/fuzz/run.sh).
FUZZ_SECONDS ?= 60
fuzz: deps
	@FUZZ_SECONDS=$(FUZZ_SECONDS) tests/fuzz/run.sh

# The front end cross-built for aarch64 (build-arm/) and its tests run under qemu-aarch64, its
# output compared with this build's (toolchain/test-arm.sh). Not part of `make test`.
test-arm: configure
	@toolchain/test-arm.sh $(BUILD)

# fathom_<version>_amd64.deb in build/packages/ (cmake/FathomInstall.cmake, CPack DEB).
deb: build
	@cd $(BUILD) && cpack -G DEB

# The package installed into a clean Debian 12 root, run there, upgraded and purged
# (toolchain/test-install.sh, as root; several minutes). Not part of `make test`.
test-install: deb
	@toolchain/test-install.sh $(BUILD)

# fathomd on the virtual rig for HOURS hours, driven as a surveyor would, its RSS/fds/threads/
# latency curve in build/soak/run/curve.csv; fails on growth (tests/soak/soak_main.cc).
HOURS ?= 0.05
soak: configure
	@tests/soak/run.sh $(BUILD) $(HOURS)

bench: build
	@tests/bench/run.sh $(BUILD)

# The photogrammetric result (tests/survey/photogrammetry_bench.cc, tens of minutes): smart against
# timed 1 Hz capture on rendered facade, seabed and tunnel walks, through COLMAP. Not in make test.
PHOTOGRAMMETRY_FRAMES ?= 600
bench-photogrammetry: build
	@$(BUILD)/bin/photogrammetry_bench $(BUILD)/bin/fathom $(BUILD)/bench/photogrammetry \
	  $(PHOTOGRAMMETRY_FRAMES)

demo: build
	@firmware/app/demo.sh $(BUILD)

format:
	@git ls-files '*.cc' '*.h' | xargs clang-format -i

lint: configure
	@git ls-files '*.cc' | grep -v '_test.cc$$' | xargs clang-tidy -p $(BUILD) --quiet

clean:
	rm -rf $(BUILD)
