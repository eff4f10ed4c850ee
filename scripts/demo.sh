#!/usr/bin/env bash
# make demo: starts wentwrongd on the shipped model set (models/), replays
# the sample episodes (data/sample) to it with `wentwrong replay`, which
# prints each episode's truth beside every engine's cause, onset and the
# evidence; then makes the sample's raw sensor streams (the pinned sample
# command of tests/sim/sample_test.cc with --raw, into a temporary folder),
# replays their raw form (`replay --raw`: the server fuses them) and prints
# how often the raw and the fused forms agree (`replay --compare-raw`, in
# process); then stops the server with SIGTERM and checks that it exited 0.
# The server is stopped whatever step fails. (`make eval-demo` is the
# offline demo: simulate, train, evaluate.)
# Usage: scripts/demo.sh [BUILD_DIR]   (environment: DEMO_MODELS, DEMO_DATA)
set -euo pipefail
build=${1:-build}
bin=$build/bin
models=${DEMO_MODELS:-models}
data=${DEMO_DATA:-data/sample}
work=$(mktemp -d "${TMPDIR:-/tmp}/wentwrong-demo.XXXXXX")
ready=$work/ready.json
log=$work/wentwrongd.log
server_pid=""

source "$(dirname "$0")/demo_server.sh"

echo "== starting wentwrongd on $models/ (ports chosen by the system)"
"$bin/wentwrongd" --models "$models" --grpc-address 127.0.0.1:0 \
  --http-address 127.0.0.1:0 --ready-file "$ready" \
  --state-dir "$work/state" >"$log" 2>&1 &
server_pid=$!

echo "== waiting for it to be ready (it writes $ready when it serves)"
demo_wait_ready
echo "== wentwrongd (pid $server_pid) serves gRPC on 127.0.0.1:$grpc_port" \
  "and HTTP on http://127.0.0.1:$http_port (/healthz, /metrics)"

echo "== replaying the episodes of $data: truth beside every engine's verdict"
"$bin/wentwrong" replay --server "127.0.0.1:$grpc_port" "$data"

# The raw form: data/sample's own raw streams are not shipped; the pinned
# command remakes the same episodes with them. Another data set is used
# with its raw/ folder when it has one.
raw_data=""
if [[ "$data" == "data/sample" ]]; then
  echo "== making the raw sensor streams of $data (the pinned sample command with --raw)"
  "$bin/wentwrong" simulate --out "$work/sample" --seed 4 --name sample \
    --episodes-dis 2 --episodes-loc 2 --episodes-tower 3 --unb-fraction 0.67 \
    --safe 1 --safe-scenarios push,pick --raw
  raw_data=$work/sample
elif [[ -d "$data/raw" ]]; then
  raw_data=$data
fi
if [[ -n "$raw_data" ]]; then
  echo "== replaying the raw form (audio, gripper, laser, detections; fused by the server)"
  "$bin/wentwrong" replay --raw --server "127.0.0.1:$grpc_port" "$raw_data"
  echo "== the raw form against the fused form, in process on $models/"
  "$bin/wentwrong" replay --compare-raw --models "$models" "$raw_data"
else
  echo "== $data has no raw/ folder: no raw replay"
fi

echo "== stopping wentwrongd with SIGTERM"
kill -TERM "$server_pid"
status=0
wait "$server_pid" || status=$?
server_pid=""
if [[ $status -ne 0 ]]; then
  echo "wentwrongd exited with status $status; its log:"
  cat "$log"
  exit 1
fi
echo "== wentwrongd drained and exited 0"
