#!/usr/bin/env bash
# Installs the Debian packages wentwrong needs to build, test and run its
# demo, and only those that are missing. Safe to run again: with everything in
# place it checks and exits.
# Usage: scripts/install-deps.sh [--runtime | --fuzz | --baselines | --containers]
#                                [--check | --list]
#   --runtime only what wentwrongd needs to run (the container's runtime
#             stage, Dockerfile); after installing, apt's cache and lists
#             are removed.
#   --fuzz    only what `make fuzz` needs beyond the build: clang and its
#             libFuzzer and sanitizer runtimes.
#   --baselines only what scripts/baselines.py needs (python3-sklearn).
#   --containers only what `make image` and `make container-test` need to
#             build and run the image here: podman with runc, debootstrap
#             for the local base image (scripts/container-base.sh) and
#             podman-compose for deploy/compose.yaml.
#   --check   list what is missing and exit 1 if anything is, install nothing.
#   --list    print the package names, one a line, and exit.
set -euo pipefail

runtime=false
fuzz=false
baselines=false
containers=false
action=install
for arg in "$@"; do
  case "$arg" in
    --runtime) runtime=true ;;
    --fuzz) fuzz=true ;;
    --baselines) baselines=true ;;
    --containers) containers=true ;;
    --check) action=check ;;
    --list) action=list ;;
    *) echo "install-deps: unknown argument $arg (want --runtime, --fuzz, --baselines, --containers, --check, --list)" >&2; exit 2 ;;
  esac
done

# The shared libraries wentwrongd links, and the container's health check
# (curl). tests/deploy checks that every library ldd lists for wentwrongd
# belongs to one of these.
runtime_packages=(
  libc6 libgcc-s1 libstdc++6 zlib1g libssl3 libbrotli1 libc-ares2 libre2-9
  libabsl20220623 libprotobuf32 libgrpc29 libgrpc++1.51
  libprometheus-cpp-core1.0 libcpp-httplib0.11 liblbfgs0
  libopencv-core406 libopencv-ml406
  # the episode store's back ends (service/store/)
  libsqlite3-0 libpqxx-6.4 libpq5
  curl
)

packages=(
  # toolchain
  g++ cmake ninja-build pkg-config make git ca-certificates ccache clang-format
  # libraries
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libabsl-dev libeigen3-dev libopencv-dev prometheus-cpp-dev libcpp-httplib-dev
  liblbfgs-dev libgtest-dev libgmock-dev libbenchmark-dev nlohmann-json3-dev
  # TLS files, token digests and the test certificates (OpenSSL)
  libssl-dev
  # the episode store (service/store/): SQLite and PostgreSQL's libpqxx;
  # its tests start a real PostgreSQL server (initdb, pg_ctl)
  libsqlite3-dev libpqxx-dev postgresql
  # test tools: promtool checks what /metrics serves
  prometheus
  # the Python client (clients/python): gRPC and Protobuf for Debian's
  # python3; its stubs come from grpc_python_plugin (protobuf-compiler-grpc)
  python3 python3-grpcio python3-protobuf python3-setuptools python3-venv
  # PythonClient.install pip-installs the client offline into a venv
  # (python3 -m pip; python3-pip brings python3-wheel for the build)
  python3-pip
  # its TLS tests make their certificates with the openssl command
  openssl
  # deploy/ checks (tests/deploy): nginx in front of two servers, envsubst
  # for its template, YAML lint and parsing
  nginx gettext-base yamllint python3-yaml
  # the dashboard's browser test drives Debian's chromium headless
  chromium
  # the ROS 1 bridge (clients/ros/, docs/ros.md): roscpp, rosbag and the
  # std, sensor and geometry messages for wentwrong-ros-bridge and the
  # rosbag commands; ros-core gives its tests rosmaster, rosparam and
  # rosbag play. Debian's pluginlib and class_loader headers (included by
  # rosbag's) include these ROS 2 utilities' headers.
  ros-core libroscpp-dev librosbag-dev libstd-msgs-dev libsensor-msgs-dev
  libgeometry-msgs-dev librcpputils-dev librcutils-dev libament-index-cpp-dev
)
# The tests check the runtime list too (tests/deploy/container_test.py runs
# `--runtime --check`, and its health check test runs curl), so the build
# machine has every runtime package as well.
packages+=("${runtime_packages[@]}")
# The dashboard's build runs npm ci: Debian's nodejs and npm, unless a node
# with its npm is on PATH already (the two would conflict).
command -v node >/dev/null && command -v npm >/dev/null || packages+=(nodejs npm)
# kubectl renders deploy/k8s (kubectl kustomize): Debian's kubernetes-client,
# unless a kubectl is installed already (the two would conflict).
command -v kubectl >/dev/null || packages+=(kubernetes-client)
if $runtime; then packages=("${runtime_packages[@]}"); fi
# make fuzz: clang with libFuzzer and the sanitizer runtimes (Debian
# bookworm's clang 14; libclang-rt-14-dev holds libclang_rt.fuzzer).
if $fuzz; then packages=(clang libclang-rt-14-dev); fi
# scripts/baselines.py (a check for docs, not a test dependency):
# scikit-learn's classifiers on the same splits as wentwrong eval.
if $baselines; then packages=(python3-sklearn); fi
# make image / make container-test (docs/deployment.md, "Building and
# testing the image"): Debian's podman with runc (crun refuses this
# machine's hybrid cgroup layout), debootstrap for the local base image
# when no registry is reachable (scripts/container-base.sh), podman-compose
# for deploy/compose.yaml.
if $containers; then packages=(podman runc debootstrap podman-compose); fi
if [[ $action == list ]]; then
  printf '%s\n' "${packages[@]}"
  exit 0
fi

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#packages[@]} Debian packages are installed"
  exit 0
fi
if [[ $action == check ]]; then
  echo "install-deps: missing: ${missing[*]}"
  exit 1
fi

echo "install-deps: installing ${#missing[@]} Debian packages: ${missing[*]}"
sudo=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "install-deps: not root and no sudo; install them by hand" >&2; exit 1; }
  sudo=sudo
fi
installed() { dpkg-query -W -f='${db:Status-Abbrev}\n' | grep -c '^ii'; }
before=$(installed)
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
if $runtime; then $sudo apt-get clean; $sudo rm -rf /var/lib/apt/lists/*; fi
echo "install-deps: done: the ${#missing[@]} packages and $(($(installed) - before - ${#missing[@]}))" \
  "more they depend on"
