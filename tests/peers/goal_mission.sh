#!/usr/bin/env bash
# `qavoid fly --mission` against `qavoid sitl`, with the mission uploaded by an independent
# ground station on a second link: pymavlink (tests/peers/goal_mission_upload.py) to the PX4
# profile (mission ends with LAND) and to the ArduPilot profile (seq 0 home, ends with RTL), and
# MAVSDK's mission plugin (tests/peers/goal_mission_mavsdk.py) to the PX4 profile (RTL after). A post
# stands on the straight line between the two waypoints (tests/peers/goal_world.toml); each run
# must reach every waypoint, land, and touch nothing. Uses the .venv of tests/peers/run.sh
# (created there on first use). Usage: tests/peers/goal_mission.sh (exit code 0 = pass)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
BIN=target/debug/qavoid
WORK=$(mktemp -d)
SITL_PID=""
say() { echo "== goal peers: $*"; }
fail() { echo "goal peers: FAILED: $*" >&2; exit 1; }
cleanup() {
  if [ -n "$SITL_PID" ] && kill -0 "$SITL_PID" 2>/dev/null; then kill -INT "$SITL_PID" 2>/dev/null || true; fi
  rm -rf "$WORK"
}
trap cleanup EXIT
"$PY" -c "import pymavlink" 2>/dev/null || fail "no pymavlink in .venv: run tests/peers/run.sh once (it installs it)"
timeout 1800 cargo build --quiet --bin qavoid || fail "cargo build --bin qavoid failed"
# A free UDP port below Linux's ephemeral range (32768-60999): the SITL binds its extra links
# to port 0, and an ephemeral port just released by this check could be handed to it before the
# peer that was meant to listen there binds it.
free_port() {
  "$PY" -c '
import random, socket
for _ in range(200):
    p = random.randint(20000, 32000)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", p))
    except OSError:
        continue
    print(p)
    break
'
}
"$BIN" train --config configs/paper.toml --episodes 100 --eval-starts 0 --out "$WORK/table" -q \
  || fail "training the table failed"
# The goal-conditioned table (configs/goal.toml, seed 1): the learned policy flies one mission.
"$BIN" train --config configs/goal.toml --out "$WORK/goal" -q >"$WORK/goal-train.log" 2>&1 \
  || { cat "$WORK/goal-train.log" >&2; fail "training the goal table failed"; }

# fly_mission PROFILE UPLOADER [TABLE]: SITL up, mission uploaded by UPLOADER (pymavlink or
# mavsdk), flown by qavoid (TABLE: the paper's, so the seen-map planner steers, or a goal
# table), checked.
fly_mission() {
  local profile=$1 uploader=$2 table=${3:-$WORK/table/qtable.json} gcs companion out="$WORK/$1-$2.out"
  gcs=$(free_port)
  if [ "$profile" = px4 ]; then
    local off; off=$(free_port)
    "$BIN" sitl --profile px4 --world tests/peers/goal_world.toml --no-gcs --offboard-bind 127.0.0.1:0 \
      --offboard-send "127.0.0.1:$off" --udp-out "127.0.0.1:$gcs" --speedup 4 >"$WORK/sitl-$profile.log" 2>&1 &
    companion="udpin:127.0.0.1:$off"
  else
    local tcp; tcp=$(free_port)
    "$BIN" sitl --profile ardupilot --world tests/peers/goal_world.toml --no-gcs --tcp "127.0.0.1:$tcp" \
      --udp-out "127.0.0.1:$gcs" --speedup 4 >"$WORK/sitl-$profile.log" 2>&1 &
    companion="tcpout:127.0.0.1:$tcp"
  fi
  SITL_PID=$!
  for _ in $(seq 50); do
    grep -q "Ctrl-C" "$WORK/sitl-$profile.log" 2>/dev/null && break
    kill -0 "$SITL_PID" 2>/dev/null || { cat "$WORK/sitl-$profile.log" >&2; fail "$profile: qavoid sitl exited at start"; }
    sleep 0.1
  done
  if [ "$uploader" = mavsdk ]; then
    timeout 90 "$PY" tests/peers/goal_mission_mavsdk.py --port "$gcs" >"$WORK/mavsdk.log" 2>&1 \
      || { cat "$WORK/mavsdk.log" "$WORK/sitl-$profile.log" >&2; fail "$profile: the MAVSDK upload failed"; }
    grep "PASS" "$WORK/mavsdk.log"
  else
    timeout 60 "$PY" tests/peers/goal_mission_upload.py --port "$gcs" --profile "$profile" \
      || { cat "$WORK/sitl-$profile.log" >&2; fail "$profile: the upload failed"; }
  fi
  timeout 300 "$BIN" fly --connect "$companion" --qtable "$table" \
    --world tests/peers/goal_world.toml --mission --picture "$WORK/$profile-$uploader.png" >"$out" 2>"$WORK/$profile.err" \
    || { cat "$out" "$WORK/$profile.err" >&2; fail "$profile: qavoid fly --mission failed"; }
  cat "$out"
  grep -q "flight completed, landed" "$out" || fail "$profile: did not land"
  grep -q "collisions (path samples touching the world's obstacles): 0" "$out" || fail "$profile: contact"
  grep -Eq "waypoints reached ([0-9]+)/\1," "$out" || fail "$profile: not every waypoint reached"
  grep -q "downloaded the autopilot's mission" "$WORK/$profile.err" || fail "$profile: no download"
  kill -INT "$SITL_PID" 2>/dev/null || true
  wait "$SITL_PID" 2>/dev/null || true
  SITL_PID=""
}

say "PX4 profile, pymavlink: LAND at the end"
fly_mission px4 pymavlink
say "ArduPilot profile, pymavlink: seq 0 home, RTL at the end"
fly_mission ardupilot pymavlink
say "PX4 profile, MAVSDK's mission plugin: RTL after the mission, flown by the goal-conditioned table"
fly_mission px4 mavsdk "$WORK/goal/seed-1/qtable.json"
grep -q "steering: the goal-conditioned table" "$WORK/px4.err" || fail "px4 mavsdk: the goal table did not steer"
say "goal peers passed"
