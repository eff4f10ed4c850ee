"""Failover against real wentwrongd processes: a replica SIGKILLed or
drained mid-episode and the stream resumed on the other, the caller seeing
every answer of an uninterrupted run exactly once; bounded retries when
every target is dead; statuses that are not retried."""

import os
import re
import shutil
import socket
import tempfile
import unittest
import urllib.request

import grpc

import wentwrong_client as ww
from live_server import LiveServer
from live_server import MODELS_DIR
from live_server import SAMPLE_DIR
from wentwrong.v1 import service_pb2

SAMPLE = None
# Robot time runs this many times faster than the recorded times: the
# sample episodes (12 to 38 s) take 1.2 to 4 s, so the client is still
# sending when a replica is killed after the first answers.
SPEED = 10
FAST = ww.RetryPolicy(initial_backoff=0.05, max_backoff=0.2)


def setUpModule():
    global SAMPLE
    SAMPLE = ww.read_dataset(SAMPLE_DIR)


def free_port():
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def metric(server, name):
    """The value of one sample of a server's /metrics."""
    url = f"http://127.0.0.1:{server.http_port}/metrics"
    with urllib.request.urlopen(url) as page:
        text = page.read().decode()
    match = re.search(r"^" + re.escape(name) + r" (\S+)$", text, re.MULTILINE)
    if match is None:
        raise AssertionError(f"{name} is not on /metrics")
    return float(match.group(1))


def servers(test, count, *flags):
    started = []
    for _ in range(count):
        server = LiveServer(*flags).start()
        test.addCleanup(server.stop)
        started.append(server)
    return started


