"""Failover without loss: two wentwrongd behind Debian's nginx (grpc_pass),
a paced replay of the sample episodes through nginx, one replica killed
with SIGKILL while its streams run. Every episode still ends with the
identification an uninterrupted run gives, every step is answered exactly
once, and some episodes were resumed on the other replica
(clients/cpp/resilient_stream.h, Start.options.resume)."""

import collections
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import unittest

import deploy_util as du

RENDER = du.source("deploy", "nginx", "render.sh")
NGINX = shutil.which("nginx") or "/usr/sbin/nginx"
SPEED = 5  # the longest sample episode (38.5 s) takes under 8 s


def read_answers(path):
    """The --answers-out lines of `path`, grouped by episode."""
    by_episode = collections.defaultdict(list)
    with open(path) as f:
        for line in f:
            answer = json.loads(line)
            by_episode[answer["episode"]].append(answer)
    return by_episode


def summary(answers):
    """What must not change across a failover: the steps answered (in
    order), the identifications (trigger, cause, steps) and the errors."""
    return {
        "sessions": sum(a["kind"] == "session" for a in answers),
        "steps": [a["step"] for a in answers if a["kind"] == "step"],
        "identifications": [(a["trigger"], a["cause"], a["steps"])
                            for a in answers if a["kind"] == "identification"],
        "errors": [(a["seq"], a["code"], a["field"])
                   for a in answers if a["kind"] == "error"],
    }


class FailoverTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="wentwrong-failover-test-")
        self.addCleanup(shutil.rmtree, self.dir, True)
        # Run as root, nginx's workers run as nobody: let them reach tmp/.
        os.chmod(self.dir, 0o755)
        with open(os.path.join(du.SAMPLE, "manifest.jsonl")) as f:
            self.episodes = {json.loads(line)["id"]: json.loads(line)["steps"]
                             for line in f if line.strip()}

    def start_nginx(self, a, b):
        grpc_port, http_port = du.free_port(), du.free_port()
        rendered = subprocess.run(
            [RENDER, self.dir, str(grpc_port), str(http_port),
             f"127.0.0.1:{a.grpc_port},127.0.0.1:{b.grpc_port}",
             f"127.0.0.1:{a.http_port},127.0.0.1:{b.http_port}"],
            capture_output=True, text=True, timeout=30)
        self.assertEqual(rendered.returncode, 0, rendered.stderr)
        config = du.read(os.path.join(self.dir, "nginx.conf"))
        # nginx itself must never send a stream it has begun to another
        # replica: only the client can resume it (non_idempotent would let
        # nginx retry a POST, which every gRPC call is).
        next_upstream = re.findall(r"^\s*grpc_next_upstream\s+([^;]*);", config, re.M)
        self.assertTrue(next_upstream, config)
        for value in next_upstream:
            self.assertNotIn("non_idempotent", value)
        self.nginx_log = os.path.join(self.dir, "nginx.log")
        with open(self.nginx_log, "w") as log:
            nginx = subprocess.Popen(
                [NGINX, "-e", "stderr", "-p", self.dir, "-c",
                 os.path.join(self.dir, "nginx.conf")],
                stdout=log, stderr=subprocess.STDOUT)
        self.addCleanup(lambda: (nginx.terminate(), nginx.wait(timeout=30)))
        self.assertTrue(du.wait_for_port(grpc_port, nginx), du.read(self.nginx_log))
        return grpc_port

    def test_a_replica_killed_mid_episode_loses_no_answer(self):
        reference_file = os.path.join(self.dir, "reference.jsonl")
        answers_file = os.path.join(self.dir, "answers.jsonl")
        with du.Wentwrongd() as a, du.Wentwrongd() as b:
            # The uninterrupted run, straight to one replica.
            reference = du.replay(a.grpc_port, "--answers-out", reference_file,
                                  "--parallel", "3", du.SAMPLE)
            self.assertEqual(reference.returncode, 0,
                             reference.stdout + reference.stderr)
            want = {e: summary(answers)
                    for e, answers in read_answers(reference_file).items()}
            self.assertEqual(set(want), set(self.episodes))
            for episode, steps in self.episodes.items():
                self.assertEqual(want[episode]["steps"], list(range(steps)))
            before = [du.metric_sum(r.metrics(), "wentwrong_episodes_total")
                      for r in (a, b)]

            grpc_port = self.start_nginx(a, b)
            replay = subprocess.Popen(
                [du.binary("wentwrong"), "replay", "--server",
                 f"127.0.0.1:{grpc_port}", "--realtime", "--speed", str(SPEED),
                 "--parallel", str(len(self.episodes)), "--answers-out",
                 answers_file, "--initial-backoff", "0.05", du.SAMPLE],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                env=du.clean_env())
            try:
                # Every episode streaming and a few steps in: then kill the
                # replica that holds the most streams.
                deadline = time.monotonic() + 20
                victim = None
                while time.monotonic() < deadline and replay.poll() is None:
                    active = [du.metric_sum(r.metrics(), "wentwrong_active_sessions")
                              for r in (a, b)]
                    steps = (du.read(answers_file).count('"kind":"step"')
                             if os.path.exists(answers_file) else 0)
                    if sum(active) == len(self.episodes) and steps >= 20 * len(self.episodes):
                        victim = a if active[0] >= active[1] else b
                        break
                    time.sleep(0.05)
                self.assertIsNotNone(victim, "the episodes did not all start")
                killed_streams = du.metric_sum(victim.metrics(),
                                               "wentwrong_active_sessions")
                self.assertGreater(killed_streams, 0)
                victim.process.send_signal(signal.SIGKILL)
                victim.process.wait(timeout=10)
                out, err = replay.communicate(timeout=60)
            finally:
                if replay.poll() is None:
                    replay.kill()
                    replay.wait()
            self.assertEqual(replay.returncode, 0, out + err + du.read(self.nginx_log))
            survivor = b if victim is a else a
            resumed = du.metric_sum(survivor.metrics(), "wentwrong_streams_resumed_total")

        got = read_answers(answers_file)
        self.assertEqual(set(got), set(self.episodes))
        resumed_episodes = 0
        for episode, answers in got.items():
            with self.subTest(episode=episode):
                # The same answers, each once: every step 0..n-1 in order,
                # one SessionInfo, the same identifications, no duplicate.
                self.assertEqual(summary(answers), want[episode])
                attempts = {a["attempt"] for a in answers}
                resumed_episodes += max(attempts) > 1
        # The killed replica's streams were resumed on the other one.
        self.assertGreater(resumed_episodes, 0)
        self.assertGreaterEqual(resumed, resumed_episodes)
        self.assertIn("; resumed", out)
        self.assertEqual(before[0] + before[1], len(self.episodes))


if __name__ == "__main__":
    unittest.main()
