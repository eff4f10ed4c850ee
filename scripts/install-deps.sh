#!/usr/bin/env bash
# Installs the Debian packages wentwrong needs to build, test and run its
# demo, and only those that are missing. Safe to run again: with everything in
# place it checks and exits. Usage: scripts/install-deps.sh [--check]
#   --check   list what is missing and exit 1 if anything is, install nothing.
set -euo pipefail

packages=(
  # toolchain
  g++ cmake ninja-build pkg-config make git ca-certificates ccache clang-format
  # libraries
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libabsl-dev libeigen3-dev libopencv-dev prometheus-cpp-dev libcpp-httplib-dev
  liblbfgs-dev libgtest-dev libgmock-dev libbenchmark-dev nlohmann-json3-dev
  # test tools: promtool checks what /metrics serves
  prometheus
  # the Python client (clients/python): gRPC and Protobuf for Debian's
  # python3; its stubs come from grpc_python_plugin (protobuf-compiler-grpc)
  python3 python3-grpcio python3-protobuf python3-setuptools python3-venv
)

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#packages[@]} Debian packages are installed"
  exit 0
fi
if [[ "${1:-}" == "--check" ]]; then
  echo "install-deps: missing: ${missing[*]}"
  exit 1
fi

echo "install-deps: installing ${#missing[@]} Debian packages: ${missing[*]}"
sudo=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "install-deps: not root and no sudo; install them by hand" >&2; exit 1; }
  sudo=sudo
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
