#!/usr/bin/env bash
# The container's entrypoint: starts wentwrongd with a flag for every
# WENTWRONG_<FLAG> variable set (WENTWRONG_MAX_SESSIONS=500 gives
# --max-sessions=500), then the container's arguments, which come last and
# so win over a variable for the same flag. The flags are read from
# `wentwrongd --help`, so every flag has its variable. A WENTWRONG_ variable
# that names no flag is refused (exit 2, naming it) rather than ignored.
# WENTWRONGD_BIN names the binary (default /usr/local/bin/wentwrongd).
set -euo pipefail

bin=${WENTWRONGD_BIN:-/usr/local/bin/wentwrongd}
help=$("$bin" --help)
flags=$(sed -n 's/^  --\([a-z0-9-]*\) .*/\1/p' <<<"$help")
if [[ -z "$flags" ]]; then
  echo "entrypoint: no flags found in $bin --help" >&2
  exit 2
fi

declare -A known=()
args=()
for flag in $flags; do
  var=WENTWRONG_$(tr 'a-z-' 'A-Z_' <<<"$flag")
  known[$var]=1
  if [[ -n "${!var+set}" ]]; then args+=("--$flag=${!var}"); fi
done
for var in $(compgen -e); do
  if [[ $var == WENTWRONG_* && -z "${known[$var]+set}" ]]; then
    echo "entrypoint: $var names no wentwrongd flag (variables:" \
      "$(printf '%s ' "${!known[@]}" | tr ' ' '\n' | sort | tr '\n' ' '))" >&2
    exit 2
  fi
done
exec "$bin" "${args[@]}" "$@"
