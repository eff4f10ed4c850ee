#!/usr/bin/env bash
# make bench: runs every benchmark under bench/ with settings that finish in
# a few minutes and prints their figures (docs/performance.md explains them
# and gives the longer runs behind its tables).
# Usage: scripts/bench.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build}
bin=$build/bin
data=$build/bench-data

echo "== simulating the default data set (seed 1) into $data for the data benchmarks"
"$bin/wentwrong" simulate --out "$data" --seed 1

echo "== LSTM training and inference (synthetic, 96 episodes, input 40, hidden 64)"
"$bin/lstm_train_bench" --epochs 10

echo "== LSTM on one 80/20 split of the default data set"
"$bin/lstm_data_bench" --data "$data"

echo "== CRF objective-and-gradient pass and AROW epoch"
WENTWRONG_BENCH_DATA=$data "$bin/crf_objective_bench" --repeats 30 --epochs 20

echo "== serving cost per step: every engine of models/default, a session step, End"
"$bin/engine_step_bench" --models models --data data/sample --repeats 50

echo "== serving against the transport: stream_echo_server and wentwrongd under the same load"
scripts/bench_serving.sh "$build"
