"""The exceptions of the client; every one says what is wrong and where.

WentwrongError
  DatasetError        a data set file is malformed (file and line named)
  ServerError         a call ended with a gRPC status other than OK
    StreamError       ... a StreamEpisode stream (how far it got)
  RequestRefusedError an in-stream RequestError, when asked to raise
Wrong arguments (a request that is not an EpisodeRequest, a speed that is
not positive) raise TypeError or ValueError before anything is sent.
"""

import grpc


class WentwrongError(Exception):
    """The base of every error this package raises on purpose."""


class DatasetError(WentwrongError, ValueError):
    """A data set folder or file that cannot be read as one.

    Attributes: path (the file at fault), line (1-based, or None when the
    problem is the file as a whole) and reason (what is wrong). str() is
    "PATH:LINE: REASON" (or "PATH: REASON").
    """

    def __init__(self, path, line, reason):
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {reason}")


class ServerError(WentwrongError):
    """A call to wentwrongd that ended with a gRPC status other than OK.

    Attributes: method ("StreamEpisode", "Identify", "ListModels"), target
    (the server's address, the last one tried), code (a grpc.StatusCode,
    e.g. NOT_FOUND for an unknown model set, UNAUTHENTICATED for a missing
    or unknown token) and details (the server's message); attempts (how
    many attempts the call made, 1 when it was not retried), failures (the
    retry.AttemptFailure of each earlier attempt) and note (why the call
    was not retried further when a retry was possible, or None).
    """

    def __init__(self, method, target, code, details, *, attempts=1,
                 failures=(), note=None):
        self.method = method
        self.target = target
        self.code = code
        self.details = details
        self.attempts = attempts
        self.failures = list(failures)
        self.note = note
        name = code.name if isinstance(code, grpc.StatusCode) else str(code)
        super().__init__(f"{method} to {target} failed: {name}: {details}")

    def _retry_text(self):
        text = ""
        if self.attempts > 1:
            text = f" after {self.attempts} attempts"
            if self.failures:
                text += " (earlier: " + "; ".join(
                    str(f) for f in self.failures) + ")"
        if self.note:
            text += f"; {self.note}"
        return text

    def __str__(self):
        return self.args[0] + self._retry_text()

    @classmethod
    def from_rpc_error(cls, method, target, error, **extra):
        """The ServerError of a grpc.RpcError raised by a call."""
        code, details = status_of(error)
        return cls(method, target, code, details, **extra)


def status_of(error):
    """(code, details) of a grpc.RpcError; details "(no details)" when the
    status carries none."""
    code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
    details = error.details() if hasattr(error, "details") else str(error)
    return code, details or "(no details)"


class NotConnected(Exception):
    """An attempt whose target did not connect within
    RetryPolicy.connect_timeout (handled as an UNAVAILABLE status: the
    code() and details() of a grpc.RpcError)."""

    def __init__(self, target, timeout):
        super().__init__(target, timeout)
        self._details = (f"not connected to {target} within {timeout:g} s "
                         "(RetryPolicy.connect_timeout)")

    def code(self):
        return grpc.StatusCode.UNAVAILABLE

    def details(self):
        return self._details


class StreamError(ServerError):
    """A StreamEpisode stream the server (or the transport) ended early.

    Besides ServerError's attributes: episode_id (Start's), and
    last_answered_seq (the highest seq answered before the end, 0 when
    nothing was), so that a caller can tell how far the episode got.
    """

    def __init__(self, method, target, code, details, episode_id="",
                 last_answered_seq=0, **retries):
        super().__init__(method, target, code, details, **retries)
        self.episode_id = episode_id
        self.last_answered_seq = last_answered_seq
        episode = f"episode {episode_id!r}, " if episode_id else ""
        self.args = (f"{self.args[0]} ({episode}last seq answered "
                     f"{last_answered_seq})",)


class RequestRefusedError(WentwrongError):
    """An in-stream RequestError, raised when stream_episode is asked to.

    Attributes: seq (the request refused), code (a google.rpc.Code number,
    e.g. 3 INVALID_ARGUMENT), field (e.g.
    "observation.manipulation.gripper_force") and message.
    """

    def __init__(self, seq, code, field, message):
        self.seq = seq
        self.code = code
        self.field = field
        self.message = message
        status = _CODES.get(code)
        name = status.name if status is not None else f"code {code}"
        where = f" ({field})" if field else ""
        super().__init__(f"request seq {seq} refused: {name}{where}: {message}")


# google.rpc.Code numbers to grpc.StatusCode values.
_CODES = {status.value[0]: status for status in grpc.StatusCode}
