#!/usr/bin/env bash
# The PX4 fidelity probe: px4_fidelity_probe.py observes `qavoid sitl --profile px4` and the real
# PX4 SITL (../shared/px4/, SIH, speed 2) with the same script on the offboard link, then diffs
# the two records against tests/peers/px4_fidelity_known.toml and fails on a difference that is
# not listed there. Skips (exit 0, SKIPPED) where PX4 is not beside the clone.
# Usage: tests/peers/px4_fidelity.sh   (QAVOID_BIN=path to use a built qavoid; KEEP_DIR=dir keeps
# both records, the difference list and the logs)
NAME="px4 fidelity probe"
source "$(dirname "$0")/px4_common.sh"
PROBE=tests/peers/px4_fidelity_probe.py

say "qavoid sitl --profile px4 (speedup 10)"
port=$("$PY" -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$BIN" sitl --profile px4 --world tests/peers/probe_world.toml --no-gcs --offboard-bind 127.0.0.1:0 \
  --offboard-send "127.0.0.1:$port" --speedup 10 >"$WORK/qavoid-sitl.log" 2>&1 &
SITL_PID=$!
watch_child "$SITL_PID"
for _ in $(seq 50); do grep -q "Ctrl-C" "$WORK/qavoid-sitl.log" 2>/dev/null && break; sleep 0.1; done
grep -q "Ctrl-C" "$WORK/qavoid-sitl.log" || { cat "$WORK/qavoid-sitl.log" >&2; fail "qavoid sitl did not start within 5 s"; }
timeout 170 "$PY" "$PROBE" observe --connect "udpin:127.0.0.1:$port" --out "$WORK/qavoid.json" \
  || { tail -30 "$WORK/qavoid-sitl.log" >&2; fail "the probe against qavoid sitl"; }
stop_child "$SITL_PID"; SITL_PID=""

# PX4 at speed 2 (PX4_SPEED overrides): at 5-10 on a busy 2-core machine its MAVLink thread
# drops stream samples and replies, and the record compares the machine's load.
KNOWN=${PX4_KNOWN:-tests/peers/px4_fidelity_known.toml}
observe_px4() {
  PX4_SPEED=${PX4_SPEED:-2} start_px4
  timeout 170 "$PY" "$PROBE" observe --connect "udpin:127.0.0.1:$((14540 + PX4_INST))" --out "$WORK/px4.json" \
    || { tail -30 "$PX4_RUN.log" >&2; fail "the probe against PX4"; }
  stop_px4
}
diff_px4() {
  "$PY" "$PROBE" diff "$WORK/px4.json" "$WORK/qavoid.json" --known "$KNOWN" --out "$WORK/differences.txt"
}
say "real PX4"
observe_px4
say "differences (reference: PX4; candidate: qavoid sitl)"
if ! diff_px4; then
  # Even at speed 2, PX4 on this shared machine now and then loses a reply (one run recorded
  # an empty mission download after an upload it had taken). A difference of PX4's own shows
  # in a second record too; one the load made does not. Said, and kept beside the second.
  cp "$WORK/differences.txt" "$WORK/differences-first.txt"
  say "a difference not in $KNOWN (above): observing PX4 once more, on a fresh instance"
  observe_px4
  say "differences, second record of PX4"
  diff_px4 || fail "a difference not in $KNOWN (above), in both records of PX4"
  say "the second record of PX4 has no new difference: the first one's (kept in differences-first.txt) was the load's"
fi
