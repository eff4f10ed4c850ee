#!/usr/bin/env bash
# make image: builds the wentwrongd image (the Dockerfile's runtime stage,
# or --target's stage) with scripts/container-engine.sh's engine, on the
# base scripts/container-base.sh provides, and prints the build's wall
# time and the image's size.
#
# The machine's extra CA certificates (/usr/local/share/ca-certificates/
# *.crt, as behind a TLS-inspecting proxy; $WENTWRONG_EXTRA_CA_DIR names
# another folder) go to the build as the secret "extra-ca", one PEM bundle
# (empty when there are none): the build stage's RUN that needs HTTPS (npm
# ci) reads it from /run/secrets/extra-ca, and no layer keeps it.
# Usage: scripts/image.sh [--target STAGE] [--tag NAME] [--arch MARCH]
#   --tag   default wentwrongd (wentwrong-tools for --target tools)
#   --arch  the build's -march (WENTWRONG_ARCH), default the Dockerfile's
#           (x86-64-v2)
set -euo pipefail
cd "$(dirname "$0")/.."
target=""
tag=""
arch=""
while [[ $# -gt 0 ]]; do
  case $1 in
    --target) target=${2:?--target needs a stage}; shift 2 ;;
    --tag) tag=${2:?--tag needs a name}; shift 2 ;;
    --arch) arch=${2:?--arch needs a value}; shift 2 ;;
    *) echo "image: unknown argument $1 (want --target STAGE, --tag NAME, --arch MARCH)" >&2
       exit 2 ;;
  esac
done
if [[ -z $tag ]]; then
  if [[ $target == tools ]]; then tag=wentwrong-tools; else tag=wentwrongd; fi
fi
read -r -a engine <<<"$(scripts/container-engine.sh)"
read -r -a limits <<<"$(scripts/container-engine.sh --limits)"
scripts/container-base.sh

bundle=$(mktemp)
trap 'rm -f "$bundle"' EXIT
extra=${WENTWRONG_EXTRA_CA_DIR:-/usr/local/share/ca-certificates}
certificates=()
if [[ -d $extra ]]; then
  mapfile -t certificates < <(find "$extra" -name '*.crt' -type f | sort)
fi
if [[ ${#certificates[@]} -gt 0 ]]; then
  cat "${certificates[@]}" >"$bundle"
  echo "image: the build stage trusts ${#certificates[@]} extra CA certificates of $extra"
fi
# The label tests/deploy/image_test.py compares with the tree it tests.
source_tree=unknown
if git rev-parse -q --verify 'HEAD^{tree}' >/dev/null 2>&1; then
  source_tree=$(git rev-parse 'HEAD^{tree}')
  [[ -z $(git status --porcelain --untracked-files=no) ]] || source_tree+=-dirty
fi
args=(build "${limits[@]}" --secret "id=extra-ca,src=$bundle" -t "$tag"
      --build-arg "WENTWRONG_SOURCE=$source_tree")
# podman writes OCI images by default, whose format has no HEALTHCHECK
# (podman drops it with a warning); Docker's format keeps it.
[[ $(basename "${engine[0]}") != podman ]] || args+=(--format docker)
[[ -z $target ]] || args+=(--target "$target")
[[ -z $arch ]] || args+=(--build-arg "WENTWRONG_ARCH=$arch")
echo "image: ${engine[*]} ${args[*]} ."
started=$(date +%s)
# docker's --secret needs BuildKit.
DOCKER_BUILDKIT=1 "${engine[@]}" "${args[@]}" .
seconds=$(($(date +%s) - started))
size=$("${engine[@]}" image inspect --format '{{.Size}}' "$tag")
echo "image: built $tag in $((seconds / 60)) min $((seconds % 60)) s;" \
  "$(awk -v b="$size" 'BEGIN {printf "%.0f MB", b / 1e6}')"
