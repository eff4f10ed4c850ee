# The README's entry points. `make demo` and `make test` each install what
# they need (scripts/install-deps.sh), build into build/ and say what they do.
BUILD ?= build
CMAKE_FLAGS ?=
JOBS ?= $(shell nproc)
SOURCES := $(shell git ls-files '*.cc' '*.h' 2>/dev/null)

.PHONY: all deps configure build test test-asan test-tsan fuzz demo eval-demo models format check-format bench clean

all: build

deps:
	@scripts/install-deps.sh

configure: deps
	@echo "== configuring $(BUILD)/ (Ninja, ccache)"
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_CXX_COMPILER_LAUNCHER=ccache $(CMAKE_FLAGS) >/dev/null

build: configure
	@echo "== building into $(BUILD)/ (binaries in $(BUILD)/bin/)"
	@cmake --build $(BUILD) -j $(JOBS)

test: build check-format
	@echo "== running the tests"
	@ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# The whole suite under AddressSanitizer and UndefinedBehaviorSanitizer, in
# build-asan/. (-Werror off: GCC 12 warns falsely inside Eigen there.)
test-asan: deps
	@echo "== building into build-asan/ with AddressSanitizer and UBSan"
	@cmake -S . -B build-asan -G Ninja -DCMAKE_CXX_COMPILER_LAUNCHER=ccache \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWENTWRONG_SANITIZE=ON \
	  -DWENTWRONG_WERROR=OFF $(CMAKE_FLAGS) >/dev/null
	@cmake --build build-asan -j $(JOBS)
	@echo "== running the tests under the sanitizers"
	@UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
	  ctest --test-dir build-asan --output-on-failure -j $(JOBS)

# The concurrency of sessions, the model registry and the metrics under
# ThreadSanitizer, in build-tsan/ (RelWithDebInfo; -Werror off as for
# test-asan): threads sharing one model set, reloads while sessions start,
# scrapes while they run, dashboard watchers reading while sessions step.
# The gRPC server tests are left out: Debian's gRPC
# is not built with ThreadSanitizer, which then cannot see how gRPC orders a
# reactor's reactions and reports races that are not there
# (docs/service.md, "Threads").
TSAN_TESTS := concurrency_test session_test identify_test serving_models_test episode_feed_test
TSAN_SUITES := ConcurrencyTest|SessionTest|SessionCreateTest|GenericSessionTest|IdentifyTest|RunIdentifyTest|ExpandIdentifyRequestTest|ServingModelSetTest|ModelRegistryTest|Each/ObservationRefusalTest|EpisodeFeedTest
test-tsan: deps
	@echo "== building the concurrency tests into build-tsan/ with ThreadSanitizer"
	@cmake -S . -B build-tsan -G Ninja -DCMAKE_CXX_COMPILER_LAUNCHER=ccache \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWENTWRONG_TSAN=ON \
	  -DWENTWRONG_WERROR=OFF $(CMAKE_FLAGS) >/dev/null
	@cmake --build build-tsan -j $(JOBS) --target $(TSAN_TESTS)
	@echo "== running them under ThreadSanitizer"
	@TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" \
	  ctest --test-dir build-tsan --output-on-failure -j $(JOBS) \
	  -R '^($(TSAN_SUITES))\.'

# The libFuzzer targets (fuzz/, docs/reliability.md) in build-fuzz/ with
# clang, AddressSanitizer and UBSan, each run for FUZZ_SECONDS on seed
# corpora made from the sample data; prints each one's figures.
FUZZ_SECONDS ?= 60
fuzz: deps
	@scripts/install-deps.sh --fuzz
	@echo "== building the fuzz targets into build-fuzz/ with clang"
	@CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja \
	  -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_CXX_COMPILER_LAUNCHER=ccache \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWENTWRONG_FUZZ=ON \
	  -DWENTWRONG_WERROR=OFF $(CMAKE_FLAGS) >/dev/null
	@cmake --build build-fuzz -j $(JOBS) --target fuzz_targets wentwrong
	@echo "== running each fuzz target for $(FUZZ_SECONDS) s"
	@scripts/fuzz.sh build-fuzz $(FUZZ_SECONDS)

# Starts wentwrongd on models/, replays data/sample to it and stops it.
demo: build
	@scripts/demo.sh $(BUILD)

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
