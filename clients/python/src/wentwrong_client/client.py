"""The client of wentwrongd's AnomalyService (proto/wentwrong/v1/service.proto).

    with Client("127.0.0.1:50051") as client:
        for response in client.stream_episode(episode):
            kind = response.WhichOneof("kind")  # session, step,
            ...                                 # identification, error

One Client holds one gRPC channel; its methods may be called from several
threads at once, and each stream_episode iterator belongs to the thread
that reads it.
"""

import dataclasses
import threading
import time

import grpc

from wentwrong_client import episode_requests as _requests
from wentwrong_client.dataset import Episode
from wentwrong_client.errors import RequestRefusedError
from wentwrong_client.errors import ServerError
from wentwrong_client.errors import StreamError
from wentwrong_client.proto import service_pb2
from wentwrong_client.proto import service_pb2_grpc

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


def _request_time(request):
    kind = request.WhichOneof("kind")
    if kind in ("observation", "plan", "raw"):
        return getattr(request, kind).t
    return None


class _RequestFeed:
    """The request iterator handed to gRPC: type checks, optional pacing at
    the recorded times, and the first problem kept for the reader."""

    def __init__(self, requests, realtime, speed):
        self._requests = iter(requests)
        self._realtime = realtime
        self._speed = speed
        self._origin = None
        self._index = 0
        self.problem = None
        self.call = None
        self._lock = threading.Lock()

    def __iter__(self):
        return self

    def __next__(self):
        try:
            request = next(self._requests)
        except StopIteration:
            raise
        except Exception as e:  # the caller's iterator failed
            self._fail(e)
            raise StopIteration from None
        if not isinstance(request, service_pb2.EpisodeRequest):
            self._fail(TypeError(f"request {self._index} is a "
                                 f"{type(request).__name__}, not an "
                                 "EpisodeRequest"))
            raise StopIteration
        self._index += 1
        t = _request_time(request) if self._realtime else None
        if t is not None:
            now = time.monotonic()
            if self._origin is None:
                self._origin = now - t / self._speed
            delay = self._origin + t / self._speed - now
            if delay > 0:
                time.sleep(delay)
        return request

    def _fail(self, error):
        with self._lock:
            if self.problem is None:
                self.problem = error
            call = self.call
        if call is not None:
            call.cancel()


