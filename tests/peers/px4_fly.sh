#!/usr/bin/env bash
# `qavoid fly` on the real PX4 SITL (../shared/px4/, SIH quad, speed 5) among obstacles that
# only `qavoid lidar-sim` knows: it puts PX4's local origin at north -6, east 6 of
# tests/peers/px4_world.toml, follows PX4's pose on its GCS link (udpout 18570+N) and sends the
# scan in as OBSTACLE_DISTANCE (sysid N+1, compid 158), which PX4 forwards to its offboard link
# where the companion listens (udpin 14540+N). Four flights, each on a fresh PX4:
#   1. goal: take-off, the goal-conditioned table (configs/goal.toml, seed 1) to local (14, 0)
#      around the post on the straight line, land;
#   2. cruise: the cruise table (configs/cruise.toml, seed 1) to the same goal, on the move
#      (position + velocity targets at 20 Hz, decisions at 5 Hz of PX4's clock), land;
#   3. wander: the long-flight design (configs/long-flight.toml, seed 1), 30 decisions, land;
#   4. mission: two waypoints uploaded by MAVSDK's mission plugin (px4_mission_upload.py, on the
#      offboard port before the companion takes it; the last one lands), flown by
#      `qavoid fly --mission`.
# Each is judged from PX4's own flight log (.ulg, pyulog; check_px4_flight.py): no obstacle
# surface of the world nearer than 0.9 m while airborne, it climbed and moved, (goal) reached the
# goal, disarmed on the ground. Skips (exit 0, SKIPPED) where PX4 is not beside the clone.
# The shield's threshold is 2.5 m (--shield-distance-m), not the 1.2 m collision distance: PX4 on
# SIH strays from the straight line between two position setpoints by 0.20-0.30 m (median) and
# 0.6-0.8 m (95th percentile) by its own log, because its EKF's velocity errs by 0.17-0.22 m/s
# (std) against SIH's truth while SIH's GPS velocity errs by 0.06-0.08 m/s (docs/SITL.md,
# "Against real PX4"); with the 1.2 m threshold the goal table's moves end 1.0-1.1 m from a
# post and PX4's straying took it to 0.57 m of one; with 2.0 m three of four goal flights in one
# session passed the first post at 0.85-0.92 m (docs/SITL.md). The threshold's cone looks only
# ±30° ahead: with it alone one goal flight at 2.5 m passed a post beside its track at 0.71 m,
# so the stop-and-go flights also fly the shield's side rule (--shield-side-m 1.5: no move's way
# passes any return nearer than that unless it is that near already; the cruise table's brake
# keeps its own corridor).
# Usage: tests/peers/px4_fly.sh   (QAVOID_BIN=path to use a built qavoid; KEEP_DIR=dir keeps the
# tables, PX4 logs and flight logs; PX4_SPEED=X another speed factor)
NAME="px4 flights"
source "$(dirname "$0")/px4_common.sh"
WORLD=tests/peers/px4_world.toml
SPAWN=-6,6
CLEARANCE_M=0.9
SHIELD_M=${SHIELD_M:-2.5}
SIDE_M=${SIDE_M:-1.5}

say "training the goal table (configs/goal.toml, seed 1), the cruise table (configs/cruise.toml, seed 1) and the long-flight design (seed 1)"
timeout 300 "$BIN" train --config configs/goal.toml --out "$WORK/goal" -q >"$WORK/goal-train.log" 2>&1 \
  || { tail -20 "$WORK/goal-train.log" >&2; fail "training the goal table"; }
timeout 300 "$BIN" train --config configs/cruise.toml --out "$WORK/cruise" -q >"$WORK/cruise-train.log" 2>&1 \
  || { tail -20 "$WORK/cruise-train.log" >&2; fail "training the cruise table"; }
timeout 300 "$BIN" train --config configs/long-flight.toml --seed 1 --out "$WORK/long" -q \
  >"$WORK/long-train.log" 2>&1 || { tail -20 "$WORK/long-train.log" >&2; fail "training the long-flight design"; }

