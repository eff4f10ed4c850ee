"""When and how soon a failed call is tried again (RetryPolicy), and what
each failed attempt was (AttemptFailure).

A call is retried (as the C++ client's IsRetryable decides) when it ended
with a code of RetryPolicy.retry_codes (default: UNAVAILABLE, which is
what a server that is gone, restarting or draining answers, and what a
connection refused or reset shows as), when the transport broke under it
(INTERNAL or UNKNOWN whose message says the HTTP/2 stream or the socket
went away: see is_connection_break), or with DEADLINE_EXCEEDED that is not
the server ending an idle stream ("idle for ... (--idle-timeout)": the
client stopped sending, and a resend would stall the same way) and not
the call's own deadline (that bounds every attempt: no time is left).
Statuses a server chose for a reason of its own are never retried:
NOT_FOUND, INVALID_ARGUMENT, FAILED_PRECONDITION (a model version changed
under a resume), RESOURCE_EXHAUSTED, UNAUTHENTICATED, PERMISSION_DENIED,
CANCELLED and the rest.
"""

import dataclasses
import random
import time

import grpc

# The trailing metadata key of gRPC's retry pushback: how many milliseconds
# the server asks the client to wait before it retries (wentwrongd sends
# it on every UNAVAILABLE of a drain).
RETRY_PUSHBACK_KEY = "grpc-retry-pushback-ms"

# Messages gRPC core gives a call whose connection broke under it with a
# code other than UNAVAILABLE.
_BREAK_MARKERS = ("rst_stream", "stream removed", "socket closed",
                  "connection reset", "broken pipe", "goaway",
                  "stream refused", "connection aborted", "failed to connect",
                  "transport closed")


