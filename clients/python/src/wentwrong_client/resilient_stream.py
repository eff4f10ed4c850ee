"""One episode's stream that survives a broken connection (EpisodeStream,
what Client.stream_episode returns).

The requests are kept as they are sent (up to RetryPolicy.max_kept_requests).
When a stream ends with a status the RetryPolicy retries (UNAVAILABLE, a
broken connection), the stream waits the policy's backoff (at least the
server's retry pushback), reconnects to the Client's next target
(round-robin: another replica when the first is gone) and resends every
kept request from Start, unpaced, with StartOptions.resume set: the
answers received so far and the model version of the first SessionInfo.
The server handles the episode again from the start (sessions are
deterministic) and sends only the answers not received yet; the requests
not sent yet follow, paced as before. The caller sees one SessionInfo and
every other answer exactly once, the same answers an unbroken stream
gives (proto/wentwrong/v1/service.proto, message Resume).
"""

import threading
import time

import grpc

from wentwrong_client.errors import NotConnected
from wentwrong_client.errors import RequestRefusedError
from wentwrong_client.errors import StreamError
from wentwrong_client.errors import status_of
from wentwrong_client.proto import service_pb2
from wentwrong_client.retry import AttemptFailure
from wentwrong_client.retry import pushback_of


class _SourceFailed(Exception):
    """The caller's requests failed; the problem is in _Journal.problem."""


class _Journal:
    """The requests of one stream in the order the caller's iterable gives
    them, read lazily and kept for a replay: the first max_kept of them,
    and always the latest one."""

    def __init__(self, source, max_kept):
        self._source = iter(source)
        self._max_kept = max_kept
        self._kept = []
        self._count = 0      # requests taken from the source
        self._latest = None  # (index, request) of the latest one taken
        self._lock = threading.Lock()  # held while the source is read
        self.problem = None  # the source's exception, or a TypeError

    @property
    def count(self):
        """Requests taken from the source so far."""
        return self._count

    @property
    def resumable(self):
        """Whether every request taken so far is kept."""
        return self._count <= self._max_kept

    @property
    def start(self):
        """The first request, or None before it is taken."""
        return self._kept[0] if self._kept else None

    def get(self, index):
        """Request `index` (0-based): a kept one, or the next one of the
        source. Raises StopIteration at the source's end and _SourceFailed
        (the problem recorded) when the source raises, yields something
        other than an EpisodeRequest, or the request was not kept."""
        if index < len(self._kept):
            return self._kept[index]
        with self._lock:
            if index < len(self._kept):
                return self._kept[index]
            if self._latest is not None and self._latest[0] == index:
                return self._latest[1]
            if self.problem is not None:
                raise _SourceFailed
            if index != self._count:
                self.problem = RuntimeError(
                    f"request {index} was sent but not kept for the replay "
                    f"(RetryPolicy.max_kept_requests={self._max_kept})")
                raise _SourceFailed
            try:
                request = next(self._source)
            except StopIteration:
                raise
            except Exception as e:  # the caller's iterator failed
                self.problem = e
                raise _SourceFailed from None
            if not isinstance(request, service_pb2.EpisodeRequest):
                self.problem = TypeError(
                    f"request {index} is a {type(request).__name__}, not an "
                    "EpisodeRequest")
                raise _SourceFailed
            if self._count < self._max_kept:
                self._kept.append(request)
            self._latest = (index, request)
            self._count += 1
            return request


class _Pacer:
    """Sends requests carrying a time at their recorded times divided by
    speed, counted from the first such request, across every attempt."""

    def __init__(self, realtime, speed):
        self._realtime = realtime
        self._speed = speed
        self._origin = None

    def wait(self, request, interrupted):
        """Sleeps until `request` is due or `interrupted` (an Event) is
        set."""
        if not self._realtime:
            return
        t = _request_time(request)
        if t is None:
            return
        now = time.monotonic()
        if self._origin is None:
            self._origin = now - t / self._speed
        delay = self._origin + t / self._speed - now
        if delay > 0:
            interrupted.wait(delay)


