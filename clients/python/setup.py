"""Build step of the package: the gRPC and Protobuf stubs.

Everything else is declared in pyproject.toml. build_py runs build_stubs.py
into the build tree, so the wheel holds `wentwrong.v1` (the generated
modules) beside `wentwrong_client`. The proto files are found through
$WENTWRONG_PROTO_DIR, else the repository's proto/ two levels up.
"""

import os
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import build_stubs  # noqa: E402  (beside this file)


class BuildPyWithStubs(build_py):
    """build_py, then the stubs generated into the build tree."""

    def run(self):
        super().run()
        try:
            self._stubs = build_stubs.generate(self.build_lib)
        except build_stubs.StubError as e:
            raise SystemExit(f"wentwrong-client: cannot generate the stubs: {e}")

    def get_outputs(self, include_bytecode=1):
        return super().get_outputs(include_bytecode) + getattr(
            self, "_stubs", [])


setup(cmdclass={"build_py": BuildPyWithStubs})
