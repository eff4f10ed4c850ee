"""The soak's HTTP clients (scripts/soak.py): a prober and two abusive
clients, each on a thread of its own, counting what they saw.

  - Prober: every second GET /healthz and /readyz on the probe port
    (--health-address) and /healthz on --http-address, each with a 5 s
    timeout, as a Kubernetes probe would; every failure is recorded.
  - Oversize: POSTs to /v1/identify a chunked body larger than
    --max-message-bytes (default 4 MiB), without end; each must be answered
    413 before the client has sent it all.
  - Slow headers: keeps --slow-header-connections connections sending a
    request's headers a line a second; each must be cut (408 or closed)
    by the header deadline (--http-header-timeout, 10 s), then reopened.
"""

import socket
import threading
import time

CHUNK = b"%x\r\n%s\r\n" % (64 * 1024, b" " * (64 * 1024))
# Just over the default limit, so that the server reads and drops the rest
# (up to 1 MiB after its answer) and closes without resetting the answer.
OVERSIZE_BYTES = 4 * 1024 * 1024 + 512 * 1024


def _status(sock, timeout):
    """The status of the answer on `sock`, or None (no answer, closed)."""
    sock.settimeout(timeout)
    data = b""
    try:
        while b"\r\n" not in data:
            more = sock.recv(4096)
            if not more:
                return None
            data += more
    except OSError:
        return None
    parts = data.split(b" ", 2)
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else None


class HttpClients:
    def __init__(self, http_port, health_port, slow_connections):
        self.http_port, self.health_port = http_port, health_port
        self.slow_connections = slow_connections
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.counts = {"probes": 0, "probe_failures": 0, "oversize_413": 0,
                       "oversize_unexpected": 0, "slow_cut": 0,
                       "slow_unexpected": 0}
        self.examples = []
        self.threads = [threading.Thread(target=self._probe, daemon=True),
                        threading.Thread(target=self._oversize, daemon=True)]
        self.threads += [threading.Thread(target=self._slow, daemon=True)
                         for _ in range(slow_connections)]

    def start(self):
        for t in self.threads:
            t.start()

    def finish(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=30)
        return dict(self.counts), list(self.examples)

    def _count(self, key, example=None):
        with self.lock:
            self.counts[key] += 1
            if example and len(self.examples) < 10:
                self.examples.append(f"{time.strftime('%H:%M:%S')} {example}")

    def _get(self, port, path):
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
                s.sendall(f"GET {path} HTTP/1.1\r\nHost: soak\r\n"
                          "Connection: close\r\n\r\n".encode())
                return _status(s, 5)
        except OSError as e:
            return str(e)

    def _probe(self):
        while not self.stop.wait(1.0):
            for port, path in ((self.health_port, "/healthz"),
                               (self.health_port, "/readyz"),
                               (self.http_port, "/healthz")):
                status = self._get(port, path)
                self._count("probes")
                if status != 200:
                    self._count("probe_failures",
                                f"GET {path} on port {port}: {status}")

    def _oversize(self):
        head = (b"POST /v1/identify HTTP/1.1\r\nHost: soak\r\n"
                b"Content-Type: application/json\r\n"
                b"Transfer-Encoding: chunked\r\n\r\n")
        while not self.stop.wait(0.5):
            try:
                with socket.create_connection(("127.0.0.1", self.http_port),
                                              timeout=10) as s:
                    s.sendall(head)
                    sent = 0
                    try:
                        while sent < OVERSIZE_BYTES:
                            s.sendall(CHUNK)
                            sent += 64 * 1024
                    except OSError:
                        pass  # refused and closed before it was all sent
                    status = _status(s, 10)
            except OSError as e:
                status = str(e)
            if status == 413:
                self._count("oversize_413")
            else:
                self._count("oversize_unexpected",
                            f"chunked oversize body: {status}")

    def _slow(self):
        while not self.stop.is_set():
            try:
                with socket.create_connection(("127.0.0.1", self.http_port),
                                              timeout=10) as s:
                    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: soak\r\n")
                    opened = time.monotonic()
                    cut = False
                    while not self.stop.is_set():
                        try:
                            s.sendall(b"X-Slow: 1\r\n")
                        except OSError:
                            cut = True
                            break
                        s.settimeout(1.0)
                        try:
                            data = s.recv(4096)
                            cut = True  # an answer (408) or the close
                            if data and b" 408 " not in data.split(b"\r\n")[0]:
                                self._count("slow_unexpected",
                                            f"slow headers answered {data[:20]!r}")
                                cut = False
                            break
                        except socket.timeout:
                            pass
                        if time.monotonic() - opened > 60:
                            break
                    if cut:
                        self._count("slow_cut")
                    elif not self.stop.is_set():
                        self._count("slow_unexpected",
                                    "slow headers not cut within 60 s")
            except OSError as e:
                if not self.stop.is_set():
                    self._count("slow_unexpected", f"slow headers: {e}")
                    time.sleep(1)


def checks(counts, examples, minutes):
    """The soak's failures from the HTTP clients' counts."""
    failures = []
    if counts["probes"] == 0:
        failures.append("no health probe ran")
    if counts["probe_failures"]:
        failures.append(f"{counts['probe_failures']} of {counts['probes']} "
                        f"health probes not answered 200: {examples}")
    if counts["oversize_413"] == 0 or counts["oversize_unexpected"]:
        failures.append(f"chunked oversize bodies: {counts['oversize_413']} "
                        f"answered 413, {counts['oversize_unexpected']} not: "
                        f"{examples}")
    if counts["slow_cut"] == 0 or counts["slow_unexpected"]:
        failures.append(f"slow headers: {counts['slow_cut']} cut, "
                        f"{counts['slow_unexpected']} unexpected: {examples}")
    return failures
