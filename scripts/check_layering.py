#!/usr/bin/env python3
"""Checks that every #include of the project's own headers points down the
layers of docs/architecture.md: common → engine → sim, service/store →
service → clients. Prints each include that points up or sideways, with
its file and line, and exits 1 if there is one.

Usage: scripts/check_layering.py [SOURCE_DIR]   (default: this checkout)
"""

import os
import re
import sys

# Each source folder and the project folders its files may include from
# (its own always). The longest matching folder decides; folders not listed
# (bench/, fuzz/, tests/) may include anything.
ALLOWED = {
    "common/": [],
    "engine/": ["common/"],
    "sim/": ["common/", "engine/"],
    "service/store/": ["common/", "engine/"],
    "service/": ["common/", "engine/"],
    "clients/cpp/": ["common/", "engine/"],
    "clients/ros/": ["common/", "engine/", "clients/cpp/"],
    "clients/cli/": ["common/", "engine/", "sim/", "service/", "clients/"],
}
# The prefixes of the project's own headers (the generated wentwrong/v1/
# messages may be included from anywhere).
PROJECT = ("common/", "engine/", "sim/", "service/", "clients/", "bench/",
           "fuzz/", "tests/")
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')
SKIP_DIRS = {"node_modules", ".git"}


def layer_of(path):
    """The longest ALLOWED folder `path` lies in, or None."""
    best = None
    for folder in ALLOWED:
        if path.startswith(folder) and (best is None or len(folder) > len(best)):
            best = folder
    return best


def violations(root):
    found = []
    for top in sorted(ALLOWED):
        if top.count("/") > 1:
            continue  # walked with its parent
        for folder, dirs, files in os.walk(os.path.join(root, top)):
            dirs[:] = sorted(d for d in dirs if d not in SKIP_DIRS)
            for name in sorted(files):
                if not name.endswith((".h", ".cc")):
                    continue
                path = os.path.relpath(os.path.join(folder, name), root)
                layer = layer_of(path)
                allowed = ALLOWED[layer] + [layer]
                with open(os.path.join(root, path), encoding="utf-8") as f:
                    for number, line in enumerate(f, 1):
                        match = INCLUDE.match(line)
                        if not match:
                            continue
                        target = match.group(1)
                        if not target.startswith(PROJECT):
                            continue
                        if not any(target.startswith(a) for a in allowed):
                            found.append(f"{path}:{number}: {layer} includes {target}"
                                         f" (it may include {', '.join(allowed)})")
    return found


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..")
    if not os.path.isdir(os.path.join(root, "engine")):
        print(f"check_layering: {root} is not a wentwrong checkout (no engine/)",
              file=sys.stderr)
        return 2
    found = violations(root)
    for line in found:
        print(line)
    print(f"check_layering: {len(found)} include(s) against the layers")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
