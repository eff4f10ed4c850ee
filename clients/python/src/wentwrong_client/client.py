"""The client of wentwrongd's AnomalyService (proto/wentwrong/v1/service.proto).

    with Client("127.0.0.1:50051") as client:
        for response in client.stream_episode(episode):
            kind = response.WhichOneof("kind")  # session, step,
            ...                                 # identification, error

One Client holds a gRPC channel per target; its methods may be called from
several threads at once, and each stream_episode iterator belongs to the
thread that reads it. Calls broken by a server going away are retried on
the next target, and streams resumed there (retry.RetryPolicy,
resilient_stream); TLS and bearer tokens: security.Tls, token=.
"""

import dataclasses
import random
import threading
import time

import grpc

from wentwrong_client import episode_requests as _requests
from wentwrong_client.dataset import Episode
from wentwrong_client.errors import NotConnected
from wentwrong_client.errors import ServerError
from wentwrong_client.errors import StreamError
from wentwrong_client.errors import status_of
from wentwrong_client.proto import service_pb2
from wentwrong_client.proto import service_pb2_grpc
from wentwrong_client.resilient_stream import EpisodeStream
from wentwrong_client.retry import AttemptFailure
from wentwrong_client.retry import RetryPolicy
from wentwrong_client.retry import pushback_of
from wentwrong_client.security import Tls
from wentwrong_client.security import token_metadata

try:  # grpcio's own table (Debian bookworm's 1.51 has it)
    from grpc._common import \
        CYGRPC_CONNECTIVITY_STATE_TO_CHANNEL_CONNECTIVITY as _CONNECTIVITY
except ImportError:  # pragma: no cover - then gRPC's connect timeout
    _CONNECTIVITY = {}
_NOT_SETTLED = (grpc.ChannelConnectivity.IDLE,
                grpc.ChannelConnectivity.CONNECTING)

# Default of Client(max_receive_message_bytes=...): an IdentifyResponse
# with include_steps holds every step's probabilities.
DEFAULT_MAX_RECEIVE_MESSAGE_BYTES = 64 << 20

_TRIGGER_END = service_pb2.Identification.TRIGGER_END
_TRIGGER_DETECTION = service_pb2.Identification.TRIGGER_DETECTION


@dataclasses.dataclass
class EpisodeAnswers:
    """Everything the server answered on one stream, in arrival order."""

    session: object = None  # the SessionInfo, None until it arrived
    steps: list = dataclasses.field(default_factory=list)  # StepResult
    identifications: list = dataclasses.field(default_factory=list)
    errors: list = dataclasses.field(default_factory=list)  # EpisodeResponse
    last_answered_seq: int = 0
    attempts: int = 0  # streams opened (1 when nothing broke)
    failures: list = dataclasses.field(default_factory=list)  # AttemptFailure

    @property
    def final_identification(self):
        """The Identification at End (trigger END), or None."""
        return next((i for i in self.identifications
                     if i.trigger == _TRIGGER_END), None)

    @property
    def detection_identification(self):
        """The Identification at the first detection, or None."""
        return next((i for i in self.identifications
                     if i.trigger == _TRIGGER_DETECTION), None)

    def add(self, response):
        """Files one EpisodeResponse under its kind."""
        self.last_answered_seq = max(self.last_answered_seq, response.seq)
        kind = response.WhichOneof("kind")
        if kind == "session":
            self.session = response.session
        elif kind == "step":
            self.steps.append(response.step)
        elif kind == "identification":
            self.identifications.append(response.identification)
        elif kind == "error":
            self.errors.append(response)


