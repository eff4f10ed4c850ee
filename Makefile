# The README's entry points. `make demo` and `make test` each install what
# they need (scripts/install-deps.sh), build into build/ and say what they do.
BUILD ?= build
CMAKE_FLAGS ?=
JOBS ?= $(shell nproc)
SOURCES := $(shell git ls-files '*.cc' '*.h' 2>/dev/null)
# ccache hashes the paths under this checkout relative to it, and not the
# build folder of a compile with debug information (the sanitizer builds),
# so that another clone of the project (CI's, a second worktree) reuses the
# compiles made in this one.
export CCACHE_BASEDIR := $(CURDIR)
export CCACHE_NOHASHDIR := 1

.PHONY: all deps configure build test test-fresh image container-test asan-build test-asan test-tsan fuzz demo demo-loop eval-demo models format check-format bench clean

all: build

deps:
	@scripts/install-deps.sh

configure: deps
	@echo "== configuring $(BUILD)/ (Ninja, ccache)"
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_CXX_COMPILER_LAUNCHER=ccache $(CMAKE_FLAGS) >/dev/null

# TARGETS: only these (default: all). Through make rather than a bare
# `cmake --build`, so that the compiles get CCACHE_BASEDIR above and share
# the cache with every other checkout's.
TARGETS ?=
build: configure
	@echo "== building into $(BUILD)/ (binaries in $(BUILD)/bin/)"
	@cmake --build $(BUILD) -j $(JOBS) $(if $(TARGETS),--target $(TARGETS))

test: build check-format
	@echo "== running the tests"
	@ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# `make test` and then `make demo` on a fresh Debian bookworm root
# (debootstrap, cached in ~/.cache/wentwrong/), in a clone of HEAD, as root
# in a chroot, with this machine's compile cache; prints what it installed
# and each step's time (scripts/test_fresh.sh). FRESH_SCOPE=ci is the
# lighter scope: the install, its --check, the build of what the tests of
# the installed tools run, the format check, those tests (ctest -R) and the
# demo; FRESH_SCOPE=install the install and its check. Run the full scope
# before any change to scripts/install-deps.sh (docs/reliability.md, "A
# fresh machine", also says why CI runs neither).
FRESH_SCOPE ?= full
test-fresh:
	@scripts/test_fresh.sh --scope $(FRESH_SCOPE)

# The container image (docs/deployment.md, "Building and testing the
# image"): podman, or docker when that is what the machine has
# (scripts/container-engine.sh), on a local debian:bookworm when no
# registry has one (scripts/container-base.sh). Without a compile cache:
# about 47 minutes from nothing on a loaded shared 2-core machine, 26 when
# only the sources changed (the dependency layer is reused). IMAGE_ARCH:
# the binaries' -march (default the Dockerfile's x86-64-v2).
IMAGE_ARCH ?=
image:
	@scripts/install-deps.sh --containers
	@scripts/image.sh $(if $(IMAGE_ARCH),--arch $(IMAGE_ARCH))

# The image run for real (tests/deploy/image_test.py): read-only root, its
# own user, health check, /readyz, the sample replayed through the
# published port from this build's wentwrong, /metrics, WENTWRONG_<FLAG>
# variables, SIGTERM's drain, no extra CA certificate in it. Builds the
# image first; the ctest entry (deploy_image_test) skips when no image of
# this tree is built.
container-test: image
	@$(MAKE) --no-print-directory build TARGETS="wentwrongd wentwrong"
	@WENTWRONG_IMAGE_TEST=required DEPLOY_TEST_BUILD_DIR=$(abspath $(BUILD)) \
	  /usr/bin/python3 tests/deploy/image_test.py -v

# The sanitizer builds (docs/reliability.md, "Sanitizers"): clang 14, -O1,
# line tables only, the benchmarks left out. build-asan/ is one build for
# two uses: AddressSanitizer and UBSan over every target, which also carry
# libFuzzer's instrumentation, so `make test-asan` runs the whole suite in it
# and `make fuzz` the fuzz targets of fuzz/ from the same objects.
# SAN_TIMEOUT is ctest's limit for one test (the release default is 1,500 s).
SAN_CMAKE = cmake -S . -G Ninja -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_BUILD_TYPE=RelWithDebInfo
SAN_TIMEOUT ?= 600
SAN_ENV = UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 \
  LSAN_OPTIONS=suppressions=$(CURDIR)/scripts/lsan.supp:print_suppressions=0

