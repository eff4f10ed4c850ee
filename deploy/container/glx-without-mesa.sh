#!/bin/sh
# The runtime stage's way around Mesa and LLVM. libopencv-core406 (what
# wentwrongd's OpenCV core and ml link) needs libGLX.so.0, glvnd's GLX
# dispatcher (package libglx0), which loads a vendor's GLX library only
# when a GLX function is called; wentwrongd calls none. But libglx0
# depends on libglx-mesa0, Mesa's vendor library, which brings Mesa's
# drivers (libgl1-mesa-dri) and LLVM (libllvm15), and those their own
# dependencies: about 200 MB no server loads (docs/deployment.md, "A
# smaller runtime image").
# This makes an empty package, wentwrong-no-glx-vendor, that provides
# libglx-mesa0, and installs it before the runtime libraries, so that apt
# takes libglx0's dependency as met and installs none of them.
# Usage: glx-without-mesa.sh [--deb FILE]
#   --deb FILE  only make the package, into FILE (tests/deploy checks it)
set -eu
out=""
case "${1:-}" in
  --deb) out=${2:?--deb needs a file} ;;
  "") ;;
  *) echo "glx-without-mesa: unknown argument $1 (want --deb FILE)" >&2; exit 2 ;;
esac
dir=$(mktemp -d)
trap 'rm -rf "$dir" "$dir.deb"' EXIT
chmod 755 "$dir"
mkdir "$dir/DEBIAN"
cat >"$dir/DEBIAN/control" <<CONTROL
Package: wentwrong-no-glx-vendor
Version: 1.0
Architecture: all
Maintainer: wentwrong <wentwrong@localhost>
Provides: libglx-mesa0
Section: misc
Priority: optional
Description: no GLX vendor library, for a container that draws nothing
 Provides libglx-mesa0 without Mesa, so that libglx0 (which OpenCV's core
 library links) installs without Mesa's drivers and LLVM.
CONTROL
deb=${out:-$dir.deb}
dpkg-deb --root-owner-group --build "$dir" "$deb" >/dev/null
if [ -z "$out" ]; then
  dpkg -i "$deb" >/dev/null
  echo "glx-without-mesa: installed wentwrong-no-glx-vendor (provides libglx-mesa0)"
fi
