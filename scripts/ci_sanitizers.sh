#!/usr/bin/env bash
# The sanitizer part of CI, after `make test` (docs/reliability.md, "CI").
# Steps, in the order given (default: all three, as .ci/run runs them):
#   test-asan  the whole suite under ASan and UBSan (build-asan/)
#   fuzz       every fuzz target for FUZZ_SECONDS (default 60), two at a
#              time (one per core), from build-asan/
#   test-tsan  the whole suite under ThreadSanitizer (build-tsan/)
# Prints each step's wall time and a table of them at the end; the first
# step that fails stops it.
# Usage: scripts/ci_sanitizers.sh [STEP...]   (all: test-asan fuzz test-tsan)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=("$@")
[[ ${#steps[@]} -gt 0 && ${steps[*]} != all ]] || steps=(test-asan fuzz test-tsan)
for step in "${steps[@]}"; do
  case $step in
    test-asan | test-tsan | fuzz) ;;
    *) echo "ci_sanitizers: unknown step '$step' (test-asan, fuzz, test-tsan or all)" >&2
       exit 2 ;;
  esac
done
times=$(mktemp)
trap 'scripts/ci_step.sh "$times" --summary; rm -f "$times"' EXIT
for step in "${steps[@]}"; do
  case $step in
    test-asan) scripts/ci_step.sh "$times" test-asan make test-asan ;;
    fuzz) scripts/ci_step.sh "$times" fuzz make fuzz FUZZ_SECONDS="${FUZZ_SECONDS:-60}" FUZZ_JOBS=2 ;;
    test-tsan) scripts/ci_step.sh "$times" test-tsan make test-tsan ;;
  esac
done
