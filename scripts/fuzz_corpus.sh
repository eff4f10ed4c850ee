#!/usr/bin/env bash
# Makes the fuzz targets' seed corpora (fuzz/, docs/reliability.md) from the
# sample data: the pinned command of data/sample (tests/sim/sample_test.cc)
# with --raw, so the seeds hold its raw streams too, and the newest version
# of models/default. Writes OUT/<target>/ (replacing what was there).
# Usage: scripts/fuzz_corpus.sh BUILD OUT   (BUILD has bin/wentwrong and
# fuzz/fuzz_corpus: make fuzz builds them)
set -euo pipefail
build=${1:?usage: scripts/fuzz_corpus.sh BUILD OUT}
out=${2:?usage: scripts/fuzz_corpus.sh BUILD OUT}
cd "$(dirname "$0")/.."

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/bin/wentwrong" simulate --out "$work/sample" --seed 4 --name sample \
  --episodes-dis 2 --episodes-loc 2 --episodes-tower 3 --unb-fraction 0.67 \
  --safe 1 --safe-scenarios push,pick --raw >/dev/null
models=$(ls -d models/default/*/ | sort | tail -n 1)
rm -rf "$out"
"$build/fuzz/fuzz_corpus" "$work/sample" "$models" "$out"
