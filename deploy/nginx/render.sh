#!/usr/bin/env sh
# Writes PREFIX/nginx.conf from nginx.conf.template (beside this script)
# and makes the folder tmp in PREFIX for nginx's temporary files. Then run
# `nginx -p PREFIX -c PREFIX/nginx.conf`.
# Usage: render.sh PREFIX GRPC_PORT HTTP_PORT "HOST:GRPC_PORT[,...]" "HOST:HTTP_PORT[,...]"
# Only these placeholders are replaced; nginx's own $variables stay.
set -eu
if [ $# -ne 5 ]; then
  echo "usage: render.sh PREFIX GRPC_PORT HTTP_PORT GRPC_SERVERS HTTP_SERVERS" >&2
  echo "  (servers: host:port, comma-separated)" >&2
  exit 2
fi
servers() {
  out=""
  for s in $(echo "$1" | tr ',' ' '); do out="$out server $s;"; done
  echo "$out"
}
mkdir -p "$1/tmp"
# shellcheck disable=SC2016 # envsubst's list of variables, not expanded
NGINX_GRPC_PORT=$2 NGINX_HTTP_PORT=$3 \
NGINX_GRPC_SERVERS=$(servers "$4") NGINX_HTTP_SERVERS=$(servers "$5") \
  envsubst '${NGINX_GRPC_PORT} ${NGINX_HTTP_PORT} ${NGINX_GRPC_SERVERS} ${NGINX_HTTP_SERVERS}' \
  <"$(dirname "$0")/nginx.conf.template" >"$1/nginx.conf"
