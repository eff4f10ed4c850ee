# Sourced by the demos (scripts/demo.sh, scripts/demo_loop.sh): a
# wentwrongd in the background, its cleanup and the wait until it serves.
# The sourcing script sets `work` (a temporary folder, removed at exit),
# `ready` (the --ready-file), `log` (the server's output) and
# `server_pid` (empty until the server runs; empty again once stopped).

# Stops the server first (before anything that may fail, such as writing
# to a closed pipe), then says so; removes $work.
demo_cleanup() {
  local status=$?
  trap - EXIT INT TERM HUP PIPE
  if [[ -n "$server_pid" ]] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
    {
      echo "== a step failed: stopped wentwrongd (pid $server_pid); its log:"
      cat "$log"
    } 2>/dev/null || true
  fi
  rm -rf "$work"
  exit "$status"
}
trap demo_cleanup EXIT
trap 'exit 130' INT TERM HUP PIPE

# Waits up to 60 s for $ready to name the ports; exits 1 (with the log)
# when the server exits first or is not ready by then. Sets grpc_port and
# http_port.
demo_wait_ready() {
  for _ in $(seq 600); do
    grep -q '"http_port"' "$ready" 2>/dev/null && break
    if ! kill -0 "$server_pid" 2>/dev/null; then
      echo "wentwrongd exited before it was ready; its log:"
      cat "$log"
      server_pid=""
      exit 1
    fi
    sleep 0.1
  done
  if ! grep -q '"http_port"' "$ready" 2>/dev/null; then
    echo "wentwrongd was not ready after 60 s"
    exit 1
  fi
  grpc_port=$(sed -n 's/.*"grpc_port": *\([0-9][0-9]*\).*/\1/p' "$ready")
  http_port=$(sed -n 's/.*"http_port": *\([0-9][0-9]*\).*/\1/p' "$ready")
}