class Client:
    """A connection to wentwrongd: one server, or several replicas tried in
    turn (gRPC; plaintext, or TLS with `tls`).

    target: "HOST:PORT" (any gRPC target), or a list of them: the
    replicas, tried round-robin when a call fails with a status the retry
    policy retries (a new call starts on the last target that answered).
    timeout: default deadline of every call in seconds, retries included
    (None: none; a call's own timeout wins).
    wait_for_ready: calls wait for the server to be reachable instead of
    failing at once with UNAVAILABLE (default False; with several targets
    an attempt then waits for its target up to the deadline).
    max_receive_message_bytes: largest answer accepted (default 64 MiB).
    channel_options: more gRPC channel arguments, (name, value) pairs.
    channel: an existing grpc.Channel to use instead of making one (the
    Client then does not close it; one target only; `tls` does not apply).
    retry: a RetryPolicy (default RetryPolicy(): 5 attempts, backoff 0.2 s
    doubling up to 5 s, +-20 % jitter, UNAVAILABLE and broken connections
    retried; retry.NO_RETRY: none). Streams are resumed (resilient_stream).
    tls: a security.Tls (root CA, client certificate and key for mutual
    TLS, server name), or None for plaintext (default).
    token: a bearer token sent with every call as metadata
    "authorization: Bearer TOKEN" (default None: none).

    Raises ValueError for arguments that cannot make a channel: an empty
    target, a token with white space, an unreadable certificate file.
    """

    def __init__(self, target, *, timeout=None, wait_for_ready=False,
                 max_receive_message_bytes=DEFAULT_MAX_RECEIVE_MESSAGE_BYTES,
                 channel_options=(), channel=None, retry=None, tls=None,
                 token=None):
        targets = [target] if isinstance(target, str) else (
            list(target) if isinstance(target, (list, tuple)) else [target])
        for t in targets:
            if not isinstance(t, str) or not t:
                raise ValueError(f"target must be a non-empty 'HOST:PORT' "
                                 f"string or a list of them, got {target!r}")
        if not targets:
            raise ValueError("target must be a non-empty 'HOST:PORT' string "
                             "or a list of them, got an empty list")
        if timeout is not None and not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds or None, got "
                             f"{timeout!r}")
        if retry is None:
            retry = RetryPolicy()
        if not isinstance(retry, RetryPolicy):
            raise ValueError(f"retry must be a RetryPolicy, got "
                             f"{type(retry).__name__}")
        if tls is not None and not isinstance(tls, Tls):
            raise ValueError(f"tls must be a wentwrong_client.Tls or None, "
                             f"got {type(tls).__name__}")
        if channel is not None and (len(targets) > 1 or tls is not None):
            raise ValueError("channel= takes one target and its own "
                             "credentials: no target list, no tls")
        self.targets = tuple(targets)
        self.target = targets[0]
        self.retry = retry
        self._metadata = token_metadata(token)
        self._timeout = timeout
        self._wait_for_ready = wait_for_ready
        self._owns_channel = channel is None
        self._rng = random.Random()
        self._preferred = 0
        if channel is None:
            options = [("grpc.max_receive_message_length",
                        int(max_receive_message_bytes))]
            options += list(channel_options)
            if tls is None:
                channels = [grpc.insecure_channel(t, options=options)
                            for t in targets]
            else:
                credentials = tls.credentials()
                options += tls.channel_options()
                channels = [grpc.secure_channel(t, credentials,
                                                options=options)
                            for t in targets]
        else:
            channels = [channel]
        self._channels = channels
        self._stubs = [service_pb2_grpc.AnomalyServiceStub(c)
                       for c in channels]

    def close(self):
        """Closes the channels (if the Client made them); streams still
        open end with CANCELLED."""
        if self._owns_channel:
            for channel in self._channels:
                channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _deadline(self, timeout):
        return self._timeout if timeout is None else timeout

    def wait_until_ready(self, timeout=10.0):
        """Blocks until the channel of one of the targets is connected (the
        TLS handshake done, when TLS is on). Raises ServerError
        (UNAVAILABLE) when none is within `timeout` seconds."""
        ready = threading.Event()
        futures = [grpc.channel_ready_future(c) for c in self._channels]
        for future in futures:
            future.add_done_callback(lambda f: ready.set())
        connected = ready.wait(timeout)
        for future in futures:
            future.cancel()
        if not connected:
            where = ", ".join(self.targets)
            raise ServerError("connect", where, grpc.StatusCode.UNAVAILABLE,
                              f"not connected within {timeout:g} s")

    def list_models(self, *, timeout=None):
        """The model sets the server serves: a list of ModelSetSummary.
        Retried as the Client's RetryPolicy says; raises ServerError when
        the call fails."""
        response = self._unary("ListModels", service_pb2.ListModelsRequest(),
                               self._deadline(timeout))
        return list(response.model_sets)

    def identify(self, episode, *, model_set="", engines=(),
                 start_options=None, plan_events=False, include_steps=False,
                 timeout=None):
        """A whole episode in one call: the IdentifyResponse.

        `episode` is a dataset.Episode (the options build its Start, as in
        episode_requests), an IdentifyRequest (sent as it is), or a list of
        EpisodeRequests starting with Start (see identify_request_from).
        The answer holds the SessionInfo, the identifications (the one at
        the first detection, if any, then the final one), the steps when
        include_steps, and the requests the server refused in `errors`.
        Raises ServerError for an unknown model set or engine, a bad Start,
        too many sessions or a draining server; ValueError or TypeError for
        arguments that cannot make a request.
        """
        if isinstance(episode, service_pb2.IdentifyRequest):
            _no_episode_options("an IdentifyRequest", model_set, engines,
                                start_options, plan_events, include_steps)
            request = episode
        elif isinstance(episode, Episode):
            request = _requests.identify_request(
                episode, model_set=model_set, engines=engines,
                start_options=start_options, plan_events=plan_events,
                include_steps=include_steps)
        else:
            _no_episode_options("a list of requests", model_set, engines,
                                start_options, plan_events, False)
            request = _requests.identify_request_from(
                _checked_requests(episode), include_steps=include_steps)
        return self._unary("Identify", request, self._deadline(timeout))

    def _unary(self, method, request, timeout):
        """Calls `method` with `request`, retried on the next targets as
        the RetryPolicy says; raises ServerError."""
        deadline = None if timeout is None else time.monotonic() + timeout
        index = self._first_target()
        failures = []
        while True:
            target, stub = self._connection(index)
            left = None if deadline is None else max(
                deadline - time.monotonic(), 0.001)
            try:
                self._connect(index, deadline)
                response = getattr(stub, method)(
                    request, timeout=left, metadata=self._metadata,
                    wait_for_ready=self._wait_for_ready)
                self._worked(index)
                return response
            except (grpc.RpcError, NotConnected) as e:
                code, details = status_of(e)
                wait, note = self.retry.decide(len(failures) + 1, code,
                                               details, pushback_of(e),
                                               deadline, self._rng)
                if wait is None:
                    raise ServerError(method, target, code, details,
                                      attempts=len(failures) + 1,
                                      failures=failures,
                                      note=note or self._auth_note(code)
                                      ) from None
                failures.append(AttemptFailure(target, code, details, wait))
            time.sleep(wait)
            index = self._next_target(index)

    def _connect(self, index, deadline):
        """Waits up to RetryPolicy.connect_timeout (and the deadline) for
        target `index`'s channel to connect or to fail (then the call
        fails at once, with gRPC's reason); raises NotConnected when it
        does neither in time."""
        timeout = self.retry.connect_timeout
        # The channel's state is watched in this thread through grpcio's
        # cygrpc channel (Channel.subscribe would poll it from a thread of
        # its own that outlives the call); a channel without it (one
        # given with interceptors) gets gRPC's own connect timeout.
        raw = getattr(self._channels[index], "_channel", None)
        if timeout is None or self._wait_for_ready or not hasattr(
                raw, "watch_connectivity_state"):
            return
        if deadline is not None:
            timeout = min(timeout, max(deadline - time.monotonic(), 0.001))
        end = time.monotonic() + timeout
        state = raw.check_connectivity_state(True)
        while _CONNECTIVITY.get(state) in _NOT_SETTLED:
            left = end - time.monotonic()
            if left <= 0:
                raise NotConnected(self.targets[index], timeout)
            raw.watch_connectivity_state(state, time.time() + min(left, 0.5))
            state = raw.check_connectivity_state(True)

    def _auth_note(self, code):
        """The hint of an UNAUTHENTICATED answer to a Client without a
        token, else None."""
        if code == grpc.StatusCode.UNAUTHENTICATED and not self._metadata:
            return "this Client sends no token (Client(token=...))"
        return None

    def _first_target(self):
        """The index of the target a new call starts on: the last one that
        answered."""
        return self._preferred

    def _next_target(self, index):
        return (index + 1) % len(self._stubs)

    def _connection(self, index):
        """(target, stub) of target `index`."""
        return self.targets[index], self._stubs[index]

    def _worked(self, index):
        self._preferred = index

    def stream_episode(self, episode, *, model_set="", engines=(),
                       start_options=None, plan_events=False, realtime=False,
                       speed=1.0, timeout=None, raise_on_refusal=False):
        """Streams one episode: an EpisodeStream, which yields every
        EpisodeResponse as it comes.

        `episode` is a dataset.Episode (its requests are built with the
        options, as episode_requests does) or an iterable of EpisodeRequests
        sent as they are, lazily (a generator works: a live robot). The
        answers come in request order: the SessionInfo, a StepResult per
        observation, an Identification at the first detection and at End,
        a RequestError for a refused request (the session goes on; with
        `raise_on_refusal`, RequestRefusedError is raised and the stream
        cancelled instead). With `realtime`, requests carrying a time are
        sent at their recorded times divided by `speed`; `timeout` bounds
        the whole stream, retries included (default: the Client's).

        A stream that breaks with a status the Client's RetryPolicy retries
        (UNAVAILABLE: a server gone or draining; a broken connection) is
        resumed on the next target: the requests sent so far are resent
        from Start with StartOptions.resume, unpaced, and the server sends
        only the answers not received yet, so the caller sees each answer
        once and the same answers as from an unbroken stream (see
        resilient_stream; the stream's attempts and failures say what
        happened).

        Raises StreamError (with the code, the server's message, the last
        seq answered and the attempts made) when the stream ends with a
        status other than OK and is not retried, or its retries are spent:
        FAILED_PRECONDITION when the first request is not Start or a resumed
        stream would get another model version, NOT_FOUND for an unknown
        model set or engine, UNAVAILABLE when no target can be reached,
        UNAUTHENTICATED for a missing or unknown token, PERMISSION_DENIED
        for a token without the scope "stream", DEADLINE_EXCEEDED, ... A
        request that is not an EpisodeRequest raises TypeError (a list:
        before anything is sent). Leaving the loop early cancels the
        stream.
        """
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        if isinstance(episode, Episode):
            requests = _requests.episode_requests(
                episode, model_set=model_set, engines=engines,
                start_options=start_options, plan_events=plan_events)
        else:
            _no_episode_options("requests", model_set, engines,
                                start_options, plan_events, False)
            requests = episode
            if isinstance(requests, (list, tuple)):
                requests = _checked_requests(requests)
        return EpisodeStream(self, requests, realtime=realtime, speed=speed,
                             timeout=self._deadline(timeout),
                             raise_on_refusal=raise_on_refusal)

    def run_episode(self, episode, **options):
        """stream_episode, with the answers collected: an EpisodeAnswers
        (with the stream's attempts and failures).

        Takes stream_episode's arguments. Raises what it raises; a
        StreamError then carries the answers so far as `answers`.
        """
        answers = EpisodeAnswers()
        stream = self.stream_episode(episode, **options)
        try:
            for response in stream:
                answers.add(response)
        except StreamError as e:
            e.answers = answers
            raise
        finally:
            answers.attempts = stream.attempts
            answers.failures = list(stream.failures)
        return answers


def _checked_requests(requests):
    requests = list(requests)
    for i, r in enumerate(requests):
        if not isinstance(r, service_pb2.EpisodeRequest):
            raise TypeError(f"requests[{i}] is a {type(r).__name__}, not an "
                            "EpisodeRequest")
    return requests


def _no_episode_options(what, model_set, engines, start_options, plan_events,
                        include_steps):
    given = [name for name, value in (
        ("model_set", model_set), ("engines", engines),
        ("start_options", start_options), ("plan_events", plan_events),
        ("include_steps", include_steps)) if value]
    if given:
        raise ValueError(f"{', '.join(given)} apply to an Episode, not to "
                         f"{what} (put them into its Start)")
