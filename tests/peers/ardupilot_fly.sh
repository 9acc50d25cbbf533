#!/usr/bin/env bash
# `qavoid fly` against real ArduCopter SITL (../shared/ardupilot/, speed-up 10, its simulated
# RPLidar seeing ArduPilot's field of posts): trains the long-flight design
# (configs/long-flight.toml) for ArduPilot's 8 proximity sectors (TABLE=paper: the paper's
# table, configs/paper.toml, which passes a post under 1.2 m in about 3 runs of 8), flies GUIDED
# take-off to 3 m, 50 decisions on ArduPilot's 8 DISTANCE_SENSOR sectors, lands, and then judges
# the flight from ArduPilot's own data in the tlog (check_ardupilot_flight.py): no post nearer
# than the collision distance (d_collision_m of configs/paper.toml), it moved, landed, disarmed.
# Skips (exit 0, SKIPPED) where ArduPilot is not beside the clone. Every step is bounded.
# Usage: tests/peers/ardupilot_fly.sh   (LINK=udp: over UDP, ArduPilot's --serial1 udpclient: to
# the companion's udpin port; QAVOID_BIN=path to use a built qavoid; KEEP_DIR=dir keeps
# the table, tlog, decision log, picture and logs)
NAME="ardupilot flight"
source "$(dirname "$0")/ardupilot_common.sh"
DECISIONS=50

collision_m=$("$PY" -c 'import tomllib; print(tomllib.load(open("configs/paper.toml", "rb"))["reward"]["d_collision_m"])') \
  || fail "could not read [reward] d_collision_m from configs/paper.toml"

if [ "${TABLE:-long-flight}" = paper ]; then
  say "training a table (configs/paper.toml)"
  timeout 300 "$BIN" train --config configs/paper.toml --out "$WORK/table" --eval-starts 0 >"$WORK/train.log" 2>&1 \
    || { tail -20 "$WORK/train.log" >&2; fail "qavoid train"; }
  TABLE_FILE="$WORK/table/qtable.json"
else
  say "training the long-flight design for 8 proximity sectors (configs/long-flight.toml, seed ${SEED:-1})"
  timeout 600 "$BIN" train --config configs/long-flight.toml --sensor distance_sensor8 --seed "${SEED:-1}" \
    --out "$WORK/table" >"$WORK/train.log" 2>&1 \
    || { tail -20 "$WORK/train.log" >&2; fail "qavoid train"; }
  TABLE_FILE="$WORK/table/seed-${SEED:-1}/qtable.json"
fi

CONNECT=""
if [ "${LINK:-tcp}" = udp ]; then
  # LINK=udp: over UDP, ArduPilot's SERIAL1 sending to the companion's udpin port
  AP_UDP_PORT=$("$PY" -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  CONNECT="udpin:127.0.0.1:$AP_UDP_PORT"
fi
start_arducopter
CONNECT=${CONNECT:-tcpout:127.0.0.1:$AP_PORT}
say "qavoid fly on $CONNECT: take-off to 3 m, $DECISIONS decisions, land"
timeout 150 "$BIN" fly --connect "$CONNECT" --qtable "$TABLE_FILE" --altitude 3 \
  --steps "$DECISIONS" --land-at-end --tlog "$WORK/flight.tlog" --log "$WORK/decisions.jsonl" \
  --picture "$WORK/flight.png" >"$WORK/fly.log" 2>&1 \
  || { cat "$WORK/fly.log" >&2; tail -20 "$WORK/arducopter.log" >&2; fail "qavoid fly against ArduCopter"; }
grep -E "flight completed|decisions|distance flown" "$WORK/fly.log" || true
stop_arducopter

say "the flight from ArduPilot's data (tlog)"
timeout 120 "$PY" tests/peers/check_ardupilot_flight.py "$WORK/flight.tlog" "$WORK/decisions.jsonl" \
  --decisions "$DECISIONS" --collision-m "$collision_m" || fail "the flight check (above)"