class FailoverTest(unittest.TestCase):

    def reference(self, target, episode, **options):
        """The answers of an uninterrupted stream of `episode`."""
        with ww.Client(target, timeout=60) as client:
            return list(client.stream_episode(episode, **options))

    def stream_and_kill(self, client, requests, victim, after, how,
                        **options):
        """Streams `requests` and ends `victim` (how: "kill" or "drain")
        once `after` answers have arrived; the answers and the stream."""
        stream = client.stream_episode(requests, realtime=True, speed=SPEED,
                                       **options)
        answers = []
        for response in stream:
            answers.append(response)
            if len(answers) == after:
                if how == "kill":
                    victim.kill()
                else:
                    victim.process.send_signal(15)  # SIGTERM: a drain
        return answers, stream

    def test_a_replica_killed_mid_episode(self):
        first, second = servers(self, 2)
        episode = SAMPLE.episodes[3]  # anomalous: a detection mid-way
        expected = self.reference(second.target, episode, plan_events=True)
        detection = next(i for i, r in enumerate(expected)
                         if r.HasField("identification"))
        self.assertLess(detection, len(expected) - 1)
        # Killed before and right after the detection's Identification:
        # the resumed stream must not lose or repeat it.
        for after in (detection - 3, detection + 1):
            with self.subTest(after=after):
                if first.process.poll() is not None:
                    first.start()
                client = ww.Client([first.target, second.target],
                                   timeout=60, retry=FAST)
                self.addCleanup(client.close)
                resumed = metric(second, "wentwrong_streams_resumed_total")
                answers, stream = self.stream_and_kill(
                    client, episode, first, after, "kill", plan_events=True)
                self.assertEqual(stream.attempts, 2)
                self.assertEqual(
                    metric(second, "wentwrong_streams_resumed_total"),
                    resumed + 1)
                (failure,) = stream.failures
                self.assertEqual(failure.target, first.target)
                self.assertEqual(failure.code, grpc.StatusCode.UNAVAILABLE)
                self.assertEqual(stream.target, second.target)
                # Every answer once, in order, as without the kill.
                self.assertEqual(answers, expected)
                self.assertEqual(answers[-1].identification.cause,
                                 episode.info.cause)

    def test_every_sample_episode_survives_a_kill(self):
        first, second = servers(self, 2)
        for episode in SAMPLE.episodes:
            with self.subTest(episode=episode.id):
                expected = self.reference(second.target, episode)
                if first.process.poll() is not None:
                    first.start()
                client = ww.Client([first.target, second.target],
                                   timeout=60, retry=FAST)
                self.addCleanup(client.close)
                answers, stream = self.stream_and_kill(
                    client, episode, first, len(expected) // 3, "kill")
                self.assertEqual(stream.attempts, 2)
                self.assertEqual(answers, expected)
                steps = [r.step.step for r in answers if r.HasField("step")]
                self.assertEqual(steps, list(range(len(episode.steps))))

    def test_a_live_robot_resumed_on_another_replica(self):
        first, second = servers(self, 2)
        episode = SAMPLE.episodes[1]
        requests = ww.episode_requests(episode)
        expected = self.reference(second.target, requests)

        def robot():  # one request at a time, kept only by the client
            for request in requests:
                copy = service_pb2.EpisodeRequest()
                copy.CopyFrom(request)
                yield copy

        with ww.Client([first.target, second.target], timeout=60,
                       retry=FAST) as client:
            answers, stream = self.stream_and_kill(client, robot(), first,
                                                   40, "kill")
            self.assertEqual(stream.attempts, 2)
            self.assertEqual(answers, expected)
            client.wait_until_ready(10)  # one replica is enough
            # run_episode collects the same and says how it went; the
            # Client starts it on the replica that answered last.
            again = client.run_episode(ww.episode_requests(episode))
            self.assertEqual(again.attempts, 1)
            self.assertEqual(again.failures, [])
            self.assertEqual(again.steps, [r.step for r in expected
                                           if r.HasField("step")])

    def test_a_draining_replica_and_its_retry_hint(self):
        (second,) = servers(self, 1)
        (first,) = servers(self, 1, "--drain-timeout=0.2")
        episode = SAMPLE.episodes[0]
        expected = self.reference(second.target, episode)
        with ww.Client([first.target, second.target], timeout=60,
                       retry=FAST) as client:
            answers, stream = self.stream_and_kill(client, episode, first,
                                                   20, "drain")
        self.assertEqual(answers, expected)
        (failure,) = stream.failures
        self.assertEqual(failure.code, grpc.StatusCode.UNAVAILABLE)
        self.assertIn("draining", failure.details)
        # The server's grpc-retry-pushback-ms (1000) beats the backoff.
        self.assertGreaterEqual(failure.wait, 1.0)

    def test_a_replica_with_another_model_version(self):
        # The shipped model set copied under another version name: the
        # answers could differ, so the resumed Start is refused.
        folder = tempfile.mkdtemp(prefix="wentwrong-py-models-")
        self.addCleanup(shutil.rmtree, folder)
        (version,) = os.listdir(os.path.join(MODELS_DIR, "default"))
        copy = os.path.join(folder, "default", "29991231T000000.000Z")
        shutil.copytree(os.path.join(MODELS_DIR, "default", version), copy)
        manifest = os.path.join(copy, "MANIFEST")
        with open(manifest) as f:
            text = f.read().replace(version, "29991231T000000.000Z")
        with open(manifest, "w") as f:
            f.write(text)
        (first,) = servers(self, 1)
        second = LiveServer(models=folder).start()
        self.addCleanup(second.stop)
        with ww.Client([first.target, second.target], timeout=30,
                       retry=FAST) as client:
            with self.assertRaises(ww.StreamError) as caught:
                self.stream_and_kill(client, SAMPLE.episodes[0], first, 20,
                                     "kill")
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.FAILED_PRECONDITION)
        self.assertEqual(error.attempts, 2)
        self.assertEqual(error.target, second.target)
        self.assertIn(version, error.details)
        self.assertIn("29991231T000000.000Z", error.details)

    def test_a_target_that_never_answers_the_connection(self):
        # A socket that listens but never speaks: TCP connects, HTTP/2
        # never does; the attempt gives up after connect_timeout.
        silent = socket.socket()
        self.addCleanup(silent.close)
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        black_hole = f"127.0.0.1:{silent.getsockname()[1]}"
        (live,) = servers(self, 1)
        policy = ww.RetryPolicy(connect_timeout=0.3, initial_backoff=0.01)
        episode = SAMPLE.episodes[0]
        with ww.Client([black_hole, live.target], timeout=30,
                       retry=policy) as client:
            answers = client.run_episode(episode)
            self.assertEqual(answers.attempts, 2)
            (failure,) = answers.failures
            self.assertEqual(failure.target, black_hole)
            self.assertEqual(failure.code, grpc.StatusCode.UNAVAILABLE)
            self.assertEqual(failure.details, f"not connected to {black_hole} "
                             "within 0.3 s (RetryPolicy.connect_timeout)")
            self.assertEqual(answers.final_identification.cause,
                             episode.info.cause)
        with ww.Client(black_hole, timeout=30, retry=ww.RetryPolicy(
                max_attempts=2, connect_timeout=0.2,
                initial_backoff=0.01)) as client:
            with self.assertRaises(ww.ServerError) as caught:
                client.list_models()
            self.assertEqual(caught.exception.attempts, 2)
            self.assertIn("within 0.2 s (RetryPolicy.connect_timeout)",
                          str(caught.exception))

    def test_every_target_dead(self):
        dead = [f"127.0.0.1:{free_port()}", f"127.0.0.1:{free_port()}"]
        policy = ww.RetryPolicy(max_attempts=3, initial_backoff=0.01,
                                max_backoff=0.02)
        with ww.Client(dead, timeout=30, retry=policy) as client:
            with self.assertRaises(ww.StreamError) as caught:
                list(client.stream_episode(SAMPLE.episodes[0]))
            error = caught.exception
            self.assertEqual(error.code, grpc.StatusCode.UNAVAILABLE)
            self.assertEqual(error.attempts, 3)
            self.assertEqual([f.target for f in error.failures], dead)
            self.assertEqual(error.target, dead[0])  # round-robin
            self.assertEqual(error.last_answered_seq, 0)
            text = str(error)
            self.assertRegex(text, r"^StreamEpisode to 127\.0\.0\.1:\d+ "
                             r"failed: UNAVAILABLE: .* after 3 attempts "
                             r"\(earlier: 127\.0\.0\.1:\d+ UNAVAILABLE: .*; "
                             r"127\.0\.0\.1:\d+ UNAVAILABLE: .*\); "
                             r"RetryPolicy\.max_attempts is 3$")
            with self.assertRaisesRegex(
                    ww.ServerError, r"^connect to 127\.0\.0\.1:\d+, "
                    r"127\.0\.0\.1:\d+ failed: UNAVAILABLE: not connected "
                    r"within 0\.2 s$"):
                client.wait_until_ready(0.2)
            with self.assertRaises(ww.ServerError) as caught:
                client.list_models()
            self.assertEqual(caught.exception.attempts, 3)
            self.assertIn("after 3 attempts", str(caught.exception))

    def test_killed_with_no_replica_left(self):
        first, second = servers(self, 2)
        second.kill()
        episode = SAMPLE.episodes[2]
        policy = ww.RetryPolicy(max_attempts=4, initial_backoff=0.01,
                                max_backoff=0.02)
        with ww.Client([first.target, second.target], timeout=30,
                       retry=policy) as client:
            with self.assertRaises(ww.StreamError) as caught:
                self.stream_and_kill(client, episode, first, 30, "kill")
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.UNAVAILABLE)
        self.assertEqual(error.attempts, 4)
        self.assertEqual(error.episode_id, episode.id)
        self.assertGreaterEqual(error.last_answered_seq, 29)
        self.assertIn("RetryPolicy.max_attempts is 4", str(error))

    def test_too_long_to_resume(self):
        first, second = servers(self, 2)
        policy = ww.RetryPolicy(initial_backoff=0.01, max_kept_requests=10)
        with ww.Client([first.target, second.target], timeout=30,
                       retry=policy) as client:
            with self.assertRaises(ww.StreamError) as caught:
                self.stream_and_kill(client, SAMPLE.episodes[0], first, 20,
                                     "kill")
        error = caught.exception
        self.assertEqual(error.attempts, 1)
        self.assertRegex(str(error), r"cannot resume: \d+ requests sent, "
                         r"more than the 10 kept "
                         r"\(RetryPolicy\.max_kept_requests\)$")

    def test_without_retries(self):
        first, second = servers(self, 2)
        with ww.Client([first.target, second.target], timeout=30,
                       retry=ww.NO_RETRY) as client:
            with self.assertRaises(ww.StreamError) as caught:
                self.stream_and_kill(client, SAMPLE.episodes[0], first, 20,
                                     "kill")
        self.assertEqual(caught.exception.code, grpc.StatusCode.UNAVAILABLE)
        self.assertEqual(caught.exception.attempts, 1)
        self.assertNotIn("attempts", str(caught.exception))

    def test_the_servers_own_verdicts_are_not_retried(self):
        first, second = servers(self, 2)
        with ww.Client([first.target, second.target], timeout=30,
                       retry=FAST) as client:
            with self.assertRaises(ww.StreamError) as caught:
                list(client.stream_episode(SAMPLE.episodes[0],
                                           model_set="nope"))
            self.assertEqual(caught.exception.code,
                             grpc.StatusCode.NOT_FOUND)
            self.assertEqual(caught.exception.attempts, 1)
            self.assertEqual(caught.exception.target, first.target)


if __name__ == "__main__":
    unittest.main()
