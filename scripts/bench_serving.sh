#!/usr/bin/env bash
# The serving yardstick (docs/performance.md, "Serving against the
# transport"): drives bench/stream_echo_server (the same StreamEpisode
# method, a fixed StepResult of wentwrongd's size, no session) and then
# wentwrongd on models/ with the same `wentwrong load`, at each number of
# robots of ROBOTS x 10 Hz and in closed loop, a fresh server for every run
# on 127.0.0.1, and prints both figures and their ratio.
#
# Usage: scripts/bench_serving.sh [BUILD_DIR]
# Environment: ROBOTS (default "1000 3000 5000"), DURATION seconds per run
# (default 10), CLOSED_ROBOTS and IN_FLIGHT for the closed loop (default 200
# robots keeping 4 observations each unanswered), PACERS (the generator's
# pacing threads, default 2), SERVER_FLAGS (extra wentwrongd flags),
# WENTWRONGD (another wentwrongd binary, to compare builds against the same
# echo and load), KEEP=DIR (keep every run's output there).
set -euo pipefail
build=${1:-build}
bin=$build/bin
robots_levels=${ROBOTS:-1000 3000 5000}
duration=${DURATION:-10}
closed_robots=${CLOSED_ROBOTS:-200}
in_flight=${IN_FLIGHT:-4}
pacers=${PACERS:-2}
server_flags=${SERVER_FLAGS:-}
wentwrongd=${WENTWRONGD:-$bin/wentwrongd}
for b in $wentwrongd $bin/wentwrong $bin/stream_echo_server; do
  [[ -x $b ]] || { echo "bench_serving: $b is not built" >&2; exit 1; }
done
work=${KEEP:-$(mktemp -d)}
mkdir -p "$work"
server_pid=
cleanup() {
  if [[ -n $server_pid ]]; then kill "$server_pid" 2>/dev/null || true; fi
  if [[ -z ${KEEP:-} ]]; then rm -rf "$work"; fi
}
trap cleanup EXIT

# Starts server $1 (echo or wentwrongd) and sets server_pid and port.
start_server() {
  local name=$1 ready=$work/ready
  rm -f "$ready"
  if [[ $name == echo ]]; then
    "$bin/stream_echo_server" --address 127.0.0.1:0 --port-file "$ready" \
      >"$work/server.log" 2>&1 &
  else
    # shellcheck disable=SC2086
    "$wentwrongd" --models models --grpc-address 127.0.0.1:0 \
      --http-address 127.0.0.1:0 --ready-file "$ready" $server_flags \
      >"$work/server.log" 2>&1 &
  fi
  server_pid=$!
  for _ in $(seq 600); do
    [[ -s $ready ]] && grep -q '[0-9]' "$ready" && break
    kill -0 "$server_pid" 2>/dev/null || { cat "$work/server.log"; exit 1; }
    sleep 0.1
  done
  if [[ $name == echo ]]; then
    port=$(tr -d '[:space:]' <"$ready")
  else
    sleep 0.2  # the ready file is written whole; read it after the write
    port=$(sed -n 's/.*"grpc_port": *\([0-9][0-9]*\).*/\1/p' "$ready")
  fi
}

stop_server() {
  kill "$server_pid" 2>/dev/null || true
  wait "$server_pid" 2>/dev/null || true
  server_pid=
}

# One run: $1 server, $2 label, the rest the load's flags.
run() {
  local name=$1 label=$2
  shift 2
  start_server "$name"
  local out=$work/$name-$label
  echo "load_average $(cut -d' ' -f1-3 /proc/loadavg)" >"$out.txt"
  "$bin/wentwrong" load --server "127.0.0.1:$port" --server-pid "$server_pid" \
    --duration "$duration" --pacing-threads "$pacers" \
    --summary-json "$out.json" "$@" >>"$out.txt" 2>&1 || true
  stop_server
  printf '  %-10s %-12s %s\n' "$name" "$label" \
    "$(grep -E '^step latency|^observations' "$out.txt" | tr -s ' ' | paste -sd';')"
}