asan-build: deps
	@scripts/install-deps.sh --fuzz
	@echo "== building into build-asan/ with clang, ASan, UBSan and libFuzzer's instrumentation"
	@$(SAN_CMAKE) -B build-asan -DWENTWRONG_FUZZ=ON $(CMAKE_FLAGS) >/dev/null
	@nice cmake --build build-asan -j $(JOBS)

test-asan: asan-build
	@echo "== running every test under ASan and UBSan"
	@$(SAN_ENV) ctest --test-dir build-asan --output-on-failure -j $(JOBS) \
	  --timeout $(SAN_TIMEOUT)

# The whole suite under ThreadSanitizer in build-tsan/ (clang, as above).
# Debian's gRPC, protobuf and Abseil are not built with it, so TSan cannot
# see how gRPC orders the reactions of a reactor across its threads; the
# reports that come only from that are suppressed by scripts/tsan.supp, each
# entry with its reason. Left out by name (TSAN_EXCLUDE, with the reason in
# docs/reliability.md, "ThreadSanitizer"):
TSAN_EXCLUDE ?=
TSAN_ENV = TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 \
  suppressions=$(CURDIR)/scripts/tsan.supp"
test-tsan: deps
	@scripts/install-deps.sh --fuzz
	@echo "== building into build-tsan/ with clang and ThreadSanitizer"
	@$(SAN_CMAKE) -B build-tsan -DWENTWRONG_TSAN=ON $(CMAKE_FLAGS) >/dev/null
	@nice cmake --build build-tsan -j $(JOBS)
	@echo "== running every test under ThreadSanitizer"
	@$(TSAN_ENV) ctest --test-dir build-tsan --output-on-failure -j $(JOBS) \
	  --timeout $(SAN_TIMEOUT) $(if $(TSAN_EXCLUDE),-E '$(TSAN_EXCLUDE)')

# The libFuzzer targets (fuzz/, docs/reliability.md) from build-asan/, each
# run for FUZZ_SECONDS on seed corpora made from the sample data,
# FUZZ_JOBS at a time; prints each one's figures.
FUZZ_SECONDS ?= 60
FUZZ_JOBS ?= 1
fuzz: deps
	@scripts/install-deps.sh --fuzz
	@echo "== building the fuzz targets into build-asan/ with clang"
	@$(SAN_CMAKE) -B build-asan -DWENTWRONG_FUZZ=ON $(CMAKE_FLAGS) >/dev/null
	@nice cmake --build build-asan -j $(JOBS) --target fuzz_targets wentwrong
	@echo "== running each fuzz target for $(FUZZ_SECONDS) s, $(FUZZ_JOBS) at a time"
	@FUZZ_JOBS=$(FUZZ_JOBS) scripts/fuzz.sh build-asan $(FUZZ_SECONDS)

# Starts wentwrongd on models/, replays data/sample to it and stops it.
demo: build
	@scripts/demo.sh $(BUILD)

# The learning loop: a cause the served models do not know, feedback,
# wentwrong promote, a reload, the cause identified (docs/store.md, "The
# loop"; about half a minute).
demo-loop: build
	@scripts/demo_loop.sh $(BUILD)

# The offline demo: simulate, train briefly, evaluate, print the table.
eval-demo: build
	@scripts/eval_demo.sh $(BUILD)

# Remakes models/default/<version>/ (about a minute); commit the result.
models: build
	@scripts/make_models.sh $(BUILD)

bench: build
	@scripts/bench.sh $(BUILD)

format:
	@clang-format -i $(SOURCES)

check-format: deps
	@echo "== checking clang-format on $(words $(SOURCES)) files"
	@clang-format --dry-run -Werror $(SOURCES)

clean:
	rm -rf $(BUILD)
