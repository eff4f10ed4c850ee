"""What the deployment tests share: the source and build trees, free ports,
wentwrongd processes started on free ports, /metrics scrapes and replays.

The trees come from DEPLOY_TEST_SOURCE_DIR and DEPLOY_TEST_BUILD_DIR, which
tests/deploy/CMakeLists.txt sets for ctest.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

SOURCE_DIR = os.environ.get(
    "DEPLOY_TEST_SOURCE_DIR",
    os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
BUILD_DIR = os.environ.get("DEPLOY_TEST_BUILD_DIR", os.path.join(SOURCE_DIR, "build"))
SAMPLE = os.path.join(SOURCE_DIR, "data", "sample")
MODELS = os.path.join(SOURCE_DIR, "models")


def source(*parts):
    return os.path.join(SOURCE_DIR, *parts)


def read(path):
    """The text of the file at `path`."""
    with open(path) as f:
        return f.read()


def binary(name):
    """A program of the build (bin/wentwrongd, bin/wentwrong)."""
    return os.path.join(BUILD_DIR, "bin", name)


def clean_env(**extra):
    """The environment without any WENTWRONG_ variable, plus `extra`."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("WENTWRONG_")}
    env.update(extra)
    return env


def free_port():
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port, process=None, seconds=20.0):
    """True once 127.0.0.1:port accepts a connection; False if `process`
    exits first or `seconds` pass."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            return False
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.05)
    return False


def http_get(port, path, timeout=5.0):
    """(status, body) of GET http://127.0.0.1:port/path."""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}",
                                    timeout=timeout) as answer:
            return answer.status, answer.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


_SAMPLE_LINE = re.compile(r"^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})?\s+(\S+)")
_LABEL = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"')


def parse_metrics(text):
    """The samples of a Prometheus text exposition: [(name, labels, value)]."""
    samples = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        match = _SAMPLE_LINE.match(line)
        if match:
            labels = dict(_LABEL.findall(match.group(2) or ""))
            samples.append((match.group(1), labels, float(match.group(3))))
    return samples


def metric_sum(text, name, **labels):
    """The sum of the samples called `name` whose labels include `labels`."""
    return sum(value for n, l, value in parse_metrics(text)
               if n == name and all(l.get(k) == v for k, v in labels.items()))


def replay(grpc_port, *args, timeout=120):
    """Runs `wentwrong replay --server 127.0.0.1:PORT [args]`, by default on
    the sample episodes; returns the CompletedProcess (text output)."""
    command = [binary("wentwrong"), "replay", "--server", f"127.0.0.1:{grpc_port}"]
    command += list(args) if args else [SAMPLE]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                          env=clean_env())


class Wentwrongd:
    """A wentwrongd process on free ports with the shipped models, started
    on entry and stopped (SIGTERM, then SIGKILL) on exit. `command` replaces
    the program (an entrypoint, say); `env` is its whole environment."""

    def __init__(self, *flags, command=None, env=None):
        self._dir = tempfile.mkdtemp(prefix="wentwrong-deploy-test-")
        self.ready_file = os.path.join(self._dir, "ready.json")
        self.log_file = os.path.join(self._dir, "wentwrongd.log")
        self._command = command or [binary("wentwrongd")]
        self._flags = list(flags)
        self._env = env if env is not None else clean_env()
        self.process = None
        self.grpc_port = self.http_port = None

    def default_flags(self):
        return ["--models", MODELS, "--grpc-address", "127.0.0.1:0",
                "--http-address", "127.0.0.1:0", "--ready-file", self.ready_file,
                "--threads", "2"]

    def start(self, flags=None):
        with open(self.log_file, "w") as log:
            self.process = subprocess.Popen(
                self._command + (self.default_flags() if flags is None else flags)
                + self._flags, stdout=log, stderr=subprocess.STDOUT, env=self._env)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and self.process.poll() is None:
            if os.path.exists(self.ready_file):
                with open(self.ready_file) as f:
                    ready = json.load(f)
                self.grpc_port, self.http_port = ready["grpc_port"], ready["http_port"]
                return self
            time.sleep(0.05)
        raise AssertionError(f"wentwrongd did not get ready; its log:\n{self.log()}")

    def log(self):
        return read(self.log_file)

    def metrics(self):
        status, body = http_get(self.http_port, "/metrics")
        if status != 200:
            raise AssertionError(f"/metrics answered {status}: {body}")
        return body

    def stop(self):
        """SIGTERM and the exit status (-9 if it had to be killed)."""
        if self.process is None or self.process.poll() is not None:
            return None if self.process is None else self.process.returncode
        self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(timeout=40)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            return -9

    def __enter__(self):
        try:
            return self.start()
        except BaseException:
            self.__exit__(None, None, None)
            raise

    def __exit__(self, *unused):
        self.stop()
        shutil.rmtree(self._dir, ignore_errors=True)
