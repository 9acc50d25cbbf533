#!/usr/bin/env python3
"""Judges a `qavoid fly` flight against real ArduCopter from ArduPilot's own data: the tlog the
companion wrote (every packet both ways) read with pymavlink, and the companion's decision log.

Passes when: ArduPilot's proximity (8 DISTANCE_SENSOR sectors, ids 10-17, orientations 0-7) never
saw a post nearer than the collision distance while airborne; the vehicle climbed, flew a path
of at least --min-path-m, came back down, and its last HEARTBEAT says disarmed; the decision log
holds the asked number of decisions. Prints what it measured. Exit code 0 = pass.
Usage: check_ardupilot_flight.py FLIGHT.tlog DECISIONS.jsonl --decisions 50 --collision-m 1.2
"""
import argparse
import json
import math
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

AIRBORNE_M = 1.0  # above the take-off point: the lidar then sees the posts, not the ground


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tlog")
    ap.add_argument("decision_log")
    ap.add_argument("--decisions", type=int, required=True)
    ap.add_argument("--collision-m", type=float, required=True)
    ap.add_argument("--min-path-m", type=float, default=10.0)
    args = ap.parse_args()

    log = mavutil.mavlink_connection(args.tlog, dialect="ardupilotmega")
    bad = 0
    z0 = None            # LOCAL_POSITION_NED z at the first sample (on the ground)
    up_m = 0.0           # current height above that
    max_up_m = 0.0
    path_m = 0.0
    last_xy = None
    nearest_cm = None    # nearest valid DISTANCE_SENSOR reading while airborne
    nearest_at = None
    ids, orients, ds_air = set(), set(), 0
    armed_seen, last_armed = False, None
    for m in iter(log.recv_msg, None):
        t = m.get_type()
        bad += t == "BAD_DATA"
        if t == "BAD_DATA" or m.get_srcComponent() != 1:
            continue
        if t == "LOCAL_POSITION_NED":
            z0 = m.z if z0 is None else z0
            up_m = z0 - m.z
            max_up_m = max(max_up_m, up_m)
            if up_m > AIRBORNE_M:
                if last_xy is not None:
                    path_m += math.dist(last_xy, (m.x, m.y))
                last_xy = (m.x, m.y)
        elif t == "DISTANCE_SENSOR":
            ids.add(m.id)
            orients.add(m.orientation)
            if up_m > AIRBORNE_M and m.min_distance <= m.current_distance <= m.max_distance:
                ds_air += 1
                if nearest_cm is None or m.current_distance < nearest_cm:
                    nearest_cm, nearest_at = m.current_distance, (m.id, m.orientation)
        elif t == "HEARTBEAT" and m.type != mavutil.mavlink.MAV_TYPE_GCS:
            last_armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            armed_seen |= last_armed
    decisions = 0
    with open(args.decision_log) as f:
        for line in f:
            if line.strip() and json.loads(line).get("event") == "decision":
                decisions += 1

    print(f"ardupilot flight: {decisions} decisions, path flown {path_m:.1f} m (airborne, "
          f"horizontal), highest {max_up_m:.2f} m, last height {up_m:.2f} m")
    near = "none" if nearest_cm is None else (
        f"{nearest_cm / 100:.2f} m (sensor id {nearest_at[0]}, orientation {nearest_at[1]})")
    print(f"ardupilot flight: {ds_air} DISTANCE_SENSOR readings in the air from ids "
          f"{sorted(ids)}; nearest {near}; collision distance {args.collision_m} m")
    problems = []
    if bad:
        problems.append(f"{bad} bad packets in the tlog")
    if ids != set(range(10, 18)) or orients != set(range(8)):
        problems.append(f"DISTANCE_SENSOR ids {sorted(ids)} / orientations {sorted(orients)}: "
                        "want ids 10-17, orientations 0-7 (ArduPilot's 8 proximity sectors)")
    if nearest_cm is None:
        problems.append("no DISTANCE_SENSOR reading while airborne")
    elif nearest_cm < args.collision_m * 100:
        problems.append(f"a post came to {nearest_cm / 100:.2f} m, nearer than the collision "
                        f"distance {args.collision_m} m")
    if decisions != args.decisions:
        problems.append(f"{decisions} decisions in {args.decision_log}, want {args.decisions}")
    if max_up_m < 2.0:
        problems.append(f"never climbed above 2 m (highest {max_up_m:.2f} m)")
    if path_m < args.min_path_m:
        problems.append(f"path flown {path_m:.1f} m < {args.min_path_m} m: it did not really move")
    if up_m > 0.3:
        problems.append(f"ended {up_m:.2f} m above the take-off point: not landed")
    if not armed_seen or last_armed is not False:
        problems.append(f"armed seen {armed_seen}, last HEARTBEAT armed {last_armed}: "
                        "want disarmed")
    if problems:
        for p in problems:
            print(f"ardupilot flight: FAIL: {p}", file=sys.stderr)
        sys.exit(1)
    print("ardupilot flight: PASS (landed and disarmed)")


if __name__ == "__main__":
    main()
