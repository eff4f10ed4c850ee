#!/usr/bin/python3
"""Replays a data set folder (or one episodes/<id>.jsonl file) to wentwrongd
and prints, per episode, the truth beside every engine's verdict, the
consensus, the detection and the evidence; then a summary, as
`wentwrong replay` does.

    replay_dataset.py --server 127.0.0.1:50051 data/sample [--plan-events]
    replay_dataset.py --server a:50051,b:50051 --tls-ca ca.pem \
        --token-file robot.token data/sample    # replicas, TLS, a token

Exit code: 0 every episode streamed and identified at End, 1 a stream
failed, a request was refused or the data set is malformed, 2 usage.
"""

import argparse
import sys

import wentwrong_client as ww


def onset(verdict):
    if not verdict.HasField("onset_t"):
        return "-"
    return f"{verdict.onset_t:.2f} s (step {verdict.onset_step})"


def truth(episode):
    info = episode.info
    if info.HasField("onset_t"):
        return f"{info.cause} at {info.onset_t:.2f} s (step {info.onset_step})"
    return info.cause


SOURCES = {1: "nominal model", 2: "expectation", 3: "robot"}


class Summary:
    """Per-engine cause accuracy and onset error; detections."""

    def __init__(self):
        self.tallies = {}  # engine -> [right, total, onsets, onset_error]
        self.streamed = self.failed = 0
        self.anomalous = self.detected = self.safe = self.false_alarms = 0

    def tally(self, name, right, onset_error=None):
        t = self.tallies.setdefault(name, [0, 0, 0, 0.0])
        t[0] += right
        t[1] += 1
        if onset_error is not None:
            t[2] += 1
            t[3] += onset_error

    def print(self):
        print(f"\n== summary: {self.streamed} episodes streamed, "
              f"{self.failed} failed")
        print(f"  {'engine':<10} {'cause accuracy':<20} "
              "mean |onset error| (right cause)")
        for name, (right, total, onsets, error) in self.tallies.items():
            accuracy = f"{right}/{total} ({100.0 * right / total:.1f}%)"
            mean = f"{error / onsets:.2f} s over {onsets} episodes" \
                if onsets else "-"
            print(f"  {name:<10} {accuracy:<20} {mean}")
        rate = 100.0 * self.detected / self.anomalous if self.anomalous else 0
        print(f"  detection: {self.detected}/{self.anomalous} anomalous "
              f"episodes detected ({rate:.1f}%); {self.false_alarms}/"
              f"{self.safe} safe episodes flagged")


def print_identification(episode, identification, safe, summary):
    cause = episode.info.cause
    print(f"  {'engine':<10} {'cause':<8} {'onset':<20} {'conf':<6} label")
    for v in identification.verdicts:
        agrees = v.cause == cause
        print(f"  {v.engine:<10} {v.cause:<8} {onset(v):<20} "
              f"{v.confidence:<6.2f} {'agrees' if agrees else 'disagrees'}")
        error = None
        if agrees and v.HasField("onset_t") and episode.info.HasField(
                "onset_t"):
            error = abs(v.onset_t - episode.info.onset_t)
        summary.tally(v.engine, agrees, error)
    agrees = identification.cause == cause
    summary.tally("consensus", agrees)
    print(f"  consensus  {identification.cause} "
          f"({'agrees' if agrees else 'disagrees'})")
    detected = identification.HasField("detection")
    if detected:
        d = identification.detection
        reason = f": {d.reason}" if d.reason else ""
        print(f"  detection  {SOURCES.get(d.source, 'unspecified')} at "
              f"{d.t:.2f} s (step {d.step}){reason}")
    else:
        print("  detection  none")
    anomalous = cause != safe
    summary.anomalous += anomalous
    summary.safe += not anomalous
    summary.detected += anomalous and detected
    summary.false_alarms += (not anomalous) and detected
    for evidence in identification.evidence:
        print(f"  evidence   {evidence.text}")
    if not identification.evidence:
        print("  evidence   none")


