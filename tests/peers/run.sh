#!/usr/bin/env bash
# Independent MAVLink peers (pymavlink, MAVSDK-Python) against a PX4: by default `qavoid sitl
# --profile px4` over loopback UDP on free ports (and pymavlink's mavlogdump.py reads the tlog
# it wrote); with PEER_TARGET=px4-real the same peer scripts fly the real PX4 SITL
# (../shared/px4, SIH, a fresh instance per peer, its offboard link 14540+N; skips loudly where
# it is absent), so a difference between our PX4 profile and PX4 shows at once. What only our
# SITL has (its own tlog) or only our worlds give (goal_mission.sh's posts) is run against ours
# only; on the real PX4 those are tests/peers/px4_fly.sh's.
# Installs pymavlink and mavsdk into .venv/ (repo root, gitignored) on first use; every step is
# bounded in time. Usage: tests/peers/run.sh, PEER_TARGET=px4-real tests/peers/run.sh
# (from anywhere; exit code 0 = all peers pass; PEER_ONLY="pymavlink mavsdk" runs only those)
set -euo pipefail
cd "$(dirname "$0")/../.."
PEER_TARGET=${PEER_TARGET:-sitl}
# The MAVSDK peers import tests/peers/mavsdk_common.py: keep its bytecode out of the tree.
export PYTHONDONTWRITEBYTECODE=1
case "$PEER_TARGET" in
  sitl) ;;
  px4-real)
    NAME="peers (real PX4)"
    source tests/peers/px4_common.sh
    # The peers address system 1, our SITL's id; PX4 instance N is N+1 unless told (rcS applies
    # PX4_PARAM_* after its own MAV_SYS_ID): the same vehicle id, every other port its own.
    echo "param set MAV_SYS_ID 1" >"$WORK/sysid1.params"
    export PX4_PARAMS="$WORK/sysid1.params"
    ;;
  *) echo "peers: FAILED: PEER_TARGET=$PEER_TARGET: expected sitl or px4-real" >&2; exit 2 ;;
esac
SITL_PID=""
if [ "$PEER_TARGET" = sitl ]; then
VENV=.venv
PY="$VENV/bin/python"
BIN=target/debug/qavoid
WORK=$(mktemp -d)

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
fi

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

# start_target NAME SPEEDUP [sitl args]: the PX4 under test, sending its offboard link to PORT
# (set here: a free port for our SITL, 14540+N for the real PX4, whose speed factor is SPEEDUP).
start_target() {
  local name=$1 speedup=$2; shift 2
  if [ "$PEER_TARGET" = px4-real ]; then
    PX4_SPEED=$speedup start_px4
    port=$((14540 + PX4_INST))
    TARGET_LOG="$PX4_RUN.log"
  else
    port=$(free_port)
    start_sitl "$name" "$port" "$speedup" "$@"
    TARGET_LOG="$WORK/$name.log"
  fi
}
stop_target() {
  if [ "$PEER_TARGET" = px4-real ]; then stop_px4; else stop_sitl "$1"; fi
}
# wanted NAME: is this peer in PEER_ONLY (all when unset)?
wanted() { [ -z "${PEER_ONLY:-}" ] || [[ " $PEER_ONLY " == *" $1 "* ]]; }

# run_peer NAME LIMIT SCRIPT ARGS: against our SITL a failure ends the run; against the real PX4
# every peer runs and the summary lists which failed (a failure there is a difference between
# the peer's expectations, written against our SITL, and PX4: PX4 is right).
FAILED_PEERS=""
run_peer() {
  local name=$1 limit=$2; shift 2
  if ! timeout "$limit" "$PY" "$@"; then
    echo "--- the autopilot's log ($name) ---" >&2
    tail -60 "${TARGET_LOG:-$WORK/$name.log}" >&2
    [ "$PEER_TARGET" = px4-real ] || fail "$name (limit ${limit}s)"
    echo "peers: $name FAILED against the real PX4 (above)" >&2
    FAILED_PEERS="$FAILED_PEERS $name"
  fi
}

if wanted pymavlink; then
  if [ "$PEER_TARGET" = px4-real ]; then
    say "pymavlink flight (PX4 speed 4)"
    start_target pymavlink 4
  else
    say "pymavlink flight (speedup 4, with --tlog)"
    start_target pymavlink 4 --tlog "$WORK/flight.tlog"
  fi
  run_peer pymavlink 180 tests/peers/pymavlink_flight.py --port "$port"
  stop_target pymavlink
fi

if [ "$PEER_TARGET" = sitl ] && wanted pymavlink; then
  say "tlog read by mavlogdump.py"
  timeout 120 "$PY" "$VENV/bin/mavlogdump.py" "$WORK/flight.tlog" >"$WORK/dump.txt" 2>&1 \
    || { tail -20 "$WORK/dump.txt" >&2; fail "mavlogdump.py could not read the tlog"; }
  if grep -q "BAD_DATA" "$WORK/dump.txt"; then
    grep -m 5 "BAD_DATA" "$WORK/dump.txt" >&2
    fail "mavlogdump.py found bad packets in the tlog"
  fi
  echo "mavlogdump.py: $(wc -l <"$WORK/dump.txt") messages, no BAD_DATA"
  run_peer tlog 120 tests/peers/check_tlog.py "$WORK/flight.tlog"
fi

if wanted legs; then
  say "the leg analysis of scripts/bendyruler-compare (synthetic track and tlog, about 1 s)"
  timeout 60 "$PY" tests/peers/test_legs_analysis.py || fail "tests/peers/test_legs_analysis.py (above)"
fi

if wanted mission_pymavlink; then
  say "pymavlink mission: upload, download, AUTO.MISSION flight (speedup 4)"
  start_target mission_pymavlink 4
  run_peer mission_pymavlink 240 tests/peers/mission_pymavlink.py --port "$port"
  stop_target mission_pymavlink
fi

if wanted mavsdk; then
  say "MAVSDK flight (speedup 3: modest, MAVSDK keeps its own 3 s wall-clock timeouts)"
  start_target mavsdk 3
  run_peer mavsdk 300 tests/peers/mavsdk_flight.py --port "$port"
  stop_target mavsdk
fi

if wanted mission_mavsdk; then
  say "MAVSDK mission plugin: the canonical mission example (speedup 4, the 100 x 100 m probe world)"
  WORLD=tests/peers/probe_world.toml start_target mission_mavsdk 4
  run_peer mission_mavsdk 300 tests/peers/mission_mavsdk.py --port "$port"
  stop_target mission_mavsdk
fi

if [ "$PEER_TARGET" = sitl ] && wanted goal_mission; then
  say "qavoid fly --mission after pymavlink (PX4, ArduPilot) and MAVSDK (PX4) uploads"
  timeout 900 tests/peers/goal_mission.sh || fail "goal_mission.sh"
fi

[ -z "$FAILED_PEERS" ] || fail "against the real PX4:$FAILED_PEERS failed (the others passed)"
say "all peers passed ($PEER_TARGET)"
