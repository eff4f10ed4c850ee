"""TLS, mutual TLS and bearer tokens against real wentwrongd processes,
with certificates the test makes (certs.py): runs that work, and the
exceptions of the ones that must not."""

import os
import subprocess
import sys
import unittest

import grpc

import wentwrong_client as ww
from certs import Certificates
from live_server import LiveServer
from live_server import SAMPLE_DIR

SAMPLE = None
CERTS = None
NO_RETRY = ww.NO_RETRY
TOKENS = """# name token scopes
robot-7 tok-robot-7-0123456789 stream
viewer tok-viewer-0123456789 read,metrics
ops tok-ops-0123456789 stream,read,metrics
"""


def setUpModule():
    global SAMPLE, CERTS
    SAMPLE = ww.read_dataset(SAMPLE_DIR)
    CERTS = Certificates()


def tearDownModule():
    CERTS.remove()


def server(test, *flags):
    started = LiveServer(*flags).start()
    test.addCleanup(started.stop)
    return started


def tls_flags(client_ca=False):
    flags = [f"--tls-cert={CERTS.path('server.pem')}",
             f"--tls-key={CERTS.path('server.key')}"]
    if client_ca:
        flags.append(f"--tls-client-ca={CERTS.path('ca.pem')}")
    return flags


def tokens_flag():
    path = CERTS.path("tokens.txt")
    with open(path, "w") as f:
        f.write(TOKENS)
    return f"--tokens-file={path}"


class TlsTest(unittest.TestCase):

    def assert_episode_identified(self, client):
        episode = SAMPLE.episodes[3]
        answers = client.run_episode(episode)
        self.assertEqual(len(answers.steps), len(episode.steps))
        self.assertEqual(answers.final_identification.cause,
                         episode.info.cause)
        self.assertEqual(client.identify(episode).identifications[-1],
                         answers.final_identification)

    def test_tls(self):
        live = server(self, *tls_flags())
        tls = ww.Tls(ca=CERTS.path("ca.pem"))
        with ww.Client(live.target, tls=tls, timeout=30) as client:
            client.wait_until_ready(10)
            self.assertEqual([m.name for m in client.list_models()],
                             ["default"])
            self.assert_episode_identified(client)
        # The CA given as PEM bytes, the name checked against "localhost".
        with open(CERTS.path("ca.pem"), "rb") as f:
            tls = ww.Tls(ca=f.read(), server_name="localhost")
        with ww.Client(live.target, tls=tls, timeout=30) as client:
            self.assertEqual(len(client.list_models()), 1)
        # Plaintext to a TLS server, or a server certificate of another CA:
        # no connection.
        for what, tls in (("plaintext", None),
                          ("another CA", ww.Tls(ca=CERTS.path(
                              "other-ca.pem")))):
            with self.subTest(client=what):
                with ww.Client(live.target, tls=tls, timeout=10,
                               retry=NO_RETRY) as client:
                    with self.assertRaises(ww.StreamError) as caught:
                        list(client.stream_episode(SAMPLE.episodes[0]))
                self.assertEqual(caught.exception.code,
                                 grpc.StatusCode.UNAVAILABLE)

    def test_a_name_the_certificate_lacks(self):
        live = server(self, *tls_flags())
        tls = ww.Tls(ca=CERTS.path("ca.pem"), server_name="wentwrong.example")
        with ww.Client(live.target, tls=tls, timeout=10,
                       retry=NO_RETRY) as client:
            with self.assertRaises(ww.ServerError) as caught:
                client.list_models()
        self.assertEqual(caught.exception.code, grpc.StatusCode.UNAVAILABLE)

    def test_mutual_tls(self):
        live = server(self, *tls_flags(client_ca=True))
        ca = CERTS.path("ca.pem")
        tls = ww.Tls(ca=ca, cert=CERTS.path("client.pem"),
                     key=CERTS.path("client.key"))
        with ww.Client(live.target, tls=tls, timeout=30) as client:
            self.assert_episode_identified(client)
        for what, tls in (
                ("no client certificate", ww.Tls(ca=ca)),
                ("a certificate of another CA", ww.Tls(
                    ca=ca, cert=CERTS.path("other-client.pem"),
                    key=CERTS.path("other-client.key")))):
            with self.subTest(client=what):
                with ww.Client(live.target, tls=tls, timeout=10,
                               retry=NO_RETRY) as client:
                    with self.assertRaises(ww.ServerError) as caught:
                        client.list_models()
                self.assertEqual(caught.exception.code,
                                 grpc.StatusCode.UNAVAILABLE)


class TokenTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.live = LiveServer(tokens_flag()).start()

    @classmethod
    def tearDownClass(cls):
        cls.live.stop()

    def client(self, token):
        client = ww.Client(self.live.target, token=token, timeout=30,
                           retry=NO_RETRY)
        self.addCleanup(client.close)
        return client

    def test_a_token_with_the_scope(self):
        episode = SAMPLE.episodes[1]
        answers = self.client("tok-robot-7-0123456789").run_episode(episode)
        self.assertEqual(answers.final_identification.cause,
                         episode.info.cause)
        models = self.client("tok-viewer-0123456789").list_models()
        self.assertEqual([m.name for m in models], ["default"])
        ops = self.client("tok-ops-0123456789")
        self.assertEqual(ops.identify(episode).identifications[-1],
                         answers.final_identification)

    def test_no_token(self):
        client = self.client(None)
        with self.assertRaises(ww.StreamError) as caught:
            list(client.stream_episode(SAMPLE.episodes[0]))
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.UNAUTHENTICATED)
        self.assertIn("missing bearer token", error.details)
        self.assertRegex(str(error), r"UNAUTHENTICATED: .*missing bearer "
                         r"token.*; this Client sends no token "
                         r"\(Client\(token=\.\.\.\)\)$")
        with self.assertRaises(ww.ServerError) as caught:
            client.list_models()
        self.assertEqual(caught.exception.code,
                         grpc.StatusCode.UNAUTHENTICATED)

    def test_an_unknown_token(self):
        client = self.client("tok-nobody-0123456789")
        with self.assertRaises(ww.StreamError) as caught:
            list(client.stream_episode(SAMPLE.episodes[0]))
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.UNAUTHENTICATED)
        self.assertIn("unknown token", error.details)
        self.assertNotIn("tok-nobody", str(error))  # the secret stays out
        self.assertNotIn("sends no token", str(error))
        self.assertEqual(error.attempts, 1)

    def test_a_token_without_the_scope(self):
        with self.assertRaises(ww.StreamError) as caught:
            list(self.client("tok-viewer-0123456789").stream_episode(
                SAMPLE.episodes[0]))
        error = caught.exception
        self.assertEqual(error.code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertIn("token 'viewer' lacks scope 'stream'", error.details)
        with self.assertRaises(ww.ServerError) as caught:
            self.client("tok-robot-7-0123456789").list_models()
        self.assertEqual(caught.exception.code,
                         grpc.StatusCode.PERMISSION_DENIED)
        self.assertIn("token 'robot-7' lacks scope 'read'",
                      caught.exception.details)


class EverythingTogetherTest(unittest.TestCase):

    def test_the_example_with_mutual_tls_and_a_token(self):
        live = server(self, *tls_flags(client_ca=True), tokens_flag())
        token = CERTS.path("robot.token")
        with open(token, "w") as f:
            f.write("tok-robot-7-0123456789\n")
        example = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                               "..", "examples", "replay_dataset.py")
        episode = os.path.join(SAMPLE_DIR, "episodes", "ep004-dis-pick.jsonl")
        common = ["--server", live.target, "--tls-ca", CERTS.path("ca.pem"),
                  "--tls-cert", CERTS.path("client.pem"), "--tls-key",
                  CERTS.path("client.key"), "--tls-server-name", "localhost",
                  episode]
        run = subprocess.run([sys.executable, example, "--token-file", token,
                              *common], capture_output=True, text=True,
                             timeout=120, check=False)
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertIn("  consensus  DIS (agrees)", run.stdout)
        run = subprocess.run([sys.executable, example, *common],
                             capture_output=True, text=True, timeout=120,
                             check=False)
        self.assertEqual(run.returncode, 1)
        self.assertIn("UNAUTHENTICATED: missing bearer token", run.stdout)

    def test_mutual_tls_a_token_and_a_replica_killed(self):
        flags = tls_flags(client_ca=True) + [tokens_flag()]
        first, second = server(self, *flags), server(self, *flags)
        tls = ww.Tls(ca=CERTS.path("ca.pem"), cert=CERTS.path("client.pem"),
                     key=CERTS.path("client.key"))
        episode = SAMPLE.episodes[0]
        options = dict(tls=tls, token="tok-robot-7-0123456789", timeout=60,
                       retry=ww.RetryPolicy(initial_backoff=0.05))
        with ww.Client(second.target, **options) as client:
            expected = list(client.stream_episode(episode))
        with ww.Client([first.target, second.target], **options) as client:
            stream = client.stream_episode(episode, realtime=True, speed=10)
            answers = []
            for response in stream:
                answers.append(response)
                if len(answers) == 30:
                    first.kill()
        self.assertEqual(stream.attempts, 2)
        self.assertEqual(answers, expected)


if __name__ == "__main__":
    unittest.main()