# flight NAME [fly args...]: a fresh PX4 and lidar-sim, `qavoid fly` on the offboard link, land;
# leaves PX4's flight log in ULG. PX4 SIH sometimes fails its own sensors right after boot
# ("MAG #0 failed: TIMEOUT", then a failsafe to ALTCTL before the companion decided anything):
# such a start is not the companion's flight, and is retried once on a fresh PX4, saying so.
flight() {
  local name=$1 t0=$SECONDS try
  shift
  for try in 1 2; do
    start_px4
    if [ -n "${BEFORE_FLY:-}" ]; then "$BEFORE_FLY"; fi
    start_lidar "$WORLD" "$SPAWN"
    say "$name: qavoid fly ${*}"
    if timeout 150 "$BIN" fly --connect "udpin:127.0.0.1:$((14540 + PX4_INST))" --altitude 2 --land-at-end \
      --shield-distance-m "$SHIELD_M" --tlog "$WORK/$name.tlog" --log "$WORK/$name.jsonl" "$@" >"$WORK/$name.out" 2>"$WORK/$name.err"; then
      break
    fi
    if [ "$try" = 1 ] && grep -q "someone else took control" "$WORK/$name.out" \
      && grep -q "^  decisions 0," "$WORK/$name.out" && grep -q "failed:  TIMEOUT" "$PX4_RUN.log"; then
      say "$name: PX4 failed its own sensors at start and left OFFBOARD before any decision: retrying once on a fresh PX4"
      grep -E "TIMEOUT|[Ff]ailsafe" "$PX4_RUN.log" | head -5 >&2 || true
      stop_lidar
      stop_px4
      continue
    fi
    cat "$WORK/$name.out" "$WORK/$name.err" "$PX4_RUN-lidar.log" >&2; tail -30 "$PX4_RUN.log" >&2; fail "$name: qavoid fly on PX4"
  done
  grep -E "flight completed|decisions|waypoints reached|goal" "$WORK/$name.out" || true
  kill -0 "$LIDAR_PID" 2>/dev/null || { cat "$PX4_RUN-lidar.log" >&2; fail "$name: lidar-sim stopped during the flight"; }
  stop_lidar
  grep -q "scans sent" "$PX4_RUN-lidar.log" || true
  stop_px4
  ULG=$(newest_ulg)
  [ -n "$ULG" ] || fail "$name: PX4 wrote no flight log under $PX4_RUN"
  say "$name: $((SECONDS - t0)) s from PX4's start to its stop"
}

judge() { # judge NAME [check args...]
  local name=$1
  shift
  say "$name: judged from PX4's flight log ($(basename "$ULG"))"
  timeout 120 "$PY" tests/peers/check_px4_flight.py "$ULG" --world "$WORLD" "--spawn=$SPAWN" \
    --clearance-m "$CLEARANCE_M" "$@" || fail "$name: the flight check (above)"
}

flight goal --qtable "$WORK/goal/seed-1/qtable.json" --goal 14,0 --shield-side-m "$SIDE_M"
judge goal --goal=14,0 --min-path-m 10
flight cruise --qtable "$WORK/cruise/seed-1/qtable.json" --goal 14,0
judge cruise --goal=14,0 --min-path-m 10
flight wander --qtable "$WORK/long/seed-1/qtable.json" --steps 30 --shield-side-m "$SIDE_M"
judge wander --min-path-m 5

upload_mission() {
  say "mission: MAVSDK uploads two waypoints on the offboard port $((14540 + PX4_INST))"
  timeout 90 "$PY" tests/peers/px4_mission_upload.py --port "$((14540 + PX4_INST))" \
    --waypoint 3,-2 --waypoint 14,0 >"$WORK/mavsdk.log" 2>&1 \
    || { cat "$WORK/mavsdk.log" >&2; tail -30 "$PX4_RUN.log" >&2; fail "mission: the MAVSDK upload failed"; }
  grep PASS "$WORK/mavsdk.log"
}
BEFORE_FLY=upload_mission flight mission --qtable "$WORK/goal/seed-1/qtable.json" --mission --shield-side-m "$SIDE_M"
grep -q "downloaded the autopilot's mission" "$WORK/mission.err" || fail "mission: the companion did not download PX4's mission"
grep -Eq "waypoints reached ([0-9]+)/\1," "$WORK/mission.out" || fail "mission: not every waypoint reached"
judge mission --goal=14,0 --min-path-m 10
say "passed: goal, cruise, wander and MAVSDK mission flights on the real PX4, judged from its own logs"
