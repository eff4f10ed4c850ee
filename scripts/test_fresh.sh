#!/usr/bin/env bash
# make test-fresh: the README's commands on a fresh Debian machine, which
# this machine's installed packages cannot fool. A fresh bookworm root
# (scripts/debian_base.sh: debootstrap --variant=minbase with ca-certificates,
# git and make, what a new user needs to get the project and type make;
# cached as a tarball) is unpacked, this checkout's HEAD is cloned into it,
# and as root in a chroot there:
#   install  scripts/install-deps.sh (its output: LOGS/install.log)
#   check    scripts/install-deps.sh --check: nothing it lists is missing
#   build    scope full: make build; scope ci: the targets the tests
#            below need (make build TARGETS=CI_TARGETS); with this
#            machine's compile cache (below)
#   test     scope full: make test (every test and the format check);
#            scope ci:   make check-format and the tests that use the
#                        packages installed for the tests (CI_TESTS)
#   demo     make demo (scope ci: scripts/demo.sh on the targets built)
# (scope install: the install and the check only).
# Prints each step's wall time, what apt installed (the full list with
# versions in LOGS/installed.txt) and the compile cache's hits and misses.
# Before that the machine's extra CA certificates (/usr/local/share/
# ca-certificates/, as behind a TLS-inspecting proxy; npm fails without
# them) are copied into the root and trusted there (update-ca-certificates),
# and its /etc/resolv.conf copied in, as an installer or a container
# runtime does for a new machine.
#
# Mounts (all undone on exit, failure or signal, then the root is removed):
# /proc, /sys, /dev and /dev/pts from the machine, a tmpfs of its own on
# /dev/shm (chromium's), and this machine's ccache folder on
# /var/cache/ccache (CCACHE_DIR there): the Makefile sets CCACHE_BASEDIR to
# the checkout, so the clone's compiles are hits for every source built
# before with the same compiler and headers: by an earlier run, or by this
# machine when its packages are those the mirror serves now (a machine that
# lags behind the mirror's updates has other glibc or library headers, and
# the root's build is then cold). The root's /tmp is its own folder on
# disk, as on a Debian install. The whole script runs in a mount namespace of its own (unshare),
# so nothing it mounted outlives it even if it is killed; the trap unmounts
# all of it itself too, and the root is removed only when nothing is
# mounted under it.
#
# Needs root. LOGS is CACHE/test-fresh-logs/<UTC time>/ (the newest five are
# kept); CACHE is $WENTWRONG_CACHE, default ~/.cache/wentwrong, which holds
# the base tarball too. The root is unpacked under $TMPDIR (default /var/tmp)
# and takes about 8 GB with the build.
# Usage: scripts/test_fresh.sh [--scope full|ci|install] [--keep]
#   --keep  leave the root (unmounted) and print where it is
# Environment: CI_TARGETS and CI_TESTS (the ci scope's build targets and
#   ctest -R regex),
#   WENTWRONG_FRESH_NAMESPACE=0 (no unshare: the trap alone unmounts).
set -euo pipefail
self=$(readlink -f "$0")
args=("$@")
scope=full
keep=false
while [[ $# -gt 0 ]]; do
  case $1 in
    --scope) scope=${2:?--scope needs full, ci or install}; shift 2 ;;
    --keep) keep=true; shift ;;
    *) echo "test_fresh: unknown argument $1 (want --scope full|ci|install, --keep)" >&2
       exit 2 ;;
  esac
done
case $scope in
  full | ci | install) ;;
  *) echo "test_fresh: unknown scope '$scope' (full, ci or install)" >&2; exit 2 ;;
esac
[[ $(id -u) -eq 0 ]] || { echo "test_fresh: needs root (debootstrap, mount, chroot)" >&2; exit 1; }
if [[ ${WENTWRONG_FRESH_NAMESPACE:-1} == 1 ]] &&
   unshare --mount --propagation private true 2>/dev/null; then
  export WENTWRONG_FRESH_NAMESPACE=inside
  exec unshare --mount --propagation private "$self" "${args[@]}"
fi
cd "$(dirname "$self")/.."

