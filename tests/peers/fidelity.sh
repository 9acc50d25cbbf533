#!/usr/bin/env bash
# The fidelity probe: fidelity_probe.py observes `qavoid sitl --profile ardupilot` and real
# ArduCopter SITL (../shared/ardupilot/, speed-up 10, with its posts) with the same script, then
# diffs the two records against tests/peers/fidelity_known.toml and fails on a difference that is
# not listed there. Skips (exit 0, SKIPPED) where ArduPilot is not beside the clone.
# Usage: tests/peers/fidelity.sh   (QAVOID_BIN=path to use a built qavoid; KEEP_DIR=dir keeps
# both records, the difference list and the logs)
NAME="fidelity probe"
source "$(dirname "$0")/ardupilot_common.sh"
PROBE=tests/peers/fidelity_probe.py

# Our SITL with the EKF warm-up real ArduCopter has (~40 s simulated), so the pre-EKF answers are
# compared at the same moment; everything else is the built-in ardupilot profile.
grep -q '^SIM_EKF_READY_S = ' configs/autopilot/ardupilot.toml \
  || fail "configs/autopilot/ardupilot.toml has no 'SIM_EKF_READY_S = ' line to set to 40"
sed 's/^SIM_EKF_READY_S = .*/SIM_EKF_READY_S = 40.0/' configs/autopilot/ardupilot.toml >"$WORK/ardupilot-ekf40.toml"

say "qavoid sitl --profile ardupilot (speedup 10)"
port=$(free_tcp_port)
"$BIN" sitl --profile ardupilot --profile-file "$WORK/ardupilot-ekf40.toml" --world tests/peers/probe_world.toml \
  --tcp "127.0.0.1:$port" --speedup 10 >"$WORK/qavoid-sitl.log" 2>&1 &
SITL_PID=$!
watch_child "$SITL_PID"
for _ in $(seq 50); do grep -q "Ctrl-C" "$WORK/qavoid-sitl.log" 2>/dev/null && break; sleep 0.1; done
grep -q "Ctrl-C" "$WORK/qavoid-sitl.log" || { cat "$WORK/qavoid-sitl.log" >&2; fail "qavoid sitl did not start within 5 s"; }
timeout 170 "$PY" "$PROBE" observe --connect "tcp:127.0.0.1:$port" --out "$WORK/qavoid.json" \
  || { tail -30 "$WORK/qavoid-sitl.log" >&2; fail "the probe against qavoid sitl"; }
kill -INT "$SITL_PID" 2>/dev/null || true
stop_child "$SITL_PID"; SITL_PID=""

say "real ArduCopter"
start_arducopter
timeout 170 "$PY" "$PROBE" observe --connect "tcp:127.0.0.1:$AP_PORT" --out "$WORK/ardupilot.json" \
  --params-from "$WORK/qavoid.json" || { tail -30 "$WORK/arducopter.log" >&2; fail "the probe against ArduCopter"; }
stop_arducopter

say "differences (reference: ArduCopter; candidate: qavoid sitl)"
"$PY" "$PROBE" diff "$WORK/ardupilot.json" "$WORK/qavoid.json" --known tests/peers/fidelity_known.toml \
  --out "$WORK/differences.txt" || fail "a difference not in tests/peers/fidelity_known.toml (above)"
