#!/usr/bin/env bash
# The container's HEALTHCHECK: exit 0 when wentwrongd answers GET /healthz
# on the port of WENTWRONG_HEALTH_ADDRESS (the probes' own port) when set,
# else of WENTWRONG_HTTP_ADDRESS (default 8080), within 2 seconds, else 1.
# /healthz says the process runs; /readyz, whether it takes sessions, is for
# load balancers (deploy/k8s).
set -euo pipefail
address=${WENTWRONG_HEALTH_ADDRESS:-${WENTWRONG_HTTP_ADDRESS:-0.0.0.0:8080}}
port=${address##*:}
exec curl --fail --silent --show-error --max-time 2 --output /dev/null \
  "http://127.0.0.1:$port/healthz"