# The tests that use what install-deps.sh installs for the tests rather
# than for the build: nginx, envsubst, promtool, yamllint, kubectl, curl and
# dpkg's view of the runtime packages (tests/deploy), pip, venv, grpcio and
# openssl (the Python client), node, npm and chromium (the dashboard); and
# the targets they run (not the C++ test programs).
CI_TESTS=${CI_TESTS:-'^(deploy_.*_test|PythonClient\..*|Dashboard(Browser|BrowserTokens|Sse)Test)$'}
CI_TARGETS=${CI_TARGETS:-wentwrongd wentwrong wentwrong_python_stubs dashboard}
cache=${WENTWRONG_CACHE:-$HOME/.cache/wentwrong}
export WENTWRONG_CACHE=$cache
logs=$cache/test-fresh-logs/$(date -u +%Y%m%dT%H%M%SZ)-$$
mkdir -p "$logs"
ls -dt "$cache"/test-fresh-logs/*/ | tail -n +6 | xargs -r rm -rf
times=$logs/times
: >"$times"
root=""
child=""
mounted=()
current=""
current_started=0

# step NAME COMMAND...: runs COMMAND and appends "NAME SECONDS EXIT" to
# $times (scripts/ci_step.sh's format; it prints the table). A failing
# COMMAND ends the script, and the trap records the step.
step() {
  current=$1
  current_started=$(date +%s)
  shift
  echo "== test-fresh: $current"
  "$@"
  finish_step 0
}
finish_step() {
  local seconds=$(($(date +%s) - current_started))
  echo "$current $seconds $1" >>"$times"
  local failed=""
  [[ $1 -eq 0 ]] || failed=" (exit $1)"
  echo "== test-fresh: $current took $seconds s$failed"
  current=""
}

# Runs COMMAND... in a session of its own, in the background, and waits:
# a signal then reaches the trap at once (bash runs a trap only once a
# foreground child has ended) and the trap can stop the whole session.
run_waited() {
  setsid "$@" &
  child=$!
  wait "$child"
  child=""
}

# in_root LINE: the shell line LINE in the clone, as root in the root,
# with a fresh login's environment, the caller's locale (ccache hashes
# these variables) and the shared compile cache.
locale=()
for v in LANG LC_ALL LC_CTYPE LC_MESSAGES; do
  [[ -z ${!v:-} ]] || locale+=("$v=${!v}")
done
in_root() {
  run_waited chroot "$root" /usr/bin/env -i HOME=/root "${locale[@]}" \
    TERM="${TERM:-dumb}" PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    ${ccache_dir:+CCACHE_DIR=/var/cache/ccache CCACHE_STATSLOG=/root/ccache-stats.log} \
    /bin/bash -c "cd /src/wentwrong && $1"
}

mount_in_root() {  # TARGET (under the root) then mount's arguments
  local target=$root$1
  shift
  mkdir -p "$target"
  mount "$@" "$target"
  mounted+=("$target")
  # Private: nothing mounted under it reaches the machine's own mount.
  mount --make-private "$target"
}

# The processes whose root is the fresh root (a server a test left behind,
# the build of an interrupted run), by pid.
root_pids() {
  local p
  for p in /proc/[0-9]*; do
    [[ $(readlink "$p/root" 2>/dev/null) == "$root" ]] && echo "${p#/proc/}"
  done
  return 0
}

cleanup() {
  local status=$?
  trap - EXIT INT TERM HUP
  [[ -z $current ]] || finish_step "$status"
  if [[ -n $root && -f $root/root/install.log && ! -f $logs/install.log ]]; then
    cp "$root/root/install.log" "$logs/install.log"
  fi
  if [[ -n $child ]]; then kill -TERM -- "-$child" 2>/dev/null || true; fi
  if [[ -n $root ]]; then
    local pids tries
    pids=$(root_pids)
    if [[ -n $pids ]]; then
      echo "== test-fresh: stopping what still runs in the root: $(echo $pids)"
      kill -TERM $pids 2>/dev/null || true
      for tries in $(seq 50); do
        [[ -n $(root_pids) ]] || break
        sleep 0.1
      done
      pids=$(root_pids)
      [[ -z $pids ]] || kill -KILL $pids 2>/dev/null || true
    fi
    local i
    for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
      umount "${mounted[i]}" 2>/dev/null || umount -l "${mounted[i]}" ||
        echo "test_fresh: could not unmount ${mounted[i]}" >&2
    done
  fi
  scripts/ci_step.sh "$times" --summary | sed 's/^== CI steps/== test-fresh steps/'
  [[ ! -s $logs/installed.txt ]] ||
    echo "== apt installed or upgraded $(wc -l <"$logs/installed.txt") packages (list: $logs/installed.txt)"
  # The root goes only when nothing is mounted under it any more: a bind
  # mount of a folder of this disk (the compile cache) is the same file
  # system to rm --one-file-system.
  if [[ -n $root ]]; then
    if grep -qF " $root/" /proc/self/mountinfo; then
      echo "test_fresh: still mounted under $root; the root is left there" >&2
      status=1
    elif $keep; then
      echo "== test-fresh: the root is kept in $root (nothing mounted)"
    else
      echo "== test-fresh: removing the root $root"
      rm -rf --one-file-system "$root"
    fi
  fi
  if [[ $status -eq 0 ]]; then
    echo "== test-fresh ($scope) passed; logs in $logs"
  else
    echo "== test-fresh ($scope) FAILED (exit $status); logs in $logs"
  fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP

sha=$(git rev-parse HEAD)
[[ -z $(git status --porcelain --untracked-files=no) ]] ||
  echo "== test-fresh: the checkout has uncommitted changes; the clone has HEAD ($sha) only"
echo "== test-fresh ($scope) of $sha on $(nproc) cores; $(uptime | sed 's/^ *//')"

