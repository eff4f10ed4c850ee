"""The client against a live wentwrongd on the shipped models/: the nine
sample episodes streamed and identified, Identify against the stream, and
errors surfacing as exceptions that say what is wrong."""

import re
import socket
import threading
import time
import unittest
import urllib.request

import grpc

import wentwrong_client as ww
from live_server import LiveServer
from live_server import SAMPLE_DIR
from wentwrong.v1 import service_pb2

SERVER = None
SAMPLE = None


def setUpModule():
    global SERVER, SAMPLE
    SAMPLE = ww.read_dataset(SAMPLE_DIR)
    SERVER = LiveServer().start()


def tearDownModule():
    SERVER.stop()


def kinds(responses):
    return [r.WhichOneof("kind") for r in responses]


class StreamTest(unittest.TestCase):

    def setUp(self):
        self.client = ww.Client(SERVER.target, timeout=30)
        self.addCleanup(self.client.close)

    def test_lists_the_shipped_model_set(self):
        (model_set,) = self.client.list_models()
        self.assertEqual(model_set.name, "default")
        self.assertTrue(model_set.is_default)
        self.assertEqual(list(model_set.classes),
                         ["SAFE", "LOC", "DIS", "UNB"])
        self.assertEqual([e.engine for e in model_set.engines],
                         ["lstm", "hmm", "crf-lbfgs", "crf-arow", "forest"])

    def test_the_nine_sample_episodes(self):
        self.assertEqual(len(SAMPLE.episodes), 9)
        for episode in SAMPLE.episodes:
            with self.subTest(episode=episode.id):
                responses = list(self.client.stream_episode(episode))
                n = len(episode.steps)
                self.assertEqual(responses[0].WhichOneof("kind"), "session")
                self.assertEqual(responses[0].seq, 1)
                session = responses[0].session
                self.assertEqual(session.episode_id, episode.id)
                steps = [r for r in responses if r.HasField("step")]
                self.assertEqual([r.step.step for r in steps], list(range(n)))
                self.assertEqual([r.seq for r in steps], list(range(2, n + 2)))
                for r in steps:
                    self.assertEqual(len(r.step.engines), len(session.engines))
                    for e in r.step.engines:
                        self.assertEqual(len(e.probabilities),
                                         len(session.classes))
                self.assertNotIn("error", kinds(responses))
                final = responses[-1]
                self.assertEqual(final.seq, n + 2)  # End's
                self.assertEqual(final.identification.trigger,
                                 service_pb2.Identification.TRIGGER_END)
                self.assertEqual(final.identification.steps, n)
                # The shipped models identify every sample episode
                # (docs/clients.md: consensus 9/9), and detect exactly the
                # anomalous ones.
                self.assertEqual(final.identification.cause,
                                 episode.info.cause)
                anomalous = episode.info.cause != SAMPLE.safe_class
                self.assertEqual(
                    final.identification.HasField("detection"), anomalous)
                detections = [r for r in responses
                              if r.HasField("identification") and
                              r.identification.trigger ==
                              service_pb2.Identification.TRIGGER_DETECTION]
                self.assertEqual(len(detections), 1 if anomalous else 0)
                for d in detections:  # right after the step that fired it
                    before = responses[responses.index(d) - 1]
                    self.assertTrue(before.step.detected)
                    self.assertEqual(d.seq, before.seq)
                # The whole-episode call gives exactly the same answers.
                identified = self.client.identify(episode)
                self.assertEqual(identified.session, session)
                self.assertEqual(identified.identifications[-1],
                                 final.identification)
                self.assertEqual(list(identified.identifications),
                                 [r.identification for r in responses
                                  if r.HasField("identification")])

    def test_identify_equals_the_stream_with_plan_events(self):
        for episode in (SAMPLE.episodes[1], SAMPLE.episodes[3]):
            with self.subTest(episode=episode.id):
                answers = self.client.run_episode(episode, plan_events=True)
                response = self.client.identify(episode, plan_events=True)
                self.assertEqual(len(answers.errors), 0)
                self.assertEqual(len(response.errors), 0)
                self.assertEqual(response.session, answers.session)
                self.assertEqual(list(response.identifications),
                                 answers.identifications)
                self.assertEqual(response.identifications[-1],
                                 answers.final_identification)
                self.assertEqual(answers.final_identification.cause,
                                 episode.info.cause)

    def test_identify_with_steps_and_from_requests(self):
        episode = SAMPLE.episodes[3]
        response = self.client.identify(episode, include_steps=True,
                                        engines=["crf-arow"])
        self.assertEqual(len(response.steps), len(episode.steps))
        self.assertEqual(list(response.session.engines), ["crf-arow"])
        again = self.client.identify(ww.episode_requests(
            episode, engines=["crf-arow"]))
        self.assertEqual(list(again.identifications),
                         list(response.identifications))

    def test_realtime_at_a_high_speed_sends_everything(self):
        episode = SAMPLE.episodes[3]  # 12.4 s of robot time: 0.06 s here
        answers = self.client.run_episode(episode, realtime=True, speed=200)
        self.assertEqual(len(answers.steps), len(episode.steps))
        self.assertEqual(answers.final_identification.cause,
                         episode.info.cause)

    def test_answers_come_while_the_episode_is_still_being_sent(self):
        episode = SAMPLE.episodes[0]
        requests = ww.episode_requests(episode)
        first_step = threading.Event()
        sent_before_first_step = []

        def robot():
            yield requests[0]
            yield requests[1]
            # A live robot: the rest only once the first answer is back.
            if not first_step.wait(timeout=20):
                return
            sent_before_first_step.append(2)
            yield from requests[2:]

        answers = ww.EpisodeAnswers()
        for response in self.client.stream_episode(robot()):
            if response.HasField("step"):
                first_step.set()
            answers.add(response)
        self.assertEqual(sent_before_first_step, [2])
        self.assertEqual(len(answers.steps), len(episode.steps))
        self.assertEqual(answers.final_identification.cause,
                         episode.info.cause)