echo "== serving yardstick: echo and wentwrongd, ${duration} s a run," \
  "load average $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
for server in echo wentwrongd; do
  for r in $robots_levels; do
    run "$server" "open-$r" --robots "$r" --rate 10
  done
  run "$server" closed --robots "$closed_robots" --in-flight "$in_flight"
done

python3 - "$work" "$robots_levels" "$closed_robots" "$in_flight" <<'EOF'
import json, re, sys
work, levels, closed_robots, in_flight = sys.argv[1], sys.argv[2].split(), sys.argv[3], sys.argv[4]

def load(server, label):
    base = f"{work}/{server}-{label}"
    try:
        j = json.load(open(base + ".json"))
    except (OSError, ValueError):
        j = {}
    text = open(base + ".txt").read()
    m = re.search(r"([0-9.]+) us per observation", text)
    j["cpu_us"] = float(m.group(1)) if m else float("nan")
    m = re.search(r"^load_average (\S+)", text, re.M)
    j["load"] = m.group(1) if m else "?"
    return j

def ratio(a, b):
    return a / b if b else float("nan")

print("\n| robots x 10 Hz | server | answered/s | p50 ms | p99 ms | ticks late | tick lateness p99 ms | server CPU/obs | load avg |")
print("|---|---|---|---|---|---|---|---|---|")
knee = {}
for server in ("echo", "wentwrongd"):
    knee[server] = 0
    for r in levels:
        j = load(server, f"open-{r}")
        due = int(r) * 10
        ok = (j.get("latency_p99_ms", 1e9) < 20 and j.get("late_ticks", 1) == 0
              and j.get("observations_per_second", 0) >= 0.98 * due
              and j.get("unexpected", 1) == 0)
        if ok:
            knee[server] = max(knee[server], int(r))
        print(f"| {r} | {server} | {j.get('observations_per_second', 0):,.0f} of {due:,} | "
              f"{j.get('latency_p50_ms', float('nan')):.2f} | {j.get('latency_p99_ms', float('nan')):.2f} | "
              f"{j.get('late_ticks', '?')} | {j.get('tick_lateness_p99_ms', float('nan')):.2f} | "
              f"{j['cpu_us']:.1f} us | {j['load']} |")
for server in ("echo", "wentwrongd"):
    j = load(server, "closed")
    print(f"| closed loop, {closed_robots} x {in_flight} in flight | {server} | "
          f"{j.get('observations_per_second', 0):,.0f} | {j.get('latency_p50_ms', float('nan')):.2f} | "
          f"{j.get('latency_p99_ms', float('nan')):.2f} | - | - | {j['cpu_us']:.1f} us | {j['load']} |")

print("\nwentwrongd against the echo (ratios from this run):")
for r in levels:
    e, w = load("echo", f"open-{r}"), load("wentwrongd", f"open-{r}")
    print(f"  {r:>5} robots: p99 {ratio(w.get('latency_p99_ms', 0), e.get('latency_p99_ms', 0)):.2f} x the echo's, "
          f"answered {ratio(w.get('observations_per_second', 0), e.get('observations_per_second', 0)):.3f} of it, "
          f"CPU/obs {w['cpu_us'] - e['cpu_us']:+.1f} us")
e, w = load("echo", "closed"), load("wentwrongd", "closed")
print(f"  closed loop: {ratio(w.get('observations_per_second', 0), e.get('observations_per_second', 0)):.3f} of the echo's throughput")
print(f"  knee (most robots of {', '.join(levels)} with p99 < 20 ms, no tick late by a period, "
      f"98 % answered): echo {knee['echo']}, wentwrongd {knee['wentwrongd']}"
      + (f" ({ratio(knee['wentwrongd'], knee['echo']):.2f})" if knee['echo'] else ""))
errors = sum(load(s, l).get("unexpected", 0) for s in ("echo", "wentwrongd")
             for l in [f"open-{r}" for r in levels] + ["closed"])
print(f"  unexpected outcomes (refused requests, failed streams) over all runs: {errors}")
EOF
