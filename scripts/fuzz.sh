#!/usr/bin/env bash
# Runs every fuzz target of BUILD (configured with WENTWRONG_FUZZ=ON, built)
# for SECONDS each on the seed corpora (scripts/fuzz_corpus.sh) and prints
# each one's executions, exec/s, coverage and whether it found anything.
# New inputs go to BUILD/fuzz-work/<target>/ (kept between runs), crashes
# and their inputs to BUILD/fuzz-artifacts/ and each log to
# BUILD/fuzz-logs/<target>.log. Exits 1 if any target found a crash, a
# leak, a timeout or a sanitizer report. FUZZ_JOBS targets run at a time
# (default 1; each target is one process on one core).
# Usage: scripts/fuzz.sh BUILD [SECONDS] [TARGET...]   (default 60, all)
set -euo pipefail
build=${1:?usage: scripts/fuzz.sh BUILD [SECONDS] [TARGET...]}
seconds=${2:-60}
shift $(( $# >= 2 ? 2 : 1 ))
targets=("$@")
if [[ ${#targets[@]} -eq 0 ]]; then
  targets=(session_fuzz jsonl_step_fuzz raw_stream_fuzz csv_import_fuzz
           bundle_fuzz identify_json_fuzz)
fi
cd "$(dirname "$0")/.."
build=$(cd "$build" && pwd)
export WENTWRONG_SOURCE_DIR=$PWD
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=0}

echo "== making the seed corpora in $build/fuzz-corpus/"
scripts/fuzz_corpus.sh "$build" "$build/fuzz-corpus"
mkdir -p "$build/fuzz-artifacts" "$build/fuzz-logs"
jobs=${FUZZ_JOBS:-1}
results=$(mktemp -d)
trap 'rm -rf "$results"' EXIT

# run_one TARGET: runs it and writes its row of the table to $results/TARGET
# (and $results/TARGET.failed if it found something).
run_one() {
  local t=$1
  local seeds=$build/fuzz-corpus/${t%_fuzz}
  mkdir -p "$build/fuzz-work/$t" "$seeds"
  local log=$build/fuzz-logs/$t.log
  local status=0
  local started=$SECONDS
  "$build/fuzz/$t" -max_total_time="$seconds" -timeout=10 -print_final_stats=1 \
    -artifact_prefix="$build/fuzz-artifacts/$t-" \
    "$build/fuzz-work/$t" "$seeds" >"$log" 2>&1 || status=$?
  local last execs rate cov ft elapsed result
  last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  elapsed=$((SECONDS - started))
  result=ok
  if [[ $status -ne 0 ]]; then
    result="FOUND (exit $status; $log)"
    touch "$results/$t.failed"
  fi
  printf '%-20s %8s %10s %8s %7s %7s %s\n' "$t" "$elapsed" "${execs:-?}" \
    "${rate:-?}" "${cov:-?}" "${ft:-?}" "$result" >"$results/$t"
}

running=0
for t in "${targets[@]}"; do
  if [[ $running -ge $jobs ]]; then
    wait -n || true
    running=$((running - 1))
  fi
  run_one "$t" &
  running=$((running + 1))
done
wait
printf '%-20s %8s %10s %8s %7s %7s %s\n' target seconds execs exec/s cov ft result
failed=()
for t in "${targets[@]}"; do
  cat "$results/$t"
  if [[ -e $results/$t.failed ]]; then failed+=("$t"); fi
done
if [[ ${#failed[@]} -gt 0 ]]; then
  echo "fuzz: ${failed[*]} found something; see $build/fuzz-artifacts/ and the logs" >&2
  exit 1
fi