def replay(client, episode, args, safe, summary):
    """Streams one episode and prints it; True when it went well."""
    print(f"{episode.id} ({episode.info.scenario}, {len(episode.steps)} "
          f"steps)  truth {truth(episode)}")
    try:
        answers = client.run_episode(
            episode, model_set=args.model_set, engines=args.engines,
            plan_events=args.plan_events, realtime=args.realtime,
            speed=args.speed, timeout=args.deadline or None,
            start_options={"identify_at_end_only": args.identify_at_end_only})
        failure = None
    except ww.StreamError as e:
        answers, failure = e.answers, e
    for r in answers.errors:
        print(f"  refused seq {r.seq}: code {r.error.code}, {r.error.field}: "
              f"{r.error.message}")
    for f in answers.failures:
        print(f"  stream broke on {f}; resumed after {f.wait:.2f} s")
    if failure is not None:
        print(f"  stream failed: {failure}")
    final = answers.final_identification
    if final is None:
        print("  no identification at End")
        return False
    session = answers.session
    model = f"{session.model_set}/{session.model_version}" if session else "?"
    print(f"  {len(answers.steps)} steps answered, model {model}")
    print_identification(episode, final, safe, summary)
    return failure is None and not answers.errors


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Streams recorded episodes to wentwrongd and prints "
        "every engine's verdict beside the truth.")
    parser.add_argument("path", help="a data set folder or an "
                        "episodes/<id>.jsonl file inside one")
    parser.add_argument("--server", required=True,
                        help="wentwrongd's gRPC address HOST:PORT, or "
                        "several comma-separated (replicas tried in turn)")
    parser.add_argument("--model-set", default="",
                        help="model set (default: the server's default)")
    parser.add_argument("--engines", default="",
                        help="engines, comma-separated (default: all)")
    parser.add_argument("--plan-events", action="store_true",
                        help="send plan events derived from the actions")
    parser.add_argument("--identify-at-end-only", action="store_true",
                        help="identify at End only, not at the detection")
    parser.add_argument("--realtime", action="store_true",
                        help="send observations at their recorded times")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="speed factor of --realtime (default 1)")
    parser.add_argument("--deadline", type=float, default=0,
                        help="seconds each stream may take (0: no limit)")
    parser.add_argument("--connect-timeout", type=float, default=10,
                        help="seconds to wait for the server (default 10)")
    parser.add_argument("--max-attempts", type=int, default=5,
                        help="attempts per stream, the first included "
                        "(default 5; 1: no retry)")
    parser.add_argument("--initial-backoff", type=float, default=0.2,
                        help="seconds before the first retry (default 0.2)")
    parser.add_argument("--max-backoff", type=float, default=5.0,
                        help="longest wait between attempts (default 5)")
    parser.add_argument("--tls-ca", help="speak TLS; the server's "
                        "certificate must chain to this PEM file")
    parser.add_argument("--tls-cert", help="client certificate (PEM) for "
                        "mutual TLS, with --tls-key")
    parser.add_argument("--tls-key", help="the client certificate's key")
    parser.add_argument("--tls-server-name", help="the name the server's "
                        "certificate must carry (default: the target's "
                        "host)")
    parser.add_argument("--token-file", help="a file holding the bearer "
                        "token sent with every call")
    args = parser.parse_args(argv)
    args.engines = [e for e in args.engines.split(",") if e and e != "all"]
    if not args.speed > 0 or args.deadline < 0 or \
            not args.connect_timeout > 0:
        parser.error("--speed and --connect-timeout must be > 0, "
                     "--deadline >= 0")
    try:
        dataset = ww.read_episodes(args.path)
    except ww.DatasetError as e:
        print(f"replay_dataset.py: {e}", file=sys.stderr)
        return 1
    try:
        retry = ww.RetryPolicy(max_attempts=args.max_attempts,
                               initial_backoff=args.initial_backoff,
                               max_backoff=args.max_backoff)
        tls = None
        if args.tls_ca or args.tls_cert or args.tls_key or \
                args.tls_server_name:
            tls = ww.Tls(ca=args.tls_ca, cert=args.tls_cert,
                         key=args.tls_key, server_name=args.tls_server_name)
        token = None
        if args.token_file:
            with open(args.token_file) as f:
                token = f.read().strip()
        client = ww.Client(args.server.split(","), retry=retry, tls=tls,
                           token=token)
    except (ValueError, OSError) as e:
        parser.error(str(e))
    summary = Summary()
    with client:
        try:
            client.wait_until_ready(args.connect_timeout)
        except ww.ServerError as e:
            print(f"replay_dataset.py: {e}", file=sys.stderr)
            return 1
        print(f"== replaying {len(dataset.episodes)} episodes to "
              f"{args.server}")
        for episode in dataset.episodes:
            ok = replay(client, episode, args, dataset.safe_class, summary)
            summary.streamed += ok
            summary.failed += not ok
    summary.print()
    return 0 if summary.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
