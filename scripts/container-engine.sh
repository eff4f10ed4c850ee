#!/usr/bin/env bash
# Prints the container engine command that make image, make container-test
# and scripts/container-base.sh use, as words on one line, and exits 0; or
# says why none can run here (on stderr) and exits 1.
#
# $WENTWRONG_ENGINE when set (a command line, e.g. "docker" or
# "podman --runtime crun"); else Debian's podman (with runc when it is
# installed: crun, podman's default, refuses a hybrid cgroup layout, as on
# our shared machines), else docker when its daemon answers (a docker
# client without a daemon is not an engine). scripts/install-deps.sh
# --containers installs podman and runc.
# Usage: scripts/container-engine.sh [--limits]
#   --limits  print the resource limit flags for build and run instead:
#             $WENTWRONG_ENGINE_LIMITS when set, else
#             "--ulimit nofile=10000:10000 --ulimit nproc=10000:10000"
#             (podman's defaults raise the limits, which a sandbox that may
#             not raise them refuses; these are below what it allows and
#             far above what wentwrongd needs).
set -euo pipefail
if [[ ${1:-} == --limits ]]; then
  echo "${WENTWRONG_ENGINE_LIMITS---ulimit nofile=10000:10000 --ulimit nproc=10000:10000}"
  exit 0
fi
[[ $# -eq 0 ]] || { echo "container-engine: unknown argument $1 (want --limits)" >&2; exit 2; }
if [[ -n ${WENTWRONG_ENGINE:-} ]]; then
  echo "$WENTWRONG_ENGINE"
  exit 0
fi
if command -v podman >/dev/null; then
  if command -v runc >/dev/null; then echo "podman --runtime runc"; else echo podman; fi
  exit 0
fi
if command -v docker >/dev/null; then
  if docker info >/dev/null 2>&1; then
    echo docker
    exit 0
  fi
  echo "container-engine: docker is installed but its daemon does not answer" \
    "(docker info failed), and podman is not installed" \
    "(scripts/install-deps.sh --containers)" >&2
  exit 1
fi
echo "container-engine: no container engine: neither podman nor docker is installed" \
  "(scripts/install-deps.sh --containers installs podman)" >&2
exit 1
