#!/usr/bin/env bash
# Makes sure the container engine has the Dockerfile's base image,
# docker.io/library/debian:bookworm (what `FROM debian:bookworm` names):
#   - it is there: does nothing (says so);
#   - else it can be pulled (within 60 s): pulls it;
#   - else (no registry reachable, as on our shared machines) makes it
#     locally and says so: a fresh `debootstrap --variant=minbase bookworm`
#     root from this machine's Debian mirror with its apt sources
#     (scripts/debian_base.sh, which caches the tarball), imported and
#     tagged docker.io/library/debian:bookworm. Needs root.
# The engine is scripts/container-engine.sh's.
# Usage: scripts/container-base.sh
set -euo pipefail
cd "$(dirname "$0")/.."
image=docker.io/library/debian:bookworm
say() { echo "container-base: $*"; }
read -r -a engine <<<"$(scripts/container-engine.sh)"

if "${engine[@]}" image inspect "$image" >/dev/null 2>&1; then
  say "$image is there"
  exit 0
fi
if timeout 60 "${engine[@]}" pull -q "$image" >/dev/null 2>&1; then
  say "pulled $image"
  exit 0
fi
say "$image is missing and cannot be pulled: making it locally with debootstrap"
started=$(date +%s)
tarball=$(scripts/debian_base.sh --suite bookworm | tail -n 1)
"${engine[@]}" import -q --change 'CMD ["bash"]' "$tarball" "$image" >/dev/null
say "made $image from $tarball in $(($(date +%s) - started)) s" \
  "($("${engine[@]}" image inspect --format '{{.Size}}' "$image" | awk '{printf "%d MB", $1 / 1e6}'))"
