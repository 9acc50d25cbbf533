#!/usr/bin/env bash
# The companion's tlog read by pymavlink: runs `qavoid demo` (trains if needed, flies the
# built-in SITL over loopback UDP) into a temporary directory and checks its flight.tlog with
# check_companion_tlog.py. Uses the .venv that tests/peers/run.sh creates (run that first, or
# have pymavlink importable by python3). Usage: tests/peers/companion.sh  (exit 0 = pass)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
[ -x "$PY" ] || PY=python3
"$PY" -c "import pymavlink" 2>/dev/null || { echo "companion peers: pymavlink missing: run tests/peers/run.sh first (it creates .venv)" >&2; exit 1; }
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
timeout 1800 cargo build --quiet --bin qavoid
timeout 120 target/debug/qavoid demo --out "$WORK" --decisions 20 >"$WORK/demo.log" 2>&1 || { cat "$WORK/demo.log" >&2; echo "companion peers: qavoid demo failed" >&2; exit 1; }
timeout 60 "$PY" tests/peers/check_companion_tlog.py "$WORK/flight.tlog"
