#!/usr/bin/env bash
# Independent MAVLink peers against `qavoid sitl`: pymavlink and MAVSDK-Python fly the built-in
# SITL over loopback UDP on free ports, and pymavlink's mavlogdump.py reads the tlog it wrote.
# Installs pymavlink and mavsdk into .venv/ (repo root, gitignored) on first use; every step is
# bounded in time. Usage: tests/peers/run.sh   (from anywhere; exit code 0 = all peers pass)
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV=.venv
PY="$VENV/bin/python"
# The MAVSDK peers import tests/peers/mavsdk_common.py: keep its bytecode out of the tree.
export PYTHONDONTWRITEBYTECODE=1
BIN=target/debug/qavoid
WORK=$(mktemp -d)
SITL_PID=""

say() { echo "== peers: $*"; }
fail() { echo "peers: FAILED: $*" >&2; exit 1; }
cleanup() {
  if [ -n "$SITL_PID" ] && kill -0 "$SITL_PID" 2>/dev/null; then kill -INT "$SITL_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

command -v python3 >/dev/null || fail "python3 not found: install Python 3.9 or newer"
if [ ! -x "$PY" ]; then
  say "creating $VENV"
  python3 -m venv "$VENV" || fail "python3 -m venv failed (Debian/Ubuntu: apt install python3-venv)"
fi
if ! "$PY" -c "import pymavlink, mavsdk" 2>/dev/null; then
  say "installing pymavlink and mavsdk into $VENV"
  timeout 600 "$VENV/bin/pip" install --quiet --disable-pip-version-check pymavlink mavsdk \
    || fail "pip install pymavlink mavsdk failed (is the package registry reachable?)"
fi

say "building qavoid"
timeout 1800 cargo build --quiet --bin qavoid || fail "cargo build --bin qavoid failed"

free_port() {
  "$PY" -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# start_sitl NAME PORT SPEEDUP [extra args]: the SITL sends its offboard link to 127.0.0.1:PORT.
# The world is tests/peers/open.toml unless WORLD names another.
start_sitl() {
  local name=$1 port=$2 speedup=$3; shift 3
  "$BIN" sitl --profile px4 --world "${WORLD:-tests/peers/open.toml}" --no-gcs --offboard-bind 127.0.0.1:0 --offboard-send "127.0.0.1:$port" \
    --speedup "$speedup" "$@" >"$WORK/$name.log" 2>&1 &
  SITL_PID=$!
  for _ in $(seq 50); do
    grep -q "Ctrl-C" "$WORK/$name.log" 2>/dev/null && return 0
    kill -0 "$SITL_PID" 2>/dev/null || { cat "$WORK/$name.log" >&2; fail "$name: qavoid sitl exited at start"; }
    sleep 0.1
  done
  cat "$WORK/$name.log" >&2
  fail "$name: qavoid sitl did not start within 5 s"
}

stop_sitl() {
  local name=$1
  kill -INT "$SITL_PID" 2>/dev/null || true
  for _ in $(seq 50); do
    kill -0 "$SITL_PID" 2>/dev/null || break
    sleep 0.1
  done
  if kill -0 "$SITL_PID" 2>/dev/null; then
    kill -KILL "$SITL_PID" 2>/dev/null || true
    fail "$name: qavoid sitl did not stop within 5 s of Ctrl-C"
  fi
  wait "$SITL_PID" 2>/dev/null || { cat "$WORK/$name.log" >&2; fail "$name: qavoid sitl exited with an error"; }
  SITL_PID=""
}

run_peer() {
  local name=$1 limit=$2; shift 2
  if ! timeout "$limit" "$PY" "$@"; then
    echo "--- qavoid sitl log ($name) ---" >&2
    cat "$WORK/$name.log" >&2
    fail "$name (limit ${limit}s)"
  fi
}

say "pymavlink flight (speedup 4, with --tlog)"
port=$(free_port)
start_sitl pymavlink "$port" 4 --tlog "$WORK/flight.tlog"
run_peer pymavlink 180 tests/peers/pymavlink_flight.py --port "$port"
stop_sitl pymavlink

say "tlog read by mavlogdump.py"
timeout 120 "$PY" "$VENV/bin/mavlogdump.py" "$WORK/flight.tlog" >"$WORK/dump.txt" 2>&1 \
  || { tail -20 "$WORK/dump.txt" >&2; fail "mavlogdump.py could not read the tlog"; }
if grep -q "BAD_DATA" "$WORK/dump.txt"; then
  grep -m 5 "BAD_DATA" "$WORK/dump.txt" >&2
  fail "mavlogdump.py found bad packets in the tlog"
fi
echo "mavlogdump.py: $(wc -l <"$WORK/dump.txt") messages, no BAD_DATA"
run_peer tlog 120 tests/peers/check_tlog.py "$WORK/flight.tlog"

say "the leg analysis of scripts/bendyruler-compare (synthetic track and tlog, about 1 s)"
timeout 60 "$PY" tests/peers/test_legs_analysis.py || fail "tests/peers/test_legs_analysis.py (above)"

say "pymavlink mission: upload, download, AUTO.MISSION flight (speedup 4)"
port=$(free_port)
start_sitl mission_pymavlink "$port" 4
run_peer mission_pymavlink 240 tests/peers/mission_pymavlink.py --port "$port"
stop_sitl mission_pymavlink

say "MAVSDK flight (speedup 3: modest, MAVSDK keeps its own 3 s wall-clock timeouts)"
port=$(free_port)
start_sitl mavsdk "$port" 3
run_peer mavsdk 300 tests/peers/mavsdk_flight.py --port "$port"
stop_sitl mavsdk

say "MAVSDK mission plugin: the canonical mission example (speedup 4, the 100 x 100 m probe world)"
port=$(free_port)
WORLD=tests/peers/probe_world.toml start_sitl mission_mavsdk "$port" 4
run_peer mission_mavsdk 300 tests/peers/mission_mavsdk.py --port "$port"
stop_sitl mission_mavsdk

say "qavoid fly --mission after pymavlink (PX4, ArduPilot) and MAVSDK (PX4) uploads"
timeout 900 tests/peers/goal_mission.sh || fail "goal_mission.sh"

say "all peers passed"
