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
        soak fuzz test-asan test-faults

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
	@cd $(BUILD) && ctest --output-on-failure --no-tests=error -j $(JOBS)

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

demo: build
	@firmware/app/demo.sh $(BUILD)

format:
	@git ls-files '*.cc' '*.h' | xargs clang-format -i

lint: configure
	@git ls-files '*.cc' | grep -v '_test.cc$$' | xargs clang-tidy -p $(BUILD) --quiet

clean:
	rm -rf $(BUILD)
