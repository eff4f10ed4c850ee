#!/usr/bin/env bash
# make models: remakes the shipped model set models/default/<version>/ from
# the default simulated data set (wentwrong simulate --seed 1): every engine
# (the forest included), each with the parameters --tune chooses by inner
# validation on the episodes (3 folds, docs/evaluation.md) and its consensus
# weight, the anomaly detector and the sound classifier (200 synthesised
# audio scenes), seed 1. TUNE_BUDGET (seconds, default 60) bounds each
# engine's grid points other than its defaults.
# The new version is trained aside and replaces the old
# one only when training succeeded, so models/default holds one version.
# Usage: scripts/make_models.sh [BUILD_DIR] [MODELS_DIR]
set -euo pipefail
build=${1:-build}
models=${2:-models}
bin=$build/bin/wentwrong
data=$build/models-data
staging=$build/models-staging

# The paper's 120 episodes hold safe steps before every anomaly but no
# fully safe push or pick episode; a served robot mostly succeeds, so the
# shipped models also learn from 10 purely safe episodes per scenario.
echo "== simulating the default data set (120 episodes) plus 10 safe episodes per scenario, seed 1, into $data"
rm -rf "$data"
"$bin" simulate --out "$data" --seed 1 --safe 10

echo "== training every engine (tuned), the detector and the sound classifier into $staging"
rm -rf "$staging"
start=$(date +%s)
"$bin" train --data "$data" --engine all --detector --sound --seed 1 \
  --tune --tune-budget "${TUNE_BUDGET:-60}" --out "$staging" --name default
echo "== trained in $(( $(date +%s) - start )) s"

version=$(ls "$staging/default")
echo "== replacing $models/default with version $version"
mkdir -p "$models"
rm -rf "$models/default"
mv "$staging/default" "$models/default"
rm -rf "$staging"
ls -l "$models/default/$version"
