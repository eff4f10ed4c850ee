"""A real wentwrongd for the tests: started on free ports (port 0) with
--ready-file on the shipped models/, stopped with SIGTERM.

The binary is $WENTWRONGD (CMake passes it), the repository
$WENTWRONG_SOURCE_DIR (default: three levels above this file).
"""

import json
import os
import shutil
import signal
import subprocess
import tempfile
import time

SOURCE_DIR = os.environ.get("WENTWRONG_SOURCE_DIR") or os.path.normpath(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                 ".."))
SAMPLE_DIR = os.path.join(SOURCE_DIR, "data", "sample")
MODELS_DIR = os.path.join(SOURCE_DIR, "models")
READY_SECONDS = 30


class LiveServer:
    """wentwrongd on 127.0.0.1 with free gRPC and HTTP ports, serving
    `models` (default: the shipped models/).

    start() returns once the ready file is written (or raises
    RuntimeError with the server's log); stop() drains it with SIGTERM
    and removes the temp folder; kill() ends it with SIGKILL at once.
    """

    def __init__(self, *extra_flags, models=MODELS_DIR):
        self.binary = os.environ.get("WENTWRONGD")
        if not self.binary or not os.access(self.binary, os.X_OK):
            raise RuntimeError(f"$WENTWRONGD ({self.binary!r}) is not an "
                               "executable wentwrongd")
        self.extra_flags = list(extra_flags)
        self.models = models
        self.process = None
        self.folder = None
        self.grpc_port = self.http_port = None

    @property
    def target(self):
        return f"127.0.0.1:{self.grpc_port}"

    def start(self):
        self.stop()  # a killed one is started again on new ports
        self.folder = tempfile.mkdtemp(prefix="wentwrong-py-test-")
        ready = os.path.join(self.folder, "ready.json")
        self.log = open(os.path.join(self.folder, "wentwrongd.log"), "w+b")
        self.process = subprocess.Popen(
            [self.binary, f"--models={self.models}",
             "--grpc-address=127.0.0.1:0", "--http-address=127.0.0.1:0",
             f"--ready-file={ready}", "--threads=2"] + self.extra_flags,
            stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + READY_SECONDS
        while not os.path.exists(ready):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"wentwrongd did not get ready: "
                                   f"{self.log_text()}")
            time.sleep(0.01)
        with open(ready) as f:
            ports = json.load(f)
        self.grpc_port, self.http_port = ports["grpc_port"], ports["http_port"]
        return self

    def log_text(self):
        self.log.seek(0)
        return self.log.read().decode("utf-8", "replace")

    def kill(self):
        """SIGKILL: the server dies at once, its connections reset (the
        temp folder stays until stop())."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def stop(self):
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.folder is not None:
            self.log.close()
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
