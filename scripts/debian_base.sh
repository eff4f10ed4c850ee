#!/usr/bin/env bash
# Makes a fresh Debian root as a tarball, the base of `make test-fresh`
# (scripts/test_fresh.sh) and of anything else that wants a machine with
# nothing installed (a container base image: `podman import TARBALL`).
#
# The root is `debootstrap --variant=minbase SUITE` from the mirror of this
# machine's /etc/apt/sources.list.d/debian.sources, with that file copied in
# (so the root's apt sees the same suites, updates and security included)
# and the packages of --include, no apt lists and no downloaded .debs (its
# first `apt-get update` is a real one). It is cached as
#   CACHE/debian-SUITE-VERSION-minbase-HASH.tar (and .include beside it)
# where VERSION is the point release the mirror serves (the Version of its
# dists/SUITE/Release), HASH is of this script and of --include, and CACHE
# is $WENTWRONG_CACHE, default ~/.cache/wentwrong: a new point release or a
# change of this script makes a new tarball (and removes the older ones of
# the suite). When the mirror cannot be asked, the newest tarball of the
# suite is reused, with a warning.
#
# Prints the tarball's path as the last line of its output; progress goes
# to stderr. Needs root and debootstrap (installed when missing).
# Usage: scripts/debian_base.sh [--suite SUITE] [--include PKG,...]
#   default suite: bookworm; default include: none (minbase alone)
set -euo pipefail
suite=bookworm
include=""
while [[ $# -gt 0 ]]; do
  case $1 in
    --suite) suite=${2:?--suite needs a value}; shift 2 ;;
    --include) include=${2?--include needs a value}; shift 2 ;;
    *) echo "debian_base: unknown argument $1 (want --suite SUITE, --include PKG,...)" >&2
       exit 2 ;;
  esac
done
say() { echo "debian_base: $*" >&2; }
[[ $(id -u) -eq 0 ]] || { say "debootstrap needs root"; exit 1; }

sources=/etc/apt/sources.list.d/debian.sources
[[ -r $sources ]] || { say "no $sources to take the mirror from"; exit 1; }
mirror=$(sed -n 's/^URIs: *//p' "$sources" | head -1)
[[ -n $mirror ]] || { say "no URIs: line in $sources"; exit 1; }
cache=${WENTWRONG_CACHE:-$HOME/.cache/wentwrong}
mkdir -p "$cache"

# The point release the mirror serves now (12.15, ...), if it answers.
release_version() {
  local url=${mirror%/}/dists/$suite/Release
  if command -v curl >/dev/null; then
    curl -fsS --max-time 20 "$url"
  elif command -v wget >/dev/null; then
    wget -q -T 20 -O - "$url"
  else
    /usr/bin/python3 -c 'import sys, urllib.request
sys.stdout.write(urllib.request.urlopen(sys.argv[1], timeout=20).read().decode())' "$url"
  fi 2>/dev/null | sed -n 's/^Version: *//p' | head -1
}

hash=$( { cat "$0"; echo "$include"; } | sha256sum | cut -c1-12)
version=$(release_version || true)
if [[ -z $version ]]; then
  newest=$(ls -t "$cache"/debian-"$suite"-*-minbase-"$hash".tar 2>/dev/null | head -1 || true)
  if [[ -n $newest ]]; then
    say "could not read the mirror's Release ($mirror); reusing $newest"
    echo "$newest"
    exit 0
  fi
  say "could not read ${mirror%/}/dists/$suite/Release and no tarball is cached"
  exit 1
fi
tarball=$cache/debian-$suite-$version-minbase-$hash.tar

# One maker at a time; a second run waits and then finds the tarball made.
exec 9>"$cache/debian-$suite.lock"
flock 9
if [[ -f $tarball ]]; then
  say "cached: $tarball (Debian $suite $version)"
  echo "$tarball"
  exit 0
fi

command -v debootstrap >/dev/null || {
  say "installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    debootstrap >&2
}
root=$(mktemp -d "${TMPDIR:-/var/tmp}/wentwrong-debootstrap.XXXXXX")
# debootstrap mounts /proc and /sys in the root while it works and leaves
# them mounted when it fails; they are unmounted before the root is removed.
cleanup() {
  local m
  for m in "$root/proc" "$root/sys"; do
    mountpoint -q "$m" 2>/dev/null && umount -l "$m"
  done
  if grep -qF " $root/" /proc/self/mountinfo; then
    say "something is still mounted under $root; left in place"
  else
    rm -rf --one-file-system "$root" "$tarball.part"
  fi
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP

say "debootstrap --variant=minbase${include:+ --include=$include} $suite from $mirror (Debian $version)"
started=$(date +%s)
debootstrap --variant=minbase ${include:+--include="$include"} "$suite" "$root" "$mirror" \
  >"$root.log" 2>&1 || { tail -n 30 "$root.log" >&2; rm -f "$root.log"; exit 1; }
rm -f "$root.log"
cp "$sources" "$root/etc/apt/sources.list.d/"
rm -f "$root/etc/apt/sources.list"
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/archives/*.deb
tar --numeric-owner --xattrs --xattrs-include='*' -C "$root" -cf "$tarball.part" .
mv "$tarball.part" "$tarball"
# Older tarballs of the suite with the same --include (another release or
# script) are stale, and so are those of a script that did not note their
# --include; those of another --include (test-fresh's, the container
# base's) are another user's and stay.
echo "$include" >"$tarball.include"
for old in "$cache"/debian-"$suite"-*-minbase-*.tar; do
  if [[ $old != "$tarball" ]] &&
     { [[ ! -f $old.include ]] || [[ $(cat "$old.include") == "$include" ]]; }; then
    rm -f "$old" "$old.include"
  fi
done
say "made $tarball ($(du -m "$tarball" | cut -f1) MB) in $(($(date +%s) - started)) s"
echo "$tarball"
