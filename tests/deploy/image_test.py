"""The wentwrongd image run for real by the machine's container engine
(scripts/container-engine.sh: podman, or docker): with a read-only root
filesystem as the image's own non-root user, its HEALTHCHECK passing and
/readyz answering through the published port, the sample replayed from
outside through the published gRPC port (every episode identified),
/metrics scraped, a WENTWRONG_<FLAG> variable taking effect, and SIGTERM
draining a stream that runs (it ends OK, /readyz says draining) before the
container exits 0. Also: none of the build machine's extra CA certificates
(the build stage's secret) is in the image.

It skips, saying why, when no container engine can run, when the image
(WENTWRONG_IMAGE, default wentwrongd) is not built, or when it was built
from another source tree than this one (its org.wentwrong.source label,
set by make image); make container-test builds the image first and sets
WENTWRONG_IMAGE_TEST=required, which turns those skips into failures and
does not compare the trees. Published ports are on 127.0.0.1 only.
"""

import glob
import os
import re
import shlex
import subprocess
import sys
import threading
import time
import unittest
import urllib.error

import deploy_util as du

IMAGE = os.environ.get("WENTWRONG_IMAGE", "wentwrongd")
REQUIRED = os.environ.get("WENTWRONG_IMAGE_TEST") == "required"
EXTRA_CA_DIR = os.environ.get("WENTWRONG_EXTRA_CA_DIR", "/usr/local/share/ca-certificates")
# ep004 has 124 steps (tests/deploy/container_test.py uses it the same way).
EP004 = os.path.join(du.SAMPLE, "episodes", "ep004-dis-pick.jsonl")


def engine_words(*args):
    ran = subprocess.run([du.source("scripts", "container-engine.sh"), *args],
                         capture_output=True, text=True, timeout=60)
    return ran.returncode, shlex.split(ran.stdout), ran.stderr.strip()


def source_tree():
    """What scripts/image.sh writes into the org.wentwrong.source label."""
    def git(*args):
        return subprocess.run(["git", "-C", du.SOURCE_DIR, *args], capture_output=True,
                              text=True, timeout=60)
    tree = git("rev-parse", "HEAD^{tree}")
    if tree.returncode != 0:
        return "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    return tree.stdout.strip() + ("-dirty" if dirty else "")


def why_not_runnable(image, make):
    """None when `image` can be run here, else the reason (`make`: the
    make target that builds it)."""
    status, engine, error = engine_words()
    if status != 0:
        return error or "no container engine"
    inspect = subprocess.run(
        engine + ["image", "inspect", "--format",
                  '{{index .Config.Labels "org.wentwrong.source"}}', image],
        capture_output=True, text=True, timeout=60)
    if inspect.returncode != 0:
        return (f"the image {image} is not built ({' '.join(engine)}); make {make} builds it "
                f"(20 to 40 minutes cold)")
    label = inspect.stdout.strip()
    if not REQUIRED and label != source_tree():
        return (f"the image {image} was built from source tree {label}, this is "
                f"{source_tree()}: make {make} rebuilds it")
    return None


REASON = why_not_runnable(IMAGE, "image")


class Container:
    """One container of IMAGE, started detached on free loopback ports with
    a read-only root and removed on exit."""

    def __init__(self, *args, env=None):
        _, self.engine, _ = engine_words()
        _, self.limits, _ = engine_words("--limits")
        self.name = f"wentwrong-image-test-{os.getpid()}-{time.monotonic_ns()}"
        self.grpc_port, self.http_port = du.free_port(), du.free_port()
        self.args, self.env = list(args), dict(env or {})

    def run(self, *args, timeout=120, check=True):
        ran = subprocess.run(self.engine + list(args), capture_output=True, text=True,
                             timeout=timeout)
        if check and ran.returncode != 0:
            raise AssertionError(f"{' '.join(self.engine + list(args))}: exit "
                                 f"{ran.returncode}\n{ran.stdout}{ran.stderr}")
        return ran

    def __enter__(self):
        variables = [f"--env={k}={v}" for k, v in self.env.items()]
        self.run("run", "--detach", "--name", self.name, "--read-only", *self.limits,
                 "--publish", f"127.0.0.1:{self.grpc_port}:50051",
                 "--publish", f"127.0.0.1:{self.http_port}:8080", *variables, IMAGE,
                 *self.args)
        return self

    def __exit__(self, *unused):
        self.run("kill", self.name, check=False)
        self.run("rm", "--force", self.name, check=False)

    def logs(self):
        ran = self.run("logs", self.name, check=False)
        return ran.stdout + ran.stderr

    def inspect(self, template):
        return self.run("inspect", "--format", template, self.name).stdout.strip()

    def wait_ready(self, seconds=120):
        """Waits for /readyz to answer 200 through the published port."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.inspect("{{.State.Running}}") != "true":
                raise AssertionError(f"the container stopped:\n{self.logs()}")
            try:
                status, body = du.http_get(self.http_port, "/readyz", timeout=2)
                if status == 200:
                    return body
            except (OSError, urllib.error.URLError):
                pass
            time.sleep(0.2)
        raise AssertionError(f"/readyz not 200 after {seconds} s:\n{self.logs()}")

    def health(self):
        """The HEALTHCHECK's verdict: podman runs it on request (without
        systemd nothing runs it on a timer), docker's daemon by itself."""
        if os.path.basename(self.engine[0]) == "podman":
            ran = self.run("healthcheck", "run", self.name, check=False)
            if ran.returncode != 0:
                return f"unhealthy: {ran.stdout}{ran.stderr}"
        deadline = time.monotonic() + 60
        while True:
            status = self.inspect("{{.State.Health.Status}}")
            if status != "starting" or time.monotonic() > deadline:
                return status
            time.sleep(1)


