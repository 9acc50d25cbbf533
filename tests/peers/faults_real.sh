#!/usr/bin/env bash
# Faults mid-flight on the real autopilots (../shared/px4: PX4 SIH; ../shared/ardupilot:
# ArduCopter), each on a fresh SITL at speed 1 (FAULT_SPEED=X another; PX4's rcS scales its
# link-loss timeouts with its factor, ArduPilot does not, so 1 keeps every clock the wall's):
#   cut2, cut10  the companion's link cut both ways for 2 s / 10 s (tests/peers/cut_relay.py
#                between the autopilot and the companion's udpin port; ArduCopter over UDP,
#                its SERIAL1 `udpclient:`);
#   lidar        the lidar stops for 5 s (PX4: `qavoid lidar-sim` stopped with SIGSTOP, then
#                SIGCONT; ArduCopter: the relay drops its DISTANCE_SENSOR towards the companion);
#   kill9        the companion killed with SIGKILL, started again 3 s later.
# Each fault comes 3 s after the companion started avoiding (its "phase: avoid"). What the autopilot did is read from
# its own record (PX4: vehicle_status in its .ulg; ArduCopter: HEARTBEAT and STATUSTEXT seen by
# tests/peers/ap_monitor.py on its TCP SERIAL0), what the companion did from its exit code, output
# and decision log; every tlog and decision log is checked to read back (faults_report.py).
# Any flight left armed is landed by tests/peers/land_now.py so the logs close. The table rows
# go to stdout and, with ROWS=FILE, into FILE (docs/RELIABILITY.md, "Faults on the real
# autopilots"). Usage: tests/peers/faults_real.sh [px4|ardupilot] [FAULT...]  (both, all four
# by default; QAVOID_BIN, KEEP_DIR as the other drivers). Not in scripts/test-all (~12 min).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${1:-}" ]; then
  rc=0
  bash tests/peers/faults_real.sh px4 || rc=1
  bash tests/peers/faults_real.sh ardupilot || rc=1
  exit "$rc"
fi
AUTOPILOT=$1
shift
FAULTS=${*:-cut2 cut10 lidar kill9}
SPEED=${FAULT_SPEED:-1}
case "$AUTOPILOT" in
  px4) NAME="faults (real PX4)"; source tests/peers/px4_common.sh ;;
  ardupilot) NAME="faults (real ArduCopter)"; source tests/peers/ardupilot_common.sh
    python_peers pyulog=pyulog ;;
  *) echo "faults_real.sh: the autopilot is px4 or ardupilot, not '$AUTOPILOT'" >&2; exit 2 ;;
esac

# The tables: PX4's goal flight of px4_fly.sh; ArduCopter's long-flight design for its 8 sectors.
if [ "$AUTOPILOT" = px4 ]; then
  say "training the goal table (configs/goal.toml, seed 1)"
  timeout 300 "$BIN" train --config configs/goal.toml --out "$WORK/table" -q >"$WORK/train.log" 2>&1 \
    || { tail -20 "$WORK/train.log" >&2; fail "training the goal table"; }
  FLY_ARGS=(--qtable "$WORK/table/seed-1/qtable.json" --goal 14,0 --altitude 2 --shield-distance-m 2.0)
else
  say "training the long-flight design for 8 proximity sectors (seed 1)"
  timeout 600 "$BIN" train --config configs/long-flight.toml --sensor distance_sensor8 --seed 1 \
    --out "$WORK/table" >"$WORK/train.log" 2>&1 || { tail -20 "$WORK/train.log" >&2; fail "qavoid train"; }
  FLY_ARGS=(--qtable "$WORK/table/seed-1/qtable.json" --steps 25 --altitude 3)
fi

# companion N: `qavoid fly` number N of this fault run on udpin CP, in the background (FLY_PID).
companion() {
  local n=$1
  "$BIN" fly --connect "udpin:127.0.0.1:$CP" "${FLY_ARGS[@]}" --land-at-end \
    --tlog "$RUN/fly$n.tlog" --log "$RUN/fly$n.jsonl" >"$RUN/fly$n.out" 2>"$RUN/fly$n.err" &
  FLY_PID=$!
  watch_child "$FLY_PID"
}

# wait_exit PID LIMIT: WAIT_RC = the exit code of PID, or 124 after LIMIT s (then it is killed).
wait_exit() {
  local pid=$1 limit=$2
  WAIT_RC=0
  for _ in $(seq $((limit * 10))); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then stop_child "$pid"; WAIT_RC=124; return; fi
  wait "$pid" 2>/dev/null || WAIT_RC=$?
}