base_step() {
  run_waited scripts/debian_base.sh --include ca-certificates,git,make >"$logs/base.out"
  tarball=$(tail -n 1 "$logs/base.out")
}
step base base_step

unpack_step() {
  root=$(mktemp -d "${TMPDIR:-/var/tmp}/wentwrong-fresh.XXXXXX")
  tar --numeric-owner --xattrs --xattrs-include='*' -C "$root" -xf "$tarball"
  cp -L /etc/resolv.conf "$root/etc/resolv.conf"
  printf '127.0.0.1\tlocalhost\n::1\t\tlocalhost ip6-localhost ip6-loopback\n' \
    >"$root/etc/hosts"
  # dpkg without an fsync per file, as in Debian's container images: the
  # root is thrown away after the run.
  echo force-unsafe-io >"$root/etc/dpkg/dpkg.cfg.d/unsafe-io"
}
step unpack unpack_step

trust_step() {
  local extra=/usr/local/share/ca-certificates
  if [[ -d $extra ]] && [[ -n $(find "$extra" -name '*.crt' -print -quit) ]]; then
    cp -r "$extra/." "$root$extra/"
    echo "trusting this machine's extra CA certificates:" \
      "$(cd "$extra" && find . -name '*.crt' | sed 's|^\./||' | tr '\n' ' ')"
    chroot "$root" update-ca-certificates
  else
    echo "this machine trusts no extra CA certificates"
  fi
}
step trust trust_step

clone_step() {
  git clone -q --no-hardlinks --no-checkout "$PWD" "$root/src/wentwrong"
  git -C "$root/src/wentwrong" checkout -q --detach "$sha"
}
step clone clone_step

ccache_dir=""
if command -v ccache >/dev/null; then ccache_dir=$(ccache -k cache_dir); fi
mount_in_root /proc -t proc proc
mount_in_root /sys --bind /sys
mount_in_root /dev --bind /dev
mount_in_root /dev/pts --bind /dev/pts
mount_in_root /dev/shm -t tmpfs -o mode=1777,nosuid,nodev tmpfs
if [[ -n $ccache_dir ]]; then
  mkdir -p "$ccache_dir"
  mount_in_root /var/cache/ccache --bind "$ccache_dir"
  echo "== test-fresh: sharing the compile cache $ccache_dir"
else
  echo "== test-fresh: no ccache on this machine: the build is cold"
fi

dpkg_list='dpkg-query -W -f="\${db:Status-Abbrev} \${Package} \${Version}\n" | sed -n "s/^ii  *//p" | sort'
in_root "$dpkg_list >/root/packages-before"
step install in_root "scripts/install-deps.sh >/root/install.log 2>&1 || { tail -n 40 /root/install.log; exit 1; }
  grep '^install-deps:' /root/install.log"
in_root "$dpkg_list >/root/packages-after"
comm -13 "$root/root/packages-before" "$root/root/packages-after" >"$logs/installed.txt"
echo "== apt installed or upgraded $(wc -l <"$logs/installed.txt") packages, the root now takes" \
  "$(du -sm --one-file-system "$root" | cut -f1) MB"
step check in_root "scripts/install-deps.sh --check"
[[ $scope != install ]] || exit 0
if [[ $scope == full ]]; then
  step build in_root "make build"
else
  step build in_root "make build TARGETS='$CI_TARGETS'"
fi
if [[ -n $ccache_dir ]]; then
  echo "== the build's compile cache lookups:"
  in_root "ccache --show-log-stats 2>/dev/null | grep -E 'Hits|Misses' | head -n 2" || true
fi
if [[ $scope == full ]]; then
  step test in_root "make test"
else
  step test in_root "make check-format && ctest --test-dir build --output-on-failure -j \$(nproc) -R '$CI_TESTS'"
fi
# make demo builds every target first; the ci scope runs its script on
# the targets built.
if [[ $scope == full ]]; then
  step demo in_root "make demo"
else
  step demo in_root "scripts/demo.sh build"
fi