class ErrorTest(unittest.TestCase):

    def setUp(self):
        self.client = ww.Client(SERVER.target, timeout=30)
        self.addCleanup(self.client.close)
        self.episode = SAMPLE.episodes[0]

    def test_an_unknown_model_set(self):
        with self.assertRaises(ww.StreamError) as caught:
            list(self.client.stream_episode(self.episode, model_set="nope"))
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.NOT_FOUND)
        self.assertEqual(error.episode_id, self.episode.id)
        self.assertEqual(error.last_answered_seq, 0)
        self.assertRegex(str(error), r"StreamEpisode to 127\.0\.0\.1:\d+ "
                         r'failed: NOT_FOUND: model set "nope" .*default')
        with self.assertRaises(ww.ServerError) as caught:
            self.client.identify(self.episode, model_set="nope")
        self.assertEqual(caught.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn('model set "nope"', str(caught.exception))

    def test_an_unknown_engine(self):
        with self.assertRaises(ww.StreamError) as caught:
            list(self.client.stream_episode(self.episode, engines=["svm"]))
        self.assertEqual(caught.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn("svm", str(caught.exception))

    def test_an_observation_before_start(self):
        requests = ww.episode_requests(self.episode)[1:]
        with self.assertRaises(ww.StreamError) as caught:
            list(self.client.stream_episode(requests))
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.FAILED_PRECONDITION)
        self.assertIn("seq 2: the first request must be Start, got "
                      "observation", str(error))

    def test_a_refused_request_is_answered_and_the_session_goes_on(self):
        requests = ww.episode_requests(self.episode)
        repeated = service_pb2.EpisodeRequest()
        repeated.CopyFrom(requests[2])  # the second observation again
        requests.insert(3, repeated)
        for i, r in enumerate(requests):
            r.seq = i + 1
        answers = self.client.run_episode(requests)
        self.assertEqual(len(answers.errors), 1)
        refused = answers.errors[0]
        self.assertEqual(refused.seq, 4)
        self.assertEqual(refused.error.code, grpc.StatusCode.INVALID_ARGUMENT
                         .value[0])
        self.assertEqual(refused.error.field, "observation.t")
        self.assertEqual(len(answers.steps), len(self.episode.steps))
        self.assertEqual(answers.final_identification.steps,
                         len(self.episode.steps))

        with self.assertRaises(ww.RequestRefusedError) as caught:
            list(self.client.stream_episode(requests, raise_on_refusal=True))
        error = caught.exception
        self.assertEqual((error.seq, error.field), (4, "observation.t"))
        self.assertTrue(str(error).startswith(
            "request seq 4 refused: INVALID_ARGUMENT (observation.t): "),
            str(error))

    def test_no_server(self):
        with socket.socket() as s:  # a port nothing listens on
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        with ww.Client(f"127.0.0.1:{port}", timeout=10) as client:
            with self.assertRaises(ww.StreamError) as caught:
                list(client.stream_episode(self.episode))
            self.assertEqual(caught.exception.code,
                             grpc.StatusCode.UNAVAILABLE)
            self.assertIn(f"127.0.0.1:{port}", str(caught.exception))
            with self.assertRaises(ww.ServerError) as caught:
                client.wait_until_ready(timeout=0.2)
            self.assertIn("not connected within 0.2 s", str(caught.exception))

    def test_wrong_arguments_fail_before_anything_is_sent(self):
        with self.assertRaisesRegex(TypeError, r"requests\[1\] is a str"):
            self.client.stream_episode([service_pb2.EpisodeRequest(), "x"])
        with self.assertRaisesRegex(ValueError, "speed must be > 0"):
            self.client.stream_episode(self.episode, speed=0)
        with self.assertRaisesRegex(ValueError, "model_set apply to an "
                                    "Episode"):
            self.client.stream_episode([], model_set="default")
        with self.assertRaisesRegex(ValueError, "target must be"):
            ww.Client("")

    def test_a_request_generator_that_yields_a_wrong_type(self):
        def robot():
            yield ww.episode_requests(self.episode)[0]
            yield 42

        with self.assertRaisesRegex(TypeError, "request 1 is a int, not an "
                                    "EpisodeRequest"):
            list(self.client.stream_episode(robot()))

    def test_leaving_the_loop_early_cancels_the_stream(self):
        cancelled_before = metric('wentwrong_episodes_total{outcome="cancelled"}')
        for response in self.client.stream_episode(self.episode):
            if response.HasField("step"):
                break
        # The server sees the stream cancelled and closes its session.
        for _ in range(500):
            cancelled = metric('wentwrong_episodes_total{outcome="cancelled"}')
            if cancelled > cancelled_before:
                break
            time.sleep(0.01)
        self.assertEqual(cancelled, cancelled_before + 1)
        self.assertEqual(metric("wentwrong_active_sessions"), 0)


def metric(name):
    """The value of one sample of the server's /metrics."""
    with urllib.request.urlopen(
            f"http://127.0.0.1:{SERVER.http_port}/metrics") as page:
        text = page.read().decode()
    match = re.search(r"^" + re.escape(name) + r" (\S+)$", text, re.MULTILINE)
    if match is None:
        raise AssertionError(f"{name} is not on /metrics")
    return float(match.group(1))

if __name__ == "__main__":
    unittest.main()
