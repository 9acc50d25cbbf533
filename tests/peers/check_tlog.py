#!/usr/bin/env python3
"""Reads a tlog written by `qavoid sitl --tlog` with pymavlink: every record must be a valid
packet (no BAD_DATA), and it must contain the core telemetry. Exit code 0 = pass."""
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

path = sys.argv[1]
log = mavutil.mavlink_connection(path, dialect="ardupilotmega")
counts, bad = {}, 0
while True:
    m = log.recv_msg()
    if m is None:
        break
    t = m.get_type()
    if t == "BAD_DATA":
        bad += 1
        continue
    counts[t] = counts.get(t, 0) + 1
total = sum(counts.values())
need = ["HEARTBEAT", "LOCAL_POSITION_NED", "OBSTACLE_DISTANCE", "COMMAND_ACK", "STATUSTEXT"]
missing = [t for t in need if t not in counts]
print(f"tlog {path}: {total} messages, {bad} bad, {len(counts)} types")
if bad or missing or total < 100:
    print(f"tlog check: FAIL: bad={bad} missing={missing}", file=sys.stderr)
    sys.exit(1)
print("tlog check: PASS")
