#!/usr/bin/env bash
# make demo-loop: the learning loop end to end (docs/store.md, "The loop").
#  1. a small served model set: every engine and the detector trained on a
#     small simulated set (seed 2) with few epochs (the --param flags below),
#     so that the loop takes seconds, not the minutes of `make models`;
#  2. wentwrongd on it with an episode store (SQLite under a temporary
#     folder, or DEMO_LOOP_STORE, e.g. a postgresql:// URL);
#  3. a replay of simulated episodes of SLIP, a cause the served set does not
#     know (wentwrong simulate --episodes-slip), and a few of the known
#     causes: SLIP comes out UNKNOWN or wrong;
#  4. an operator's feedback on every one of them (POST
#     /v1/history/{id}/feedback: the true cause and onset), SLIP a new cause;
#  5. wentwrong promote: retrain on the served set's data plus the labelled
#     episodes, compare on the held-out ones, write the new version;
#  6. SIGHUP: wentwrongd reloads it (new sessions only);
#  7. a replay of fresh SLIP episodes (another seed): now identified as SLIP;
#  8. the gate: promote with crippled training (one epoch, iteration or
#     tree) makes a worse candidate, which it refuses (exit 3, no version).
# Each step prints its figures; the script exits 1 unless the fresh SLIP
# episodes come out SLIP in at least DEMO_LOOP_MIN_AFTER percent (default
# 60) of them, and no more than half of the first ones did.
# Usage: scripts/demo_loop.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build}
bin=$(cd "$build/bin" && pwd)
min_after=${DEMO_LOOP_MIN_AFTER:-60}
work=$(mktemp -d "${TMPDIR:-/tmp}/wentwrong-loop.XXXXXX")
store=${DEMO_LOOP_STORE:-sqlite:$work/state/episodes.db}
ready=$work/ready.json
log=$work/wentwrongd.log
server_pid=""

source "$(dirname "$0")/demo_server.sh"

# Training small enough for seconds on two cores; promote keeps these
# parameters (they are in the served bundles).
params=(--param lstm.epochs=60 --param lstm.hidden=16
  --param crf-arow.epochs=20 --param crf-lbfgs.max_iterations=100
  --param forest.trees=30)

