#!/usr/bin/python3
"""Generates the Python stubs of proto/wentwrong/v1/*.proto.

protoc writes <name>_pb2.py for every .proto file and, through
grpc_python_plugin, <name>_pb2_grpc.py for every file that declares a
service, into OUT/wentwrong/v1/ (the Python package `wentwrong.v1`, named
after the proto package), with the package's __init__.py files. Nothing
generated is ever committed: setup.py runs this at package build time and
CMake runs it into the build directory for the tests.

Usage: build_stubs.py [--proto-dir DIR] [--protoc PATH]
                      [--grpc-plugin PATH] --out DIR

Tools: --protoc (default: $PROTOC, else `protoc` on PATH) and
--grpc-plugin (default: $GRPC_PYTHON_PLUGIN, else `grpc_python_plugin` on
PATH; Debian's protobuf-compiler-grpc ships it). Exits 1 with the reason
when a tool or the proto folder is missing or protoc fails.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys

# The proto package and the folder its files live in under the proto root.
PROTO_PACKAGE_DIR = os.path.join("wentwrong", "v1")
_SERVICE = re.compile(r"^\s*service\s+\w+\s*\{", re.MULTILINE)


class StubError(Exception):
    """A tool or an input of the generation is missing, or protoc failed."""


def default_proto_dir():
    """The repository's proto/ folder, two levels above this file."""
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "proto"))


def _tool(explicit, env_name, program):
    path = explicit or os.environ.get(env_name) or shutil.which(program)
    if not path or not os.access(path, os.X_OK):
        raise StubError(
            f"{program} not found (looked at {explicit or '$' + env_name} "
            f"and PATH); install Debian's "
            f"{'protobuf-compiler' if program == 'protoc' else 'protobuf-compiler-grpc'}")
    return path


def proto_files(proto_dir):
    """The .proto files of the package, sorted; StubError when none."""
    folder = os.path.join(proto_dir, PROTO_PACKAGE_DIR)
    if not os.path.isdir(folder):
        raise StubError(f"{folder}: no such folder (the proto files of "
                        f"wentwrong.v1); pass --proto-dir or set "
                        f"WENTWRONG_PROTO_DIR")
    names = sorted(n for n in os.listdir(folder) if n.endswith(".proto"))
    if not names:
        raise StubError(f"{folder}: holds no .proto file")
    return [os.path.join(folder, n) for n in names]


def generate(out_dir, proto_dir=None, protoc=None, grpc_plugin=None):
    """Writes the stubs into out_dir/wentwrong/v1/; returns the files made.

    Raises StubError naming the missing tool or folder, or with protoc's
    own message when it fails.
    """
    proto_dir = os.path.abspath(proto_dir or os.environ.get(
        "WENTWRONG_PROTO_DIR") or default_proto_dir())
    files = proto_files(proto_dir)
    protoc = _tool(protoc, "PROTOC", "protoc")
    grpc_plugin = _tool(grpc_plugin, "GRPC_PYTHON_PLUGIN",
                        "grpc_python_plugin")
    services = []
    for path in files:
        with open(path, encoding="utf-8") as f:
            if _SERVICE.search(f.read()):
                services.append(path)
    package = os.path.join(out_dir, PROTO_PACKAGE_DIR)
    os.makedirs(package, exist_ok=True)
    commands = [[protoc, f"-I{proto_dir}", f"--python_out={out_dir}"] + files]
    if services:
        commands.append([protoc, f"-I{proto_dir}", f"--grpc_out={out_dir}",
                         f"--plugin=protoc-gen-grpc={grpc_plugin}"] + services)
    for command in commands:
        run = subprocess.run(command, capture_output=True, text=True,
                             check=False)
        if run.returncode != 0:
            raise StubError(f"protoc failed (exit {run.returncode}): "
                            f"{run.stderr.strip()}")
    made = []
    for folder in (os.path.join(out_dir, "wentwrong"), package):
        init = os.path.join(folder, "__init__.py")
        with open(init, "w", encoding="utf-8") as f:
            f.write("# Generated from proto/ by build_stubs.py. DO NOT EDIT!\n")
        made.append(init)
    for path in files:
        stem = os.path.splitext(os.path.basename(path))[0]
        made.append(os.path.join(package, stem + "_pb2.py"))
        if path in services:
            made.append(os.path.join(package, stem + "_pb2_grpc.py"))
    return made


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--proto-dir", help="root of the proto files "
                        "(default: $WENTWRONG_PROTO_DIR, else the "
                        "repository's proto/)")
    parser.add_argument("--protoc", help="protoc binary")
    parser.add_argument("--grpc-plugin", help="grpc_python_plugin binary")
    parser.add_argument("--out", required=True, help="output root")
    args = parser.parse_args(argv)
    try:
        generate(args.out, args.proto_dir, args.protoc, args.grpc_plugin)
    except StubError as e:
        print(f"build_stubs.py: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