fault_run() {
  local fault=$1 rc1 rc2=none t0=$SECONDS
  RUN="$WORK/$fault"
  mkdir -p "$RUN"
  echo pass >"$RUN/mode"
  CP=$(free_udp_port)
  if [ "$AUTOPILOT" = px4 ]; then
    PX4_SPEED=$SPEED start_px4
    start_lidar tests/peers/px4_world.toml -6,6
    RELAY_LISTEN=$((14540 + PX4_INST))
  else
    RELAY_LISTEN=$(free_udp_port)
  fi
  "$PY" tests/peers/cut_relay.py --listen "$RELAY_LISTEN" --forward "$CP" --mode-file "$RUN/mode" \
    --stats "$RUN/relay.json" 2>"$RUN/relay.err" &
  local relay=$!
  watch_child "$relay"
  local monitor=""
  if [ "$AUTOPILOT" = ardupilot ]; then
    AP_SPEEDUP=$SPEED AP_UDP_PORT=$RELAY_LISTEN start_arducopter
    "$PY" tests/peers/ap_monitor.py --connect "tcp:127.0.0.1:$AP_PORT" --out "$RUN/autopilot.jsonl" \
      2>"$RUN/monitor.err" &
    monitor=$!
    watch_child "$monitor"
    # ArduPilot streams no position until its EKF has one (~40 s of its time): at speed 1 longer
    # than the companion's 30 s pre-flight wait, so the companion starts once the monitor saw one
    for _ in $(seq 900); do grep -q '"pos"' "$RUN/autopilot.jsonl" 2>/dev/null && break; sleep 0.1; done
    grep -q '"pos"' "$RUN/autopilot.jsonl" 2>/dev/null || fail "$fault: ArduCopter gave no position within 90 s"
  fi
  companion 1
  local first=$FLY_PID
  # the companion's messages (stderr, unbuffered; its decision log is written in blocks)
  for _ in $(seq 1800); do
    grep -q 'phase: avoid' "$RUN/fly1.err" 2>/dev/null && break
    kill -0 "$first" 2>/dev/null || break
    sleep 0.1
  done
  grep -q 'phase: avoid' "$RUN/fly1.err" 2>/dev/null \
    || { cat "$RUN/fly1.err" >&2; fail "$fault: the companion did not start avoiding within 180 s"; }
  sleep 3
  date +%s.%N >"$RUN/fault.start"
  say "$fault: injected"
  case "$fault" in
    cut2) echo cut >"$RUN/mode"; sleep 2; echo pass >"$RUN/mode" ;;
    cut10) echo cut >"$RUN/mode"; sleep 10; echo pass >"$RUN/mode" ;;
    lidar)
      if [ "$AUTOPILOT" = px4 ]; then kill -STOP "$LIDAR_PID"; sleep 5; kill -CONT "$LIDAR_PID"
      else echo nolidar >"$RUN/mode"; sleep 5; echo pass >"$RUN/mode"; fi ;;
    kill9) kill -KILL "$first"; wait "$first" 2>/dev/null || true; sleep 3 ;;
  esac
  date +%s.%N >"$RUN/fault.end"
  if [ "$fault" = kill9 ]; then
    rc1=137
    companion 2
    wait_exit "$FLY_PID" 300
    rc2=$WAIT_RC
  else
    wait_exit "$first" 300
    rc1=$WAIT_RC
  fi
  say "$fault: companion exit $rc1 (restarted: $rc2); landing what is still armed"
  stop_child "$relay"
  # the relay is gone: land the vehicle on its port if it is still armed
  timeout 150 "$PY" tests/peers/land_now.py --listen "$RELAY_LISTEN" >"$RUN/land.out" 2>&1 \
    || { cat "$RUN/land.out" >&2; fail "$fault: the vehicle could not be landed after the flight"; }
  [ -z "$monitor" ] || { sleep 1; stop_child "$monitor"; }
  local logarg=()
  if [ "$AUTOPILOT" = px4 ]; then
    stop_lidar
    stop_px4
    logarg=(--ulg "$(newest_ulg)")
  else
    stop_arducopter
    logarg=(--monitor "$RUN/autopilot.jsonl")
  fi
  timeout 120 "$PY" tests/peers/faults_report.py --autopilot "$AUTOPILOT" --fault "$fault" --dir "$RUN" \
    --exit1 "$rc1" --exit2 "$rc2" --speed "$SPEED" --seconds $((SECONDS - t0)) "${logarg[@]}" | tee -a "$WORK/rows.md" \
    || fail "$fault: the report (above)"
}

for f in $FAULTS; do
  case "$f" in cut2 | cut10 | lidar | kill9) fault_run "$f" ;; *) fail "unknown fault '$f' (cut2 cut10 lidar kill9)" ;; esac
done
[ -z "${ROWS:-}" ] || cat "$WORK/rows.md" >>"$ROWS"
say "done: $(wc -l <"$WORK/rows.md") rows"
