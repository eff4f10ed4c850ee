"""RetryPolicy (its defaults, checks, backoff, jitter, pushback and
decisions) and the Client's TLS and token options, without a server."""

import os
import random
import shutil
import tempfile
import time
import unittest

import grpc

import wentwrong_client as ww
from wentwrong_client import retry
from wentwrong_client import security

UNAVAILABLE = grpc.StatusCode.UNAVAILABLE


class Extreme:
    """An rng whose uniform(a, b) gives a (low) or b (high)."""

    def __init__(self, high):
        self.high = high

    def uniform(self, a, b):
        return b if self.high else a


class FakeError(grpc.RpcError):
    """A grpc.RpcError with trailers, as a failed call raises it."""

    def __init__(self, trailers):
        self._trailers = trailers

    def trailing_metadata(self):
        return self._trailers


class RetryPolicyTest(unittest.TestCase):

    def test_documented_defaults(self):
        p = ww.RetryPolicy()
        self.assertEqual((p.max_attempts, p.initial_backoff, p.max_backoff,
                          p.multiplier, p.jitter, p.retry_codes,
                          p.connect_timeout, p.max_kept_requests),
                         (5, 0.2, 5.0, 2.0, 0.2, (UNAVAILABLE,), 5.0,
                          110_000))
        self.assertEqual(ww.NO_RETRY.max_attempts, 1)

    def test_bad_values_name_the_field(self):
        for kwargs, message in (
                ({"max_attempts": 0}, "max_attempts must be an int >= 1"),
                ({"max_attempts": 2.5}, "max_attempts must be an int >= 1"),
                ({"initial_backoff": -1}, "initial_backoff must be a number"),
                ({"max_backoff": 0.1}, r"max_backoff must be >= "
                 r"initial_backoff \(0.2\)"),
                ({"multiplier": 0.5}, "multiplier must be a number >= 1"),
                ({"jitter": 1.0}, r"jitter must be in \[0, 1\)"),
                ({"retry_codes": (14,)}, "retry_codes must be grpc"),
                ({"connect_timeout": 0}, "connect_timeout must be a number "
                 "> 0 or None"),
                ({"max_kept_requests": 0}, "max_kept_requests must be")):
            with self.subTest(kwargs=kwargs):
                with self.assertRaisesRegex(ValueError, "RetryPolicy." +
                                            message):
                    ww.RetryPolicy(**kwargs)

    def test_backoff_doubles_up_to_the_cap_within_the_jitter(self):
        p = ww.RetryPolicy()
        for retry_number, base in ((1, 0.2), (2, 0.4), (3, 0.8), (5, 3.2),
                                   (6, 5.0), (20, 5.0)):
            with self.subTest(retry=retry_number):
                self.assertAlmostEqual(
                    p.backoff(retry_number, rng=Extreme(False)), base * 0.8)
                self.assertAlmostEqual(
                    p.backoff(retry_number, rng=Extreme(True)), base * 1.2)
        rng = random.Random(7)
        waits = [p.backoff(1, rng=rng) for _ in range(1000)]
        self.assertTrue(all(0.16 <= w <= 0.24 for w in waits))
        self.assertGreater(len(set(waits)), 900)  # they do differ

    def test_the_servers_pushback_is_the_minimum_wait(self):
        p = ww.RetryPolicy()
        self.assertEqual(p.backoff(1, pushback=1.0, rng=Extreme(True)), 1.0)
        self.assertAlmostEqual(p.backoff(6, pushback=1.0,
                                         rng=Extreme(False)), 4.0)

    def test_pushback_of_reads_the_trailer(self):
        key = "grpc-retry-pushback-ms"
        self.assertEqual(retry.pushback_of(FakeError(((key, "1000"),))), 1.0)
        self.assertEqual(retry.pushback_of(FakeError((("a", "b"),))), None)
        self.assertEqual(retry.pushback_of(FakeError(None)), None)
        self.assertEqual(retry.pushback_of(FakeError(((key, "-1"),))), -1.0)
        self.assertEqual(retry.pushback_of(FakeError(((key, "soon"),))),
                         -1.0)
        self.assertEqual(retry.pushback_of(grpc.RpcError()), None)

    def test_which_statuses_are_retried(self):
        p = ww.RetryPolicy()
        self.assertTrue(p.retries(UNAVAILABLE, "Socket closed"))
        self.assertTrue(p.retries(grpc.StatusCode.INTERNAL,
                                  "Received RST_STREAM with error code 2"))
        self.assertTrue(p.retries(grpc.StatusCode.UNKNOWN, "Stream removed"))
        # A deadline a proxy imposed; the call's own one ends it in decide.
        self.assertTrue(p.retries(grpc.StatusCode.DEADLINE_EXCEEDED,
                                  "Deadline Exceeded"))
        for code, details in (
                (grpc.StatusCode.INTERNAL, "session failed"),
                (grpc.StatusCode.DEADLINE_EXCEEDED,
                 "idle for 60 s (--idle-timeout)"),
                (grpc.StatusCode.CANCELLED, "Socket closed"),
                (grpc.StatusCode.NOT_FOUND, "model set"),
                (grpc.StatusCode.FAILED_PRECONDITION, "socket closed"),
                (grpc.StatusCode.UNAUTHENTICATED, "unknown token"),
                (grpc.StatusCode.RESOURCE_EXHAUSTED, "too many sessions")):
            with self.subTest(code=code, details=details):
                self.assertFalse(p.retries(code, details))
        self.assertTrue(ww.RetryPolicy(retry_codes=(
            grpc.StatusCode.RESOURCE_EXHAUSTED,)).retries(
                grpc.StatusCode.RESOURCE_EXHAUSTED, "too many sessions"))

    def test_decide(self):
        p = ww.RetryPolicy(max_attempts=3)
        wait, note = p.decide(1, UNAVAILABLE, "x", None, None)
        self.assertTrue(0.16 <= wait <= 0.24)
        self.assertIsNone(note)
        self.assertEqual(p.decide(2, UNAVAILABLE, "x", 2.5, None)[0], 2.5)
        self.assertEqual(p.decide(3, UNAVAILABLE, "x", None, None),
                         (None, "RetryPolicy.max_attempts is 3"))
        self.assertEqual(p.decide(1, grpc.StatusCode.NOT_FOUND, "x", None,
                                  None), (None, None))
        wait, note = p.decide(1, UNAVAILABLE, "x", -1.0, None)
        self.assertIsNone(wait)
        self.assertIn("the server asked not to retry", note)
        wait, note = p.decide(1, grpc.StatusCode.DEADLINE_EXCEEDED,
                              "Deadline Exceeded", None, time.monotonic())
        self.assertEqual((wait, note), (None, "no time left for another "
                                        "attempt within the timeout"))
        wait, note = p.decide(1, UNAVAILABLE, "x", 10.0,
                              time.monotonic() + 5)
        self.assertEqual((wait, note), (None, "no time left for another "
                                        "attempt within the timeout"))