@dataclasses.dataclass(frozen=True)
class RetryPolicy:
    """Bounded retries with exponential backoff and jitter.

    max_attempts: attempts of one call, the first included (default 5; 1:
      never retry).
    initial_backoff: seconds before the first retry (default 0.2).
    max_backoff: the longest wait between two attempts (default 5 s).
    multiplier: each wait is this many times the one before (default 2).
    jitter: each wait is multiplied by a random factor in
      [1 - jitter, 1 + jitter] (default 0.2, i.e. +-20 %), so that clients
      broken by the same failure do not all come back at once.
    retry_codes: the status codes retried (default UNAVAILABLE only).
    connect_timeout: seconds an attempt waits for its target's connection
      before it fails with UNAVAILABLE (default 5; None: gRPC's own,
      about 20 s). A target that refuses the connection fails the attempt
      at once. Not applied when the Client has wait_for_ready.
    max_kept_requests: how many requests of a stream are kept to replay it
      on another connection (default 110,000: the server's --max-steps
      default of 100,000 observations, with room for plan events; the C++
      client's default).
      A stream that has sent more can no longer be resumed: a break then
      raises StreamError saying so. A kept request is the EpisodeRequest
      object itself (an observation of the sample set: about 0.3 KB
      serialized, 2 KB as a Python object; the requests of an Episode are
      a list anyway, a generator's are held only by the journal).

    The wait before retry n (1-based) is min(max_backoff, initial_backoff
    * multiplier ** (n - 1)) times the jitter factor, and at least the
    server's retry pushback (trailer grpc-retry-pushback-ms) when it sent
    one; a negative or unreadable pushback means "do not retry" (gRPC's
    rule) and ends the call.
    """

    max_attempts: int = 5
    initial_backoff: float = 0.2
    max_backoff: float = 5.0
    multiplier: float = 2.0
    jitter: float = 0.2
    retry_codes: tuple = (grpc.StatusCode.UNAVAILABLE,)
    connect_timeout: float = 5.0
    max_kept_requests: int = 110_000

    def __post_init__(self):
        def check(name, ok, want):
            if not ok:
                raise ValueError(f"RetryPolicy.{name} must be {want}, got "
                                 f"{getattr(self, name)!r}")

        check("max_attempts", isinstance(self.max_attempts, int) and
              self.max_attempts >= 1, "an int >= 1")
        check("initial_backoff", _number(self.initial_backoff) and
              self.initial_backoff >= 0, "a number >= 0")
        check("max_backoff", _number(self.max_backoff) and
              self.max_backoff >= self.initial_backoff,
              f">= initial_backoff ({self.initial_backoff!r})")
        check("multiplier", _number(self.multiplier) and
              self.multiplier >= 1, "a number >= 1")
        check("jitter", _number(self.jitter) and 0 <= self.jitter < 1,
              "in [0, 1)")
        check("retry_codes", all(isinstance(c, grpc.StatusCode)
                                 for c in self.retry_codes),
              "grpc.StatusCode values")
        check("connect_timeout", self.connect_timeout is None or (
            _number(self.connect_timeout) and self.connect_timeout > 0),
              "a number > 0 or None")
        check("max_kept_requests", isinstance(self.max_kept_requests, int)
              and self.max_kept_requests >= 1, "an int >= 1")
        object.__setattr__(self, "retry_codes", tuple(self.retry_codes))

    def retries(self, code, details):
        """Whether a call that ended with (code, details) is tried again
        (attempts and pushback aside)."""
        if code in self.retry_codes or is_connection_break(code, details):
            return True
        return (code == grpc.StatusCode.DEADLINE_EXCEEDED and
                not (details or "").startswith("idle for "))

    def decide(self, attempts, code, details, pushback, deadline,
               rng=random):
        """What to do after attempt number `attempts` (1-based) ended with
        (code, details) and the server's pushback (pushback_of's value):
        (wait, None) to retry after `wait` seconds, or (None, note) not to,
        the note saying why when the status itself is retried (None when
        it is not, or the policy never retries). `deadline`: the
        time.monotonic() the call must end by, or None."""
        if not self.retries(code, details) or self.max_attempts == 1:
            return None, None
        if attempts >= self.max_attempts:
            return None, f"RetryPolicy.max_attempts is {self.max_attempts}"
        if pushback is not None and pushback < 0:
            return None, ("the server asked not to retry "
                          f"({RETRY_PUSHBACK_KEY} negative or unreadable)")
        wait = self.backoff(attempts, pushback, rng)
        if deadline is not None and time.monotonic() + wait >= deadline:
            return None, "no time left for another attempt within the timeout"
        return wait, None

    def backoff(self, retry, pushback=None, rng=random):
        """Seconds to wait before retry number `retry` (1-based); at least
        `pushback` seconds when it is not None."""
        base = min(self.max_backoff,
                   self.initial_backoff * self.multiplier ** (retry - 1))
        wait = base * rng.uniform(1 - self.jitter, 1 + self.jitter)
        return wait if pushback is None else max(wait, pushback)


@dataclasses.dataclass(frozen=True)
class AttemptFailure:
    """One attempt that failed and was retried: the target it went to, the
    status it ended with, and the seconds waited before the next attempt
    (the backoff, or the server's pushback when that was longer)."""

    target: str
    code: grpc.StatusCode
    details: str
    wait: float

    def __str__(self):
        return f"{self.target} {self.code.name}: {self.details}"


def is_connection_break(code, details):
    """Whether an INTERNAL or UNKNOWN status is the transport breaking
    (the HTTP/2 stream reset, the socket closed) rather than the server's
    own verdict."""
    if code not in (grpc.StatusCode.INTERNAL, grpc.StatusCode.UNKNOWN):
        return False
    text = (details or "").lower()
    return any(marker in text for marker in _BREAK_MARKERS)


def pushback_of(error):
    """The retry pushback of a grpc.RpcError: seconds (a float), None when
    the server sent none, or -1.0 when it sent a negative or unreadable one
    (do not retry)."""
    try:
        trailers = error.trailing_metadata() or ()
    except Exception:  # not a call: no trailers
        return None
    for key, value in trailers:
        if key == RETRY_PUSHBACK_KEY:
            try:
                ms = int(value)
            except (TypeError, ValueError):
                return -1.0
            return -1.0 if ms < 0 else ms / 1000.0
    return None


def _number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# A policy that never retries: Client(retry=NO_RETRY).
NO_RETRY = RetryPolicy(max_attempts=1)