@unittest.skipIf(REASON is not None and not REQUIRED, REASON)
class ImageTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if REASON is not None:
            raise AssertionError(f"WENTWRONG_IMAGE_TEST=required: {REASON}")

    def test_serves_drains_and_exits_zero(self):
        with Container(env={"WENTWRONG_DRAIN_TIMEOUT": "60"}) as box:
            self.assertEqual(box.wait_ready(), "ready\n")
            self.assertEqual(box.health(), "healthy")
            # The image's user, and a root filesystem it cannot write.
            self.assertEqual(box.run("exec", box.name, "id", "-u").stdout.strip(), "65532")
            self.assertEqual(box.inspect("{{.HostConfig.ReadonlyRootfs}}"), "true")
            # As root, so that only the read-only mount can refuse it.
            wrote = box.run("exec", "--user", "0", box.name, "touch", "/opt/wentwrong/x",
                            check=False)
            self.assertNotEqual(wrote.returncode, 0)
            self.assertIn("Read-only file system", wrote.stderr)

            # The sample through the published port: every episode streamed
            # and identified at its End.
            replayed = du.replay(box.grpc_port)
            output = replayed.stdout + replayed.stderr
            self.assertEqual(replayed.returncode, 0, output)
            episodes = len(glob.glob(os.path.join(du.SAMPLE, "episodes", "*.jsonl")))
            self.assertEqual(episodes, 9)
            self.assertIn(f"== summary: {episodes} episodes streamed, 0 failed", output)
            self.assertNotIn("no identification at End", output)
            self.assertEqual(len(re.findall(r"(?m)^  \d+ steps answered", output)), episodes,
                             output)

            status, metrics = du.http_get(box.http_port, "/metrics")
            self.assertEqual(status, 200)
            self.assertEqual(du.metric_sum(metrics, "wentwrong_episodes_total"), episodes,
                             metrics[:2000])
            self.assertGreater(du.metric_sum(metrics, "wentwrong_observations_total"), 0)

            # SIGTERM while an episode streams in real time (ep004: 12 s at
            # 10 Hz, sent at twice its speed): /readyz says draining, the
            # stream ends with its identification, the container exits 0.
            streamed = {}
            streaming = threading.Thread(target=lambda: streamed.update(
                ran=du.replay(box.grpc_port, "--realtime", "--speed", "2",
                              "--max-attempts", "1", EP004)))
            streaming.start()
            deadline = time.monotonic() + 30
            while (du.metric_sum(du.http_get(box.http_port, "/metrics")[1],
                                 "wentwrong_active_sessions") < 1
                   and time.monotonic() < deadline):
                time.sleep(0.1)
            time.sleep(1)
            box.run("kill", "--signal", "TERM", box.name)
            status, body = None, ""
            deadline = time.monotonic() + 10
            while status != 503 and time.monotonic() < deadline:
                status, body = du.http_get(box.http_port, "/readyz")
            self.assertEqual((status, body.strip()), (503, "draining"))
            streaming.join(timeout=90)
            self.assertFalse(streaming.is_alive())
            ran = streamed["ran"]
            self.assertEqual(ran.returncode, 0, ran.stdout + ran.stderr)
            self.assertIn("== summary: 1 episodes streamed, 0 failed", ran.stdout)
            waited = box.run("wait", box.name, timeout=90)
            self.assertEqual(waited.stdout.strip().splitlines()[-1], "0", box.logs())
            self.assertIn("drain", box.logs().lower())

    def test_variables_reach_the_server(self):
        # WENTWRONG_MAX_STEPS=100: 24 of ep004's 124 steps are refused.
        with Container(env={"WENTWRONG_MAX_STEPS": "100"}) as box:
            box.wait_ready()
            replayed = du.replay(box.grpc_port, EP004)
            self.assertEqual(replayed.returncode, 1, replayed.stdout + replayed.stderr)
            metrics = du.http_get(box.http_port, "/metrics")[1]
            self.assertEqual(du.metric_sum(metrics, "wentwrong_requests_refused_total",
                                           code="RESOURCE_EXHAUSTED"), 24)
            self.assertEqual(du.metric_sum(metrics, "wentwrong_observations_total"), 100)
        # A variable naming no flag stops the container, naming it.
        with Container(env={"WENTWRONG_MAX_SESSION": "5"}) as box:
            waited = box.run("wait", box.name, timeout=60)
            self.assertEqual(waited.stdout.strip().splitlines()[-1], "2")
            self.assertIn("WENTWRONG_MAX_SESSION names no wentwrongd flag", box.logs())

    def test_every_library_resolves_without_mesa(self):
        _, engine, _ = engine_words()
        _, limits, _ = engine_words("--limits")
        ldd = subprocess.run(engine + ["run", "--rm", *limits, "--entrypoint", "ldd", IMAGE,
                                       "/usr/local/bin/wentwrongd"],
                             capture_output=True, text=True, timeout=120)
        self.assertEqual(ldd.returncode, 0, ldd.stderr)
        self.assertIn("libGLX.so.0 => ", ldd.stdout)  # OpenCV core's, from libglx0
        self.assertNotIn("not found", ldd.stdout)
        installed = subprocess.run(
            engine + ["run", "--rm", *limits, "--entrypoint", "dpkg-query", IMAGE, "-W",
                      "-f", "${db:Status-Abbrev} ${Package}\n"],
            capture_output=True, text=True, timeout=120).stdout
        packages = {line.split()[1] for line in installed.splitlines()
                    if line.startswith("ii")}
        self.assertIn("wentwrong-no-glx-vendor", packages)
        self.assertIn("libglx0", packages)
        for mesa in ("libglx-mesa0", "libgl1-mesa-dri", "libllvm15"):
            self.assertNotIn(mesa, packages)

    def test_no_extra_ca_certificate_in_the_image(self):
        certificates = sorted(glob.glob(os.path.join(EXTRA_CA_DIR, "**", "*.crt"),
                                        recursive=True))
        if not certificates:
            self.skipTest(f"this machine trusts no extra CA certificates ({EXTRA_CA_DIR})")
        # A line of each certificate's base64 body, looked for in every file.
        lines = []
        for path in certificates:
            body = [line.strip() for line in du.read(path).splitlines()
                    if line.strip() and "-----" not in line]
            lines.append(body[len(body) // 2])
        _, engine, _ = engine_words()
        _, limits, _ = engine_words("--limits")
        patterns = [arg for line in lines for arg in ("-e", line)]
        found = subprocess.run(
            engine + ["run", "--rm", *limits, "--user", "0", "--entrypoint", "grep", IMAGE,
                      "-rlF",
                      *patterns, "/", "--exclude-dir=proc", "--exclude-dir=sys",
                      "--exclude-dir=dev"], capture_output=True, text=True, timeout=300)
        # grep: 1 is "nothing found", 0 found, 2 an error.
        self.assertEqual(found.returncode, 1, found.stdout + found.stderr)
        listed = subprocess.run(
            engine + ["run", "--rm", *limits, "--entrypoint", "ls", IMAGE, "-A",
                      EXTRA_CA_DIR], capture_output=True, text=True, timeout=120)
        self.assertEqual(listed.stdout.strip(), "", listed.stdout + listed.stderr)


if __name__ == "__main__":
    if REASON is not None and not REQUIRED:
        # ctest's SKIP_RETURN_CODE (tests/deploy/CMakeLists.txt): Skipped, with this line.
        print(f"image_test: skipped: {REASON}")
        sys.exit(77)
    unittest.main()