def _request_time(request):
    """The recorded time a request is paced at (a raw batch: its last
    sample's, as the C++ client paces it), or None."""
    kind = request.WhichOneof("kind")
    if kind in ("observation", "plan", "raw"):
        return getattr(request, kind).t
    if kind == "raw_batch" and request.raw_batch.samples:
        return request.raw_batch.samples[-1].t
    return None


class _AttemptFeed:
    """The request iterator handed to gRPC for one attempt: `start` (a
    resumed Start) instead of the first request when given, the first
    `replay` requests unpaced, the rest paced. Stops at close()."""

    def __init__(self, journal, pacer, start=None, replay=0):
        self._journal = journal
        self._pacer = pacer
        self._start = start
        self._replay = replay
        self._index = 0
        self._closed = threading.Event()
        self._lock = threading.Lock()
        self._call = None
        self._cancel = False

    def attach(self, call):
        """The call this feed writes to (cancelled when the source fails)."""
        with self._lock:
            self._call = call
            cancel = self._cancel
        if cancel:
            call.cancel()

    def close(self):
        """Ends the feed: a gRPC thread still reading it gets no more."""
        self._closed.set()

    def __iter__(self):
        return self

    def __next__(self):
        if self._closed.is_set():
            raise StopIteration
        index = self._index
        if index == 0 and self._start is not None:
            request = self._start
        else:
            try:
                request = self._journal.get(index)
            except _SourceFailed:
                self._cancel_call()
                raise StopIteration from None
        self._index = index + 1
        if index >= self._replay:
            self._pacer.wait(request, self._closed)
        if self._closed.is_set():
            raise StopIteration
        return request

    def _cancel_call(self):
        with self._lock:
            self._cancel = True
            call = self._call
        if call is not None:
            call.cancel()


def _resumed_start(start, answers_received, model_version):
    resumed = service_pb2.EpisodeRequest()
    resumed.CopyFrom(start)
    resume = resumed.start.options.resume
    resume.answers_received = answers_received
    resume.model_version = model_version
    return resumed


class EpisodeStream:
    """The answers of one episode's stream, an iterator of EpisodeResponse
    (Client.stream_episode returns it; see there).

    Attributes, current while it is read: attempts (streams opened so far,
    1 when nothing broke), failures (an AttemptFailure per broken attempt
    that was retried), target (the server of the current attempt), session
    (the SessionInfo, None before it arrived), answers_received (answers
    seen, SessionInfo not counted) and last_answered_seq. close() (or
    leaving a for loop over it and dropping it) cancels the stream.
    """

    def __init__(self, client, requests, *, realtime, speed, timeout,
                 raise_on_refusal):
        # The generator holds the state, not this object: dropping the
        # EpisodeStream frees the generator at once, which cancels the call.
        self._state = _Resumption(client, requests, realtime, speed,
                                  timeout, raise_on_refusal)
        self._answers = self._state.run()

    def __iter__(self):
        return self

    def __next__(self):
        return next(self._answers)

    def close(self):
        """Cancels the stream (nothing when it has finished)."""
        self._answers.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    attempts = property(lambda self: self._state.attempts)
    failures = property(lambda self: self._state.failures)
    target = property(lambda self: self._state.target)
    session = property(lambda self: self._state.session)
    answers_received = property(lambda self: self._state.answers_received)
    last_answered_seq = property(lambda self: self._state.last_answered_seq)
    episode_id = property(lambda self: self._state.episode_id)