# score ANSWERS MANIFEST CAUSE: "right/total" of the episodes of CAUSE in
# MANIFEST whose answer at End in ANSWERS (replay --answers-out) is CAUSE,
# then how the others were answered.
score() {
  awk -v want="$3" '
    FNR == NR {
      if (match($0, /"id":"[^"]*"/)) id = substr($0, RSTART + 6, RLENGTH - 7)
      if (match($0, /"cause":"[^"]*"/)) truth[id] = substr($0, RSTART + 9, RLENGTH - 10)
      next
    }
    /"trigger":"end"/ {
      match($0, /"episode":"[^"]*"/); id = substr($0, RSTART + 11, RLENGTH - 12)
      match($0, /"cause":"[^"]*"/); answer[id] = substr($0, RSTART + 9, RLENGTH - 10)
    }
    END {
      for (id in truth) {
        if (truth[id] != want) continue
        total++
        a = (id in answer) ? answer[id] : "none"
        if (a == want) right++; else seen[a]++
      }
      printf "%d/%d", right, total
      sep = " (the others: "
      for (a in seen) { printf "%s%s %d", sep, a, seen[a]; sep = ", " }
      if (sep != " (the others: ") printf ")"
      printf "\n"
    }' "$2" "$1"
}

echo "== 1. the served model set: every engine and the detector, trained small"
"$bin/wentwrong" simulate --out "$work/base" --seed 2 --episodes-dis 9 \
  --episodes-loc 9 --episodes-tower 9 --safe 3
"$bin/wentwrong" train --data "$work/base" --engine all --detector --seed 1 \
  "${params[@]}" --out "$work/models" --name default 2>/dev/null
served=$(ls "$work/models/default")

echo "== 2. wentwrongd on $work/models (version $served), recording into the store"
"$bin/wentwrongd" --models "$work/models" --grpc-address 127.0.0.1:0 \
  --http-address 127.0.0.1:0 --ready-file "$ready" \
  --state-dir "$work/state" --store "$store" >"$log" 2>&1 &
server_pid=$!
demo_wait_ready
grpc=127.0.0.1:$grpc_port
http=127.0.0.1:$http_port
echo "   gRPC $grpc, HTTP http://$http"

echo "== 3. replay: 16 SLIP episodes (unknown to the served set) and 6 of known causes"
"$bin/wentwrong" simulate --out "$work/first" --seed 11 --episodes-dis 2 \
  --episodes-loc 2 --episodes-tower 2 --unb-fraction 1 --episodes-slip 16
"$bin/wentwrong" replay --server "$grpc" --robot-id arm-1 --site lab \
  --answers-out "$work/first.jsonl" "$work/first" >"$work/first.txt"
before=$(score "$work/first.jsonl" "$work/first/manifest.jsonl" SLIP)
echo "   SLIP identified as SLIP: $before"
for c in LOC DIS UNB; do
  echo "   $c identified as $c: $(score "$work/first.jsonl" "$work/first/manifest.jsonl" $c)"
done

echo "== 4. feedback: an operator labels each of them with its true cause and onset"
labelled=0
while read -r line; do
  id=$(sed -n 's/.*"id":"\([^"]*\)".*/\1/p' <<<"$line")
  cause=$(sed -n 's/.*"cause":"\([^"]*\)".*/\1/p' <<<"$line")
  onset=$(sed -n 's/.*"onset_t":\([0-9.]*\).*/\1/p' <<<"$line")
  curl -sf -X POST -H 'Content-Type: application/json' \
    -d "{\"cause\":\"$cause\",\"onset_seconds\":${onset:-0},\"note\":\"demo-loop\"}" \
    "http://$http/v1/history/$id/feedback" >/dev/null
  labelled=$((labelled + 1))
done <"$work/first/manifest.jsonl"
echo "   $labelled episodes labelled; waiting: $(curl -sf "http://$http/v1/history?labelled=false" | grep -o '"recordId"' | wc -l) unlabelled"

echo "== 5. wentwrong promote"
# The training data: the folder the served version's MANIFEST records.
"$bin/wentwrong" promote --store "$store" --models "$work/models" \
  --model-set default 2>/dev/null ||
  { echo "promote did not promote (exit $?)"; exit 1; }
promoted=$(ls "$work/models/default" | tail -1)
[[ "$promoted" != "$served" ]] || { echo "no new version"; exit 1; }

echo "== 6. SIGHUP: wentwrongd reloads (new sessions only)"
kill -HUP "$server_pid"
for _ in $(seq 300); do
  curl -sf "http://$http/v1/models" | grep -q "$promoted" && break
  sleep 0.1
done
curl -sf "http://$http/v1/models" | grep -q "$promoted" ||
  { echo "wentwrongd did not load $promoted"; exit 1; }
echo "   serving default version $promoted"

echo "== 7. replay: 10 fresh SLIP episodes (another seed)"
"$bin/wentwrong" simulate --out "$work/fresh" --seed 12 --episodes-dis 0 \
  --episodes-loc 0 --episodes-tower 0 --episodes-slip 10
"$bin/wentwrong" replay --server "$grpc" --robot-id arm-1 --site lab \
  --answers-out "$work/fresh.jsonl" "$work/fresh" >"$work/fresh.txt"
after=$(score "$work/fresh.jsonl" "$work/fresh/manifest.jsonl" SLIP)
echo "   SLIP identified as SLIP: $after"

echo "== 8. the gate: a candidate trained with one epoch, iteration or tree is worse and is not written"
status=0
"$bin/wentwrong" promote --store "$store" --models "$work/models" \
  --model-set default --param lstm.epochs=1 --param crf-arow.epochs=1 \
  --param crf-lbfgs.max_iterations=1 --param forest.trees=1 \
  --param forest.max_depth=1 >"$work/gate.txt" 2>&1 || status=$?
grep -E "^== (served|candidate|not promoted|promoted)" "$work/gate.txt" || true
[[ $status -eq 3 && "$(ls "$work/models/default" | tail -1)" == "$promoted" ]] ||
  { echo "the worse candidate was not refused (exit $status)"; exit 1; }

kill -TERM "$server_pid"
wait "$server_pid" || { server_pid=""; echo "wentwrongd did not exit 0"; exit 1; }
server_pid=""
echo "== the loop: SLIP identified as SLIP before $before; after promotion $after"
b=${before%%/*}; bt=${before#*/}; bt=${bt%% *}
a=${after%%/*}; at=${after#*/}; at=${at%% *}
if (( b * 2 > bt )) || (( a * 100 < min_after * at )); then
  echo "== the loop did not teach the new cause"
  exit 1
fi
