#!/usr/bin/env python3
"""The soak: one wentwrongd under many robots for a long time, with idle,
reconnecting and misbehaving clients mixed in, a model reload every few
minutes and once a corrupted bundle dropped into the model folder.

Starts wentwrongd on free local ports over a copy of models/ in a temporary
folder, drives it with `wentwrong load` (its mix options), samples every
--sample-every seconds the server's resident memory (/proc/PID/status),
its /metrics (open sessions, errors, idle evictions, reloads, the version
served) and the load's figures of the interval (p99 step latency), and at
the end writes report.md (a markdown table and the checks) into --out.

Checks (each failure makes the exit code 1):
  - no unexpected outcome: no refused request or failed stream of a robot,
    every reopened episode complete, every idle client told why, every
    misbehaving client given its expected error;
  - every kind of mixed-in client exercised (when its fraction is > 0);
  - memory flat: the median RSS of the run's last W seconds is at most
    (1 + --rss-tolerance) times the median of W seconds from the baseline,
    min(5 minutes, a third of the run) after the start, W = min(2 minutes,
    a sixth of the run);
  - no crash: wentwrongd alive at every sample and exiting 0 on SIGTERM;
  - the health probes answered 200 throughout (on --health-address and
    --http-address) while a client sends chunked bodies over
    --max-message-bytes (each answered 413) and --slow-header-connections
    connections send their headers slowly (each cut at the header
    deadline); scripts/soak_http.py;
  - every good reload swapped in its new version; the corrupted bundle
    refused (wentwrong_model_reloads_total{result="failed"} up by one) with
    the version before it still served and still answering.

Usage: scripts/soak.py [--minutes 30] [--robots 1000] [--rate 10] ...
(--help lists every option). The CI version:
  scripts/soak.py --minutes 2 --robots 200 --reload-every 30
"""

import argparse
import datetime
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

import soak_http

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_args(argv):
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--minutes", type=float, default=30, help="length of the run")
    p.add_argument("--robots", type=int, default=1000,
                   help="clients in all (robots and mixed-in clients)")
    p.add_argument("--rate", type=float, default=10,
                   help="observations per second of each robot")
    p.add_argument("--idle-fraction", type=float, default=0.02,
                   help="fraction of the clients that go silent")
    p.add_argument("--misbehave-fraction", type=float, default=0.02,
                   help="fraction of the clients that send bad requests")
    p.add_argument("--reconnect-fraction", type=float, default=0.05,
                   help="fraction of the robots that cut and reopen streams")
    p.add_argument("--resume", action=argparse.BooleanOptionalAction,
                   default=True,
                   help="reopened streams resume (StartOptions.resume) "
                        "instead of starting over")
    p.add_argument("--reload-every", type=float, default=300,
                   help="seconds between model reloads (SIGHUP); each drops a "
                        "new version of the model set first")
    p.add_argument("--corrupt-at", type=int, default=0,
                   help="the reload (1, 2, ...) whose new version has a "
                        "corrupted bundle; 0: the middle one")
    p.add_argument("--idle-timeout", type=float, default=20,
                   help="wentwrongd's --idle-timeout, seconds")
    p.add_argument("--sample-every", type=float, default=10,
                   help="seconds between samples")
    p.add_argument("--rss-tolerance", type=float, default=0.10,
                   help="allowed growth of RSS from the baseline to the end")
    p.add_argument("--channels", type=int, default=4,
                   help="gRPC connections of the robots")
    p.add_argument("--slow-header-connections", type=int, default=4,
                   help="connections sending their HTTP headers a line a "
                        "second")
    p.add_argument("--engines", default="",
                   help="engines of every stream (empty: all)")
    p.add_argument("--bin", default=os.path.join(REPO, "build", "bin"),
                   help="folder of wentwrongd and wentwrong")
    p.add_argument("--models", default=os.path.join(REPO, "models"),
                   help="model folder copied for the server")
    p.add_argument("--data", default=os.path.join(REPO, "data", "sample"),
                   help="episodes the robots stream")
    p.add_argument("--out", default=os.path.join(REPO, "build", "soak"),
                   help="output folder (report.md, samples.csv, logs)")
    p.add_argument("--table-every", type=float, default=0,
                   help="seconds between the rows of the report's summary "
                        "table (0: every sample for runs up to 5 minutes, "
                        "else 150)")
    a = p.parse_args(argv)
    if a.minutes <= 0 or a.robots < 1 or a.rate <= 0 or a.sample_every <= 0:
        p.error("--minutes, --robots, --rate and --sample-every must be > 0")
    if a.reload_every < 0 or a.idle_timeout <= 0:
        p.error("--reload-every must be >= 0 and --idle-timeout > 0")
    return a


