#!/usr/bin/env python3
"""Reads a tlog written by the companion (`qavoid fly --tlog`, `qavoid demo`) with pymavlink:
every record must be a valid packet (no BAD_DATA); it must hold both directions: the
autopilot's telemetry (compid 1) and the companion's HEARTBEATs and position setpoints
(compid 191). Exit code 0 = pass. Usage: check_companion_tlog.py FILE.tlog"""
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
    key = (t, m.get_srcComponent())
    counts[key] = counts.get(key, 0) + 1
total = sum(counts.values())
need = [
    ("HEARTBEAT", 1),
    ("LOCAL_POSITION_NED", 1),
    ("ATTITUDE", 1),
    ("HEARTBEAT", 191),
    ("SET_POSITION_TARGET_LOCAL_NED", 191),
    ("COMMAND_LONG", 191),
]
missing = [k for k in need if k not in counts]
has_lidar = any(t in ("OBSTACLE_DISTANCE", "DISTANCE_SENSOR") for (t, _) in counts)
print(f"companion tlog {path}: {total} messages, {bad} bad, {len(counts)} (type, compid) pairs")
if bad or missing or not has_lidar or total < 100:
    print(f"companion tlog check: FAIL: bad={bad} missing={missing} lidar={has_lidar}", file=sys.stderr)
    sys.exit(1)
print("companion tlog check: PASS")