class ClientOptionsTest(unittest.TestCase):

    def setUp(self):
        self.folder = tempfile.mkdtemp(prefix="wentwrong-py-options-")
        self.addCleanup(shutil.rmtree, self.folder)

    def write(self, name, text):
        path = os.path.join(self.folder, name)
        with open(path, "w") as f:
            f.write(text)
        return path

    def test_targets(self):
        with ww.Client(["127.0.0.1:1", "127.0.0.1:2"]) as client:
            self.assertEqual(client.targets, ("127.0.0.1:1", "127.0.0.1:2"))
            self.assertEqual(client.target, "127.0.0.1:1")
        for bad in ([], ["127.0.0.1:1", ""], [None], 5):
            with self.subTest(target=bad):
                with self.assertRaisesRegex(ValueError, "target must be a "
                                            "non-empty 'HOST:PORT' string"):
                    ww.Client(bad)
        with self.assertRaisesRegex(ValueError, "retry must be a "
                                    "RetryPolicy, got int"):
            ww.Client("127.0.0.1:1", retry=3)
        channel = grpc.insecure_channel("127.0.0.1:1")
        self.addCleanup(channel.close)
        with self.assertRaisesRegex(ValueError, "channel= takes one target"):
            ww.Client(["127.0.0.1:1", "127.0.0.1:2"], channel=channel)

    def test_tokens_that_cannot_be_sent(self):
        self.assertEqual(security.token_metadata("abc.DEF-123_~+/="),
                         (("authorization", "Bearer abc.DEF-123_~+/="),))
        self.assertEqual(security.token_metadata(None), ())
        for bad, message in (
                ("", r"token must be a non-empty string or None, got str "
                 r"\(empty\)"),
                (b"x", "token must be a non-empty string or None, got bytes"),
                ("abc\n", "token holds white space, control"),
                ("a b", "token holds white space, control"),
                ("caf\u00e9", "token holds .*non-ASCII")):
            with self.subTest(token=bad):
                with self.assertRaisesRegex(ValueError, message):
                    ww.Client("127.0.0.1:1", token=bad)

    def test_tls_files_that_cannot_be_used(self):
        pem = self.write("ca.pem", "-----BEGIN CERTIFICATE-----\nMII\n"
                         "-----END CERTIFICATE-----\n")
        not_pem = self.write("ca.txt", "hello\n")
        missing = os.path.join(self.folder, "nope.pem")
        with self.assertRaisesRegex(ValueError, "Tls.cert and Tls.key go "
                                    "together .*got only cert"):
            ww.Tls(ca=pem, cert=pem)
        with self.assertRaisesRegex(ValueError, "got only key"):
            ww.Tls(key=pem)
        with self.assertRaisesRegex(ValueError, "Tls.server_name must be"):
            ww.Tls(server_name="")
        with self.assertRaisesRegex(ValueError, r"Tls.ca: cannot read file "
                                    r"'.*nope.pem': No such file"):
            ww.Client("127.0.0.1:1", tls=ww.Tls(ca=missing))
        with self.assertRaisesRegex(ValueError, r"Tls.ca: file '.*ca.txt' "
                                    r"holds no PEM block"):
            ww.Client("127.0.0.1:1", tls=ww.Tls(ca=not_pem))
        with self.assertRaisesRegex(ValueError, "Tls.key: the bytes given "
                                    "holds no PEM block"):
            ww.Client("127.0.0.1:1", tls=ww.Tls(cert=pem, key=b"secret"))
        with self.assertRaisesRegex(ValueError, "Tls.ca must be a PEM file "
                                    "path or PEM bytes, got int"):
            ww.Client("127.0.0.1:1", tls=ww.Tls(ca=3))
        with self.assertRaisesRegex(ValueError, "tls must be a "
                                    "wentwrong_client.Tls"):
            ww.Client("127.0.0.1:1", tls=True)


if __name__ == "__main__":
    unittest.main()
