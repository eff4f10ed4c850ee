#!/usr/bin/env python3
"""Latency of HTTP requests on kept-alive connections to a real wentwrongd.

Starts BIN/wentwrongd on free loopback ports (no model needed: GET /healthz),
then opens --connections connections one after the other and sends
--requests GET /healthz on each, one at a time, each answer read whole
before the next request is sent. Prints the median and 90th percentile of
the first request of a connection and of the later ones, in ms. A server
that closes a connection early (its own keep-alive limit) is reconnected
and the request counted as a first one.

Usage: bench/http_keepalive.py [--bin build/bin] [--connections 20]
       [--requests 20]
"""

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REQUEST = b"GET /healthz HTTP/1.1\r\nHost: bench\r\n\r\n"


def read_answer(sock, buffer):
    """One answer (Content-Length body); returns (rest of buffer, closed)."""
    while b"\r\n\r\n" not in buffer:
        data = sock.recv(65536)
        if not data:
            return buffer, True
        buffer += data
    head, _, rest = buffer.partition(b"\r\n\r\n")
    length, closes = 0, False
    for line in head.split(b"\r\n")[1:]:
        name, _, value = line.partition(b":")
        if name.strip().lower() == b"content-length":
            length = int(value)
        if name.strip().lower() == b"connection" and b"close" in value.lower():
            closes = True
    while len(rest) < length:
        data = sock.recv(65536)
        if not data:
            return b"", True
        rest += data
    return rest[length:], closes


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bin", default=os.path.join(REPO, "build", "bin"))
    p.add_argument("--connections", type=int, default=20)
    p.add_argument("--requests", type=int, default=20)
    a = p.parse_args()
    work = tempfile.mkdtemp(prefix="http-keepalive-")
    ready = os.path.join(work, "ready.json")
    server = subprocess.Popen(
        [os.path.join(a.bin, "wentwrongd"), "--grpc-address", "127.0.0.1:0",
         "--http-address", "127.0.0.1:0", "--models", work,
         "--ready-file", ready, "--dashboard-dir", ""],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(600):
            if os.path.exists(ready):
                break
            time.sleep(0.1)
        with open(ready) as f:
            port = json.load(f)["http_port"]
        first, later = [], []
        for _ in range(a.connections):
            sock, buffer, fresh = None, b"", True
            for _ in range(a.requests):
                if sock is None:
                    sock = socket.create_connection(("127.0.0.1", port))
                    buffer, fresh = b"", True
                start = time.perf_counter()
                sock.sendall(REQUEST)
                buffer, closed = read_answer(sock, buffer)
                (first if fresh else later).append(
                    1000 * (time.perf_counter() - start))
                fresh = False
                if closed:
                    sock.close()
                    sock = None
            if sock is not None:
                sock.close()
        for name, values in (("first", first), ("later", later)):
            if values:
                q = statistics.quantiles(values, n=10) if len(values) > 1 else values
                print(f"{name:>5} request of a connection: n {len(values)}, "
                      f"median {statistics.median(values):.2f} ms, "
                      f"p90 {q[-1]:.2f} ms")
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)


if __name__ == "__main__":
    main()
