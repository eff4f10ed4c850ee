#!/usr/bin/env bash
# One step of CI (.ci/run): runs COMMAND, then prints and appends to
# TIMES a line "NAME SECONDS EXIT" (the wall time the step took and its exit
# code), and exits with the command's code. With --summary, prints TIMES as
# a table with the total and exits 0.
# Usage: scripts/ci_step.sh TIMES NAME COMMAND...
#        scripts/ci_step.sh TIMES --summary
set -uo pipefail
times=${1:?usage: scripts/ci_step.sh TIMES NAME COMMAND... | TIMES --summary}
name=${2:?usage: scripts/ci_step.sh TIMES NAME COMMAND... | TIMES --summary}
shift 2

if [[ $name == --summary ]]; then
  echo "== CI steps (wall seconds)"
  total=0
  while read -r step seconds code; do
    printf '%-12s %6s s  exit %s\n' "$step" "$seconds" "$code"
    total=$((total + seconds))
  done <"$times"
  printf '%-12s %6s s\n' total "$total"
  exit 0
fi
[[ $# -gt 0 ]] || { echo "ci_step: no command for step $name" >&2; exit 2; }

echo "== CI step $name: $*"
started=$(date +%s)
"$@"
code=$?
seconds=$(($(date +%s) - started))
echo "$name $seconds $code" >>"$times"
echo "== CI step $name took $seconds s (exit $code)"
exit "$code"