def log(message):
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%H:%M:%S")
    print(f"soak {stamp} {message}", flush=True)


# --- /metrics ---------------------------------------------------------------

METRIC = re.compile(r'^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(.*)\})?\s+(\S+)')
LABEL = re.compile(r'(\w+)="((?:[^"\\]|\\.)*)"')


def parse_metrics(text):
    """[(name, {label: value}, float)] of a Prometheus text page."""
    out = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = METRIC.match(line)
        if m:
            out.append((m.group(1), dict(LABEL.findall(m.group(3) or "")),
                        float(m.group(4))))
    return out


def metric_sum(metrics, name, **labels):
    return sum(v for n, l, v in metrics
               if n == name and all(l.get(k) == w for k, w in labels.items()))


def served_versions(metrics):
    return sorted({l.get("version", "") for n, l, v in metrics
                   if n == "wentwrong_model_info" and v == 1})


def fetch_metrics(port):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics",
                                timeout=5) as r:
        return parse_metrics(r.read().decode())


def rss_mib(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def cpu_seconds(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


# --- model versions -----------------------------------------------------------

def crc32c(data):
    table = crc32c.table
    if table is None:
        table = []
        for i in range(256):
            c = i
            for _ in range(8):
                c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
            table.append(c)
        crc32c.table = table
    c = 0xFFFFFFFF
    for b in data:
        c = table[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


crc32c.table = None


def version_name():
    now = datetime.datetime.now(datetime.timezone.utc)
    return now.strftime("%Y%m%dT%H%M%S.") + f"{now.microsecond // 1000:03d}Z"


def drop_version(set_dir, source, corrupt):
    """Copies version `source` of set_dir as a new, newer version (MANIFEST
    last, so the server never sees it half written); with `corrupt`, its
    lstm.pb is cut to half its bytes and the MANIFEST made to match, so the
    checksum passes and the bundle itself is what is refused."""
    name = version_name()
    while os.path.exists(os.path.join(set_dir, name)) or name <= source:
        time.sleep(0.002)
        name = version_name()
    src, dst = os.path.join(set_dir, source), os.path.join(set_dir, name)
    os.mkdir(dst)
    with open(os.path.join(src, "MANIFEST")) as f:
        manifest = json.load(f)
    for b in manifest["bundles"]:
        shutil.copyfile(os.path.join(src, b["file"]), os.path.join(dst, b["file"]))
        if corrupt and b["engine"] == "lstm":
            path = os.path.join(dst, b["file"])
            with open(path, "rb") as f:
                data = f.read()
            data = data[: len(data) // 2]
            with open(path, "wb") as f:
                f.write(data)
            b["bytes"], b["crc32c"] = len(data), crc32c(data)
    manifest["version"] = name
    tmp = os.path.join(dst, "MANIFEST.tmp")
    with open(tmp, "w") as f:
        json.dump(manifest, f, indent=2)
    os.rename(tmp, os.path.join(dst, "MANIFEST"))
    return name


# --- the run ------------------------------------------------------------------

def wait_for(predicate, seconds, step=0.1):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return predicate()


def last_csv_row(path):
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    if len(lines) < 2:
        return None
    header = lines[0].split(",")
    values = lines[-1].split(",")
    if len(values) != len(header):
        return None
    return dict(zip(header, (float(v) for v in values)))


def main(argv):
    a = parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    duration = a.minutes * 60
    work = tempfile.mkdtemp(prefix="wentwrong-soak-")
    models = os.path.join(work, "models")
    shutil.copytree(a.models, models)
    set_dir = os.path.join(models, "default")
    ready = os.path.join(work, "ready.json")
    reloads_planned = int(duration // a.reload_every) if a.reload_every else 0
    # The last reload must leave time to see it served.
    while reloads_planned and reloads_planned * a.reload_every > duration - 15:
        reloads_planned -= 1
    corrupt_at = a.corrupt_at or (reloads_planned + 1) // 2
    resume = a.resume

    server_log = open(os.path.join(a.out, "wentwrongd.log"), "w")
    server = subprocess.Popen(
        [os.path.join(a.bin, "wentwrongd"), "--grpc-address", "127.0.0.1:0",
         "--http-address", "127.0.0.1:0", "--models", models,
         "--health-address", "127.0.0.1:0",
         "--ready-file", ready, "--idle-timeout", str(a.idle_timeout),
         "--dashboard-dir", "", "--state-dir", os.path.join(a.out, "state")],
        stdout=server_log, stderr=subprocess.STDOUT)
    if not wait_for(lambda: os.path.exists(ready) or server.poll() is not None, 60):
        log("wentwrongd did not get ready")
        return 1
    if server.poll() is not None:
        log(f"wentwrongd exited with {server.returncode}; see wentwrongd.log")
        return 1
    with open(ready) as f:
        ports = json.load(f)
    log(f"wentwrongd pid {server.pid}, gRPC {ports['grpc_port']}, HTTP "
        f"{ports['http_port']}; {a.robots} clients at {a.rate} Hz for "
        f"{a.minutes:g} min; reloads every {a.reload_every:g} s "
        f"({reloads_planned}, corrupted at #{corrupt_at}); resume {resume}")

    metrics = fetch_metrics(ports["http_port"])
    versions = served_versions(metrics)
    served = versions[-1] if versions else ""
    csv_path = os.path.join(a.out, "load.csv")
    summary_path = os.path.join(a.out, "load.json")
    for path in (csv_path, summary_path):
        if os.path.exists(path):
            os.remove(path)
    load_cmd = [
        os.path.join(a.bin, "wentwrong"), "load",
        "--server", f"127.0.0.1:{ports['grpc_port']}",
        "--robots", str(a.robots), "--rate", str(a.rate),
        "--duration", str(duration), "--data", a.data,
        "--channels", str(a.channels), "--engines", a.engines,
        "--server-pid", str(server.pid),
        "--report-every", str(a.sample_every), "--report-csv", csv_path,
        "--summary-json", summary_path,
        "--idle-fraction", str(a.idle_fraction),
        "--misbehave-fraction", str(a.misbehave_fraction),
        "--reconnect-fraction", str(a.reconnect_fraction),
        "--not-reading-seconds", str(a.idle_timeout + 10),
        "--give-up-seconds", str(2 * a.idle_timeout + 40)]
    if resume:
        load_cmd.append("--resume")
    load_log = open(os.path.join(a.out, "load.log"), "w")
    load = subprocess.Popen(load_cmd, stdout=load_log, stderr=subprocess.STDOUT)
    http_clients = soak_http.HttpClients(
        ports["http_port"], ports["health_port"], a.slow_header_connections)
    http_clients.start()

    samples, reloads, failures = [], [], []
    crashed = False
    t0 = time.monotonic()
    # A second after the load's interval report, so that it is written.
    next_sample, next_reload, reload_no = a.sample_every + 1, a.reload_every, 0
    cpu0, cpu_t0 = cpu_seconds(server.pid), time.monotonic()
    load_cpu0 = cpu_seconds(load.pid)
    load_cpu_last = None  # (CPU seconds, when) at the last sample
    while load.poll() is None:
        now = time.monotonic() - t0
        if a.reload_every and reload_no < reloads_planned and now >= next_reload:
            reload_no += 1
            next_reload += a.reload_every
            corrupt = reload_no == corrupt_at
            before = fetch_metrics(ports["http_port"])
            ok0 = metric_sum(before, "wentwrong_model_reloads_total", result="ok")
            failed0 = metric_sum(before, "wentwrong_model_reloads_total",
                                 result="failed")
            answered0 = metric_sum(before, "wentwrong_observations_total")
            new = drop_version(set_dir, served, corrupt)
            server.send_signal(signal.SIGHUP)
            key = "failed" if corrupt else "ok"
            base = failed0 if corrupt else ok0
            after = wait_for(lambda: (lambda m: m if metric_sum(
                m, "wentwrong_model_reloads_total", result=key) > base else None)(
                    fetch_metrics(ports["http_port"])), 10, 0.2)
            after = after or fetch_metrics(ports["http_port"])
            now_served = served_versions(after)
            event = {"t": round(now), "no": reload_no, "version": new,
                     "corrupt": corrupt, "served_after": now_served}
            if corrupt:
                # Still answering on the old version a little later.
                time.sleep(min(5, a.sample_every))
                later = fetch_metrics(ports["http_port"])
                event["answered_since"] = (
                    metric_sum(later, "wentwrong_observations_total") - answered0)
                event["refused"] = metric_sum(
                    after, "wentwrong_model_reloads_total", result="failed") > failed0
                event["ok"] = (event["refused"] and now_served == [served]
                               and event["answered_since"] > 0)
            else:
                event["ok"] = now_served == [new]
                if event["ok"]:
                    served = new
            reloads.append(event)
            log(f"reload #{reload_no}: {'corrupted ' if corrupt else ''}version "
                f"{new}: served {','.join(now_served)}: "
                f"{'as expected' if event['ok'] else 'NOT as expected'}")
        if now >= next_sample:
            next_sample += a.sample_every
            if server.poll() is not None:
                crashed = True
                log(f"wentwrongd exited with {server.returncode}")
                break
            try:
                m = fetch_metrics(ports["http_port"])
            except OSError as e:
                log(f"/metrics: {e}")
                m = []
            row = last_csv_row(csv_path) or {}
            cpu = cpu_seconds(server.pid)
            load_now = cpu_seconds(load.pid)
            if load_now is not None:
                load_cpu_last = (load_now, time.monotonic())
            sample = {
                "t": round(now),
                "rss_mib": rss_mib(server.pid),
                "sessions": metric_sum(m, "wentwrong_active_sessions"),
                "observations": metric_sum(m, "wentwrong_observations_total"),
                "stream_errors": metric_sum(m, "wentwrong_stream_errors_total"),
                "refused": metric_sum(m, "wentwrong_requests_refused_total"),
                "idle_evicted": metric_sum(m, "wentwrong_episodes_total",
                                           outcome="idle"),
                "reloads_ok": metric_sum(m, "wentwrong_model_reloads_total",
                                         result="ok"),
                "reloads_failed": metric_sum(m, "wentwrong_model_reloads_total",
                                             result="failed"),
                "version": ",".join(served_versions(m)),
                "server_cpu": cpu,
                "load_t": row.get("t_s"),
                "answered": row.get("answered"),
                "interval_s": row.get("interval_s"),
                "p99_ms": row.get("p99_ms"),
                "max_ms": row.get("max_ms"),
                "unexpected": (row.get("request_errors", 0)
                               + row.get("stream_errors", 0)
                               + row.get("reconnect_failures", 0)
                               + row.get("mix_unexpected", 0)) if row else None,
            }
            samples.append(sample)
            log(f"t {sample['t']} s: RSS {sample['rss_mib']:.1f} MiB, "
                f"{sample['sessions']:.0f} sessions, p99 "
                f"{sample['p99_ms'] if sample['p99_ms'] is not None else '-'} ms, "
                f"server errors {sample['stream_errors'] + sample['refused']:.0f}"
                f", unexpected {sample['unexpected']}, idle evicted "
                f"{sample['idle_evicted']:.0f}")
        time.sleep(0.2)
    elapsed = time.monotonic() - t0
    cpu1 = cpu_seconds(server.pid)
    http_counts, http_examples = http_clients.finish()
    log(f"HTTP clients: {http_counts}")
    try:
        load.wait(timeout=duration + 300)
    except subprocess.TimeoutExpired:
        load.kill()
        failures.append("wentwrong load did not finish")
    final = fetch_metrics(ports["http_port"]) if server.poll() is None else []
    if server.poll() is None:
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
            failures.append("wentwrongd did not stop within 60 s of SIGTERM")
    if server.returncode != 0:
        crashed = True
    shutil.rmtree(work, ignore_errors=True)

    summary = {}
    try:
        with open(summary_path) as f:
            summary = json.load(f)
    except (OSError, ValueError) as e:
        failures.append(f"no load summary ({e})")

    # --- checks ---
    if crashed:
        failures.append(f"wentwrongd crashed or exited {server.returncode}")
    unexpected = summary.get("unexpected")
    if unexpected != 0:
        failures.append(f"{unexpected} unexpected outcomes: "
                        f"{summary.get('error_examples', [])} "
                        f"{summary.get('mix_unexpected_examples', [])}")
    if a.idle_fraction > 0:
        idle, told = summary.get("idle_streams", 0), summary.get("idle_told_why", 0)
        if idle == 0 or told != idle:
            failures.append(f"idle clients: {idle} streams evicted, {told} told why")
    if a.misbehave_fraction > 0:
        for kind, n in summary.get("misbehaved", {}).items():
            if n == 0:
                failures.append(f"misbehaviour {kind} never got its error")
    if a.reconnect_fraction > 0 and summary.get("reconnects_checked", 0) == 0:
        failures.append("no reopened episode was checked complete")
    for r in reloads:
        if not r["ok"]:
            failures.append(f"reload #{r['no']} ({'corrupted ' if r['corrupt'] else ''}"
                            f"version {r['version']}) not as expected: served "
                            f"{r['served_after']}")
    if reloads_planned and len(reloads) < reloads_planned:
        failures.append(f"{len(reloads)} of {reloads_planned} reloads ran")
    if 0 < corrupt_at <= reloads_planned and not any(r["corrupt"] for r in reloads):
        failures.append("the corrupted bundle was never dropped")
    failures += soak_http.checks(http_counts, http_examples, a.minutes)
    summary["http_clients"] = http_counts
    memory = memory_check(samples, duration)
    if not memory:
        failures.append("too few memory samples")
    elif memory["end"] > memory["baseline"] * (1 + a.rss_tolerance):
        failures.append(
            f"memory grew: {memory['end']:.1f} MiB at the end, "
            f"{memory['baseline']:.1f} MiB from {memory['baseline_t']:.0f} s")
    server_cpu = (cpu1 - cpu0) / elapsed if cpu1 is not None and cpu0 is not None else None
    load_cpu = None
    if load_cpu0 is not None and load_cpu_last is not None:
        load_cpu = (load_cpu_last[0] - load_cpu0) / (load_cpu_last[1] - t0)

    write_report(a, samples, reloads, summary, final, memory, failures,
                 server_cpu, load_cpu, resume, load_cmd)
    write_samples(a, samples)
    for f in failures:
        log(f"FAILED: {f}")
    log(f"{'PASSED' if not failures else 'FAILED'}: report in "
        f"{os.path.join(a.out, 'report.md')}")
    return 1 if failures else 0


def median(values):
    v = sorted(values)
    n = len(v)
    return (v[n // 2] + v[(n - 1) // 2]) / 2


def memory_check(samples, duration):
    """The RSS figures of the memory check: the median of the samples in
    the window of W = min(120 s, a sixth of the run) from the baseline time
    min(5 minutes, a third of the run), the median of the last W seconds of
    samples, the largest, and the least-squares slope from the baseline on.
    Medians, since RSS moves by several MiB from sample to sample (a 4 MiB
    request, 3,000 answers piling up). Empty with fewer than four samples."""
    rss = [s for s in samples if s["rss_mib"] is not None]
    if len(rss) < 4:
        return {}
    baseline_t = min(300, duration / 3)
    window = min(120, duration / 6)
    base = [s for s in rss if baseline_t <= s["t"] < baseline_t + window]
    if not base:
        base = [min(rss, key=lambda s: abs(s["t"] - baseline_t))]
    last_t = rss[-1]["t"]
    tail = [s for s in rss if s["t"] > last_t - window] or rss[-1:]
    memory = {"baseline_t": base[0]["t"], "baseline": median(
        [s["rss_mib"] for s in base]), "end": median(
        [s["rss_mib"] for s in tail]), "max": max(s["rss_mib"] for s in rss),
        "window": window}
    after = [s for s in rss if s["t"] >= base[0]["t"]]
    n = len(after)
    if n >= 2:
        mt = sum(s["t"] for s in after) / n
        mr = sum(s["rss_mib"] for s in after) / n
        var = sum((s["t"] - mt) ** 2 for s in after)
        memory["slope_mib_per_hour"] = 3600 * sum(
            (s["t"] - mt) * (s["rss_mib"] - mr) for s in after) / var if var else 0
    return memory


def write_samples(a, samples):
    if not samples:
        return
    keys = list(samples[0].keys())
    with open(os.path.join(a.out, "samples.csv"), "w") as f:
        f.write(",".join(keys) + "\n")
        for s in samples:
            f.write(",".join("" if s[k] is None else str(s[k]) for k in keys) + "\n")


def fmt(value, spec="{:.1f}"):
    return "–" if value is None else spec.format(value)


def write_report(a, samples, reloads, summary, final, memory, failures,
                 server_cpu, load_cpu, resume, load_cmd):
    every = a.table_every or (a.sample_every if a.minutes <= 5 else 150)
    rows, last_t = [], None
    for i, s in enumerate(samples):
        if last_t is None or s["t"] - last_t >= every - 1 or i == len(samples) - 1:
            rows.append(s)
            last_t = s["t"]
    lines = [
        "# Soak report", "",
        f"{a.robots} clients at {a.rate:g} Hz for {a.minutes:g} min "
        f"(idle {a.idle_fraction:g}, misbehaving {a.misbehave_fraction:g}, "
        f"reconnecting {a.reconnect_fraction:g}{', resuming' if resume else ''}); "
        f"wentwrongd --idle-timeout {a.idle_timeout:g}; a reload every "
        f"{a.reload_every:g} s.", "",
        f"Verdict: **{'PASSED' if not failures else 'FAILED'}**", "",
    ]
    if summary.get("http_clients"):
        lines += ["HTTP clients (scripts/soak_http.py): " + ", ".join(
            f"{k} {v}" for k, v in summary["http_clients"].items()), ""]
    for f in failures:
        lines.append(f"- FAILED: {f}")
    if failures:
        lines.append("")
    lines += [
        "| time | RSS MiB | sessions | answered/s | p99 ms | max ms | server "
        "errors (all) | unexpected | idle evictions | version |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in rows:
        rate = (s["answered"] / s["interval_s"]
                if s["answered"] is not None and s["interval_s"] else None)
        lines.append(
            f"| {s['t'] // 60:.0f}:{s['t'] % 60:02.0f} | {fmt(s['rss_mib'])} | "
            f"{s['sessions']:.0f} | {fmt(rate, '{:.0f}')} | "
            f"{fmt(s['p99_ms'], '{:.2f}')} | {fmt(s['max_ms'], '{:.1f}')} | "
            f"{s['stream_errors'] + s['refused']:.0f} | "
            f"{fmt(s['unexpected'], '{:.0f}')} | {s['idle_evicted']:.0f} | "
            f"{s['version'][-12:]} |")
    lines += ["", "## Load", ""]
    if summary:
        lines += [
            f"- observations answered {summary['observations_answered']} "
            f"({summary['observations_per_second']:.0f}/s), step latency p50 "
            f"{summary['latency_p50_ms']:.2f} ms, p99 {summary['latency_p99_ms']:.2f}"
            f" ms, max {summary['latency_max_ms']:.1f} ms",
            f"- episodes started {summary['episodes_started']}, completed "
            f"{summary['episodes_completed']}; ticks skipped "
            f"{summary['skipped_ticks']}, late {summary['late_ticks']}",
            f"- reconnects {summary['reconnects']} (resumed {summary['resumed']}, "
            f"resumes refused for another version {summary['resume_refused']}): "
            f"{summary['reconnects_checked']} checked complete, "
            f"{summary['reconnect_failures']} failed",
            f"- idle streams evicted {summary['idle_streams']}, told why "
            f"{summary['idle_told_why']}",
            "- misbehaviours given their expected error: " + ", ".join(
                f"{k} {v}" for k, v in summary["misbehaved"].items()),
            f"- unexpected outcomes {summary['unexpected']} (robots' refused "
            f"requests {summary['request_errors']}, failed streams "
            f"{summary['stream_errors']}, reconnect check failures "
            f"{summary['reconnect_failures']}, mixed-in clients "
            f"{summary['mix_unexpected']})",
        ]
    if final:
        codes = {}
        for n, l, v in final:
            if n in ("wentwrong_stream_errors_total",
                     "wentwrong_requests_refused_total") and v:
                key = ("stream " if "stream" in n else "refused ") + l.get("code", "")
                codes[key] = codes.get(key, 0) + v
        outcomes = {l.get("outcome"): v for n, l, v in final
                    if n == "wentwrong_episodes_total"}
        lines += [
            "- server errors by code (all expected when unexpected is 0): "
            + (", ".join(f"{k} {v:.0f}" for k, v in sorted(codes.items())) or "none"),
            "- server episodes by outcome: " + ", ".join(
                f"{k} {v:.0f}" for k, v in sorted(outcomes.items())),
            f"- server streams resumed "
            f"{metric_sum(final, 'wentwrong_streams_resumed_total'):.0f}, "
            f"answers not sent again "
            f"{metric_sum(final, 'wentwrong_resume_answers_suppressed_total'):.0f}",
        ]
    if server_cpu is not None:
        lines.append(f"- CPU: wentwrongd {server_cpu:.2f} cores"
                     + (f", load generator {load_cpu:.2f} cores" if load_cpu else "")
                     + f" (machine: {os.cpu_count()} CPUs)")
    lines += ["", "## Memory", ""]
    if memory:
        lines.append(
            f"RSS {memory['baseline']:.1f} MiB from {memory['baseline_t']} s "
            f"(baseline: the median of {memory['window']:.0f} s of samples), "
            f"{memory['end']:.1f} MiB at the end (the median of the last "
            f"{memory['window']:.0f} s), {memory['max']:.1f} MiB at most; slope "
            f"from the baseline on {memory.get('slope_mib_per_hour', 0):+.1f} "
            f"MiB/hour; allowed: +{100 * a.rss_tolerance:.0f} %.")
    lines += ["", "## Reloads", ""]
    for r in reloads:
        lines.append(
            f"- {r['t']} s, #{r['no']}: {'corrupted ' if r['corrupt'] else ''}"
            f"version {r['version']} dropped; served after: "
            f"{', '.join(r['served_after'])}"
            + (f"; refused: {r['refused']}; observations answered in the "
               f"next seconds {r['answered_since']:.0f}" if r["corrupt"] else "")
            + f": {'as expected' if r['ok'] else 'NOT as expected'}")
    lines += ["", "Load command: `" + " ".join(
        os.path.relpath(c, REPO) if c.startswith(REPO) else c
        for c in load_cmd) + "`", ""]
    with open(os.path.join(a.out, "report.md"), "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