class Client:
    """A connection to one wentwrongd (gRPC, plaintext).

    target: "HOST:PORT" (any gRPC target). timeout: default deadline of
    every call in seconds (None: none; a call's own timeout wins).
    wait_for_ready: calls wait for the server to be reachable instead of
    failing at once with UNAVAILABLE (default False).
    max_receive_message_bytes: largest answer accepted (default 64 MiB).
    channel_options: more gRPC channel arguments, (name, value) pairs.
    channel: an existing grpc.Channel to use instead of making one (the
    Client then does not close it).
    """

    def __init__(self, target, *, timeout=None, wait_for_ready=False,
                 max_receive_message_bytes=DEFAULT_MAX_RECEIVE_MESSAGE_BYTES,
                 channel_options=(), channel=None):
        if not isinstance(target, str) or not target:
            raise ValueError(f"target must be a non-empty 'HOST:PORT' "
                             f"string, got {target!r}")
        if timeout is not None and not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds or None, got "
                             f"{timeout!r}")
        self.target = target
        self._timeout = timeout
        self._wait_for_ready = wait_for_ready
        self._owns_channel = channel is None
        if channel is None:
            options = [("grpc.max_receive_message_length",
                        int(max_receive_message_bytes))]
            channel = grpc.insecure_channel(target, options=options +
                                            list(channel_options))
        self._channel = channel
        self._stub = service_pb2_grpc.AnomalyServiceStub(channel)

    def close(self):
        """Closes the channel (if the Client made it); streams still open
        end with CANCELLED."""
        if self._owns_channel:
            self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _deadline(self, timeout):
        return self._timeout if timeout is None else timeout

    def wait_until_ready(self, timeout=10.0):
        """Blocks until the channel is connected. Raises ServerError
        (UNAVAILABLE) when it is not within `timeout` seconds."""
        try:
            grpc.channel_ready_future(self._channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise ServerError("connect", self.target,
                              grpc.StatusCode.UNAVAILABLE,
                              f"not connected within {timeout:g} s") from None

    def list_models(self, *, timeout=None):
        """The model sets the server serves: a list of ModelSetSummary.
        Raises ServerError when the call fails."""
        try:
            response = self._stub.ListModels(
                service_pb2.ListModelsRequest(),
                timeout=self._deadline(timeout),
                wait_for_ready=self._wait_for_ready)
        except grpc.RpcError as e:
            raise ServerError.from_rpc_error("ListModels", self.target,
                                             e) from None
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
        try:
            return self._stub.Identify(request,
                                       timeout=self._deadline(timeout),
                                       wait_for_ready=self._wait_for_ready)
        except grpc.RpcError as e:
            raise ServerError.from_rpc_error("Identify", self.target,
                                             e) from None

    def stream_episode(self, episode, *, model_set="", engines=(),
                       start_options=None, plan_events=False, realtime=False,
                       speed=1.0, timeout=None, raise_on_refusal=False):
        """Streams one episode; yields every EpisodeResponse as it comes.

        `episode` is a dataset.Episode (its requests are built with the
        options, as episode_requests does) or an iterable of EpisodeRequests
        sent as they are, lazily (a generator works: a live robot). The
        answers come in request order: the SessionInfo, a StepResult per
        observation, an Identification at the first detection and at End,
        a RequestError for a refused request (the session goes on; with
        `raise_on_refusal`, RequestRefusedError is raised and the stream
        cancelled instead). With `realtime`, requests carrying a time are
        sent at their recorded times divided by `speed`; `timeout` bounds
        the whole stream (default: the Client's).

        Raises StreamError (with the code, the server's message and the
        last seq answered) when the stream ends with a status other than OK:
        FAILED_PRECONDITION when the first request is not Start, NOT_FOUND
        for an unknown model set or engine, UNAVAILABLE when the server
        cannot be reached, DEADLINE_EXCEEDED, ... A request that is not an
        EpisodeRequest raises TypeError (a list: before anything is sent).
        Leaving the loop early cancels the stream.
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
        return self._stream(requests, realtime, speed,
                            self._deadline(timeout), raise_on_refusal)

    def _stream(self, requests, realtime, speed, timeout, raise_on_refusal):
        feed = _RequestFeed(requests, realtime, speed)
        call = self._stub.StreamEpisode(feed, timeout=timeout,
                                        wait_for_ready=self._wait_for_ready)
        with feed._lock:
            feed.call = call
            cancel_now = feed.problem is not None
        if cancel_now:
            call.cancel()
        episode_id = ""
        if isinstance(requests, (list, tuple)) and requests and \
                requests[0].WhichOneof("kind") == "start":
            episode_id = requests[0].start.episode_id
        last = 0
        try:
            for response in call:
                last = max(last, response.seq)
                if raise_on_refusal and response.WhichOneof("kind") == "error":
                    e = response.error
                    raise RequestRefusedError(response.seq, e.code, e.field,
                                              e.message)
                yield response
            if feed.problem is not None:
                raise feed.problem
        except grpc.RpcError as e:
            if feed.problem is not None:
                raise feed.problem from None
            raise StreamError.from_rpc_error(
                "StreamEpisode", self.target, e, episode_id=episode_id,
                last_answered_seq=last) from None
        finally:
            call.cancel()  # nothing when the stream has finished

    def run_episode(self, episode, **options):
        """stream_episode, with the answers collected: an EpisodeAnswers.

        Takes stream_episode's arguments. Raises what it raises; a
        StreamError then carries the answers so far as `answers`.
        """
        answers = EpisodeAnswers()
        try:
            for response in self.stream_episode(episode, **options):
                answers.add(response)
        except StreamError as e:
            e.answers = answers
            raise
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
