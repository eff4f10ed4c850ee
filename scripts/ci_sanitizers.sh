#!/usr/bin/env bash
# The sanitizer part of CI, after `make test` (docs/reliability.md, "CI"):
# the whole suite under ASan and UBSan, every fuzz target for FUZZ_SECONDS
# (default 60) two at a time (one per core) from the same build, and the
# whole suite under ThreadSanitizer. Prints each step's wall time and a
# table of them at the end; the first step that fails stops it.
# Usage: scripts/ci_sanitizers.sh
set -euo pipefail
cd "$(dirname "$0")/.."
times=$(mktemp)
trap 'scripts/ci_step.sh "$times" --summary; rm -f "$times"' EXIT
scripts/ci_step.sh "$times" test-asan make test-asan
scripts/ci_step.sh "$times" fuzz make fuzz FUZZ_SECONDS="${FUZZ_SECONDS:-60}" FUZZ_JOBS=2
scripts/ci_step.sh "$times" test-tsan make test-tsan
