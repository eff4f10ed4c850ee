"""`pip install` of the package, offline, into a temp venv that sees
Debian's python3-grpcio and python3-protobuf (--system-site-packages):
the stubs are generated at build time and the installed package imports.

The sources (clients/python and proto/) are copied first, so that the
build's leftovers (build/, *.egg-info) land in the temp folder.
"""

import os
import shutil
import subprocess
import sys
import tempfile
import unittest

from live_server import SOURCE_DIR

PACKAGE_DIR = os.path.join(SOURCE_DIR, "clients", "python")


class InstallTest(unittest.TestCase):

    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="wentwrong-py-install-")
        self.addCleanup(shutil.rmtree, self.dir)
        self.source = os.path.join(self.dir, "src", "clients", "python")
        shutil.copytree(PACKAGE_DIR, self.source, ignore=shutil.ignore_patterns(
            "build", "dist", "*.egg-info", "__pycache__"))
        shutil.copytree(os.path.join(SOURCE_DIR, "proto"),
                        os.path.join(self.dir, "src", "proto"))
        self.venv = os.path.join(self.dir, "venv")
        subprocess.run([sys.executable, "-m", "venv", "--without-pip",
                        "--system-site-packages", self.venv], check=True)
        self.python = os.path.join(self.venv, "bin", "python")

    def run_checked(self, *command, **env):
        run = subprocess.run(command, capture_output=True, text=True,
                             timeout=300, check=False,
                             env=dict(os.environ, **env))
        self.assertEqual(run.returncode, 0, f"{command}:\n{run.stdout}\n"
                         f"{run.stderr}")
        return run

    def test_pip_install_offline_generates_the_stubs(self):
        # The machine's pip configuration does not apply: no index at all.
        self.run_checked(
            sys.executable, "-m", "pip", "--python", self.python, "install",
            "--no-build-isolation", "--no-index", "--no-cache-dir",
            "--disable-pip-version-check", self.source,
            PIP_CONFIG_FILE=os.devnull, PYTHONDONTWRITEBYTECODE="1")
        self.assertFalse(os.path.exists(os.path.join(
            self.source, "src", "wentwrong")), "stubs written into the sources")
        run = self.run_checked(
            self.python, "-c",
            "import wentwrong_client, wentwrong.v1.service_pb2_grpc as g\n"
            "print(wentwrong_client.__file__)\n"
            "print(g.AnomalyServiceStub.__name__)\n"
            "print(wentwrong_client.read_dataset(%r).episodes[0].id)"
            % os.path.join(SOURCE_DIR, "data", "sample"),
            PYTHONPATH="")
        where, stub, episode = run.stdout.split()
        self.assertTrue(where.startswith(self.venv), where)
        self.assertEqual(stub, "AnomalyServiceStub")
        self.assertEqual(episode, "ep001-safe-pick")


if __name__ == "__main__":
    unittest.main()
