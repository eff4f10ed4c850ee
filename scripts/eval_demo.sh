#!/usr/bin/env bash
# make eval-demo: simulate the paper's data set, train every engine briefly on it,
# run the evaluation protocol and print the comparison table.
# Usage: scripts/eval_demo.sh [BUILD_DIR]   (environment: DEMO_SPLITS, DEMO_EPOCHS)
set -euo pipefail
build=${1:-build}
bin=$build/bin/wentwrong
out=$build/demo
splits=${DEMO_SPLITS:-3}
epochs=${DEMO_EPOCHS:-60}
mkdir -p "$out"

echo "== simulating the default data set (120 episodes, seed 1) into $out/data"
"$bin" simulate --out "$out/data" --seed 1

echo "== training every engine on it (LSTM for $epochs epochs) into $out/models"
"$bin" train --data "$out/data" --engine all --out "$out/models" --seed 1 \
  --param lstm.epochs="$epochs"

echo "== evaluating: $splits random 80/20 splits, every engine"
"$bin" eval --data "$out/data" --engines all --splits "$splits" \
  --train-fraction 0.8 --seed 1 --out "$out/report" --param lstm.epochs="$epochs"

echo "== report: $out/report/report.md (results.json, heatmaps beside it)"