class _Resumption:
    """The state of an EpisodeStream and the generator of its answers."""

    def __init__(self, client, requests, realtime, speed, timeout,
                 raise_on_refusal):
        self.attempts = 0
        self.failures = []
        self.target = None
        self.session = None
        self.answers_received = 0
        self.last_answered_seq = 0
        self._client = client
        self._journal = _Journal(requests, client.retry.max_kept_requests)
        self._pacer = _Pacer(realtime, speed)
        self._deadline = (None if timeout is None else
                          time.monotonic() + timeout)
        self._raise_on_refusal = raise_on_refusal

    @property
    def episode_id(self):
        start = self._journal.start
        if start is None or start.WhichOneof("kind") != "start":
            return ""
        return start.start.episode_id

    def run(self):
        client = self._client
        index = client._first_target()
        while True:
            target, stub = client._connection(index)
            self.target = target
            self.attempts += 1
            start, replay = None, 0
            if self.session is not None:
                start = _resumed_start(self._journal.start,
                                       self.answers_received,
                                       self.session.model_version)
                replay = self._journal.count
            try:
                client._connect(index, self._deadline)
            except NotConnected as e:
                time.sleep(self._retry_wait(target, e))
                index = client._next_target(index)
                continue
            feed = _AttemptFeed(self._journal, self._pacer, start, replay)
            call = stub.StreamEpisode(
                feed, timeout=self._time_left(), metadata=client._metadata,
                wait_for_ready=client._wait_for_ready)
            feed.attach(call)
            try:
                for response in call:
                    if response.HasField("session"):
                        client._worked(index)  # the next stream starts here
                    if self._take(response, target, resumed=start is not None):
                        yield response
                if self._journal.problem is not None:
                    raise self._journal.problem
                return
            except grpc.RpcError as e:
                if self._journal.problem is not None:
                    raise self._journal.problem from None
                wait = self._retry_wait(target, e)
            finally:
                feed.close()
                call.cancel()  # nothing when the call has finished
            time.sleep(wait)
            index = client._next_target(index)

    def _take(self, response, target, resumed):
        """Whether `response` is new to the caller (a resumed stream's
        SessionInfo is not); raises for answers that cannot be right."""
        kind = response.WhichOneof("kind")
        if kind == "session":
            if self.session is None:
                self.session = response.session
                return True
            if response.session.model_version != self.session.model_version:
                raise self._error(
                    target, grpc.StatusCode.FAILED_PRECONDITION,
                    f"the resumed stream serves model version "
                    f"{response.session.model_version!r}, the first one "
                    f"{self.session.model_version!r}")
            return False
        if resumed and response.seq < self.last_answered_seq:
            raise self._error(
                target, grpc.StatusCode.UNIMPLEMENTED,
                f"answered seq {response.seq} again after a resume past seq "
                f"{self.last_answered_seq}: the server does not support "
                "StartOptions.resume")
        self.answers_received += 1
        self.last_answered_seq = max(self.last_answered_seq, response.seq)
        if self._raise_on_refusal and kind == "error":
            e = response.error
            raise RequestRefusedError(response.seq, e.code, e.field,
                                      e.message)
        return True

    def _retry_wait(self, target, error):
        """The seconds to wait before the next attempt; raises StreamError
        when the stream is not retried."""
        code, details = status_of(error)
        policy = self._client.retry
        wait, note = policy.decide(self.attempts, code, details,
                                   pushback_of(error), self._deadline,
                                   self._client._rng)
        if wait is not None and not self._journal.resumable:
            wait, note = None, (
                f"cannot resume: {self._journal.count} requests sent, more "
                f"than the {policy.max_kept_requests} kept "
                "(RetryPolicy.max_kept_requests)")
        if wait is None:
            raise self._error(target, code, details, note=note)
        self.failures.append(AttemptFailure(target, code, details, wait))
        return wait

    def _error(self, target, code, details, note=None):
        note = note or self._client._auth_note(code)
        return StreamError("StreamEpisode", target, code, details,
                           episode_id=self.episode_id,
                           last_answered_seq=self.last_answered_seq,
                           attempts=self.attempts, failures=self.failures,
                           note=note)

    def _time_left(self):
        if self._deadline is None:
            return None
        # Past the deadline the call fails at once with DEADLINE_EXCEEDED.
        return max(self._deadline - time.monotonic(), 0.001)
