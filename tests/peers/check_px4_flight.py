#!/usr/bin/env python3
"""Judges a flight on the real PX4 SITL from PX4's own flight log (.ulg, read with pyulog), not
from qavoid's report: vehicle_local_position (x, y, z: PX4's local frame) placed in the world
file at --spawn (where `qavoid lidar-sim` put PX4's local origin), vehicle_status (arming and
navigation state).

Passes when, while airborne: no obstacle surface of the world (cylinders, yawed boxes, walls,
their exact footprints) was nearer than --clearance-m to the vehicle's position; the vehicle
climbed above --min-height-m (SIH's dist_bottom), flew at least --min-path-m; with --goal N,E
(local) it came within --goal-radius-m of the goal; at the end it was disarmed (vehicle_status
arming_state) and landed (vehicle_land_detected). Prints what it measured. Exit code 0 = pass.
Usage: check_px4_flight.py LOG.ulg --world W.toml --spawn -6,6 [--goal 14,0] [--clearance-m 0.9]
"""
import argparse
import math
import sys
import tomllib

from pyulog import ULog

ARMING_STATE_ARMED = 2  # vehicle_status.arming_state (STANDBY 1, ARMED 2)
AIRBORNE_M = 0.5        # above the height at boot: flying, not standing


def surface_distance(o, n, e):
    """Horizontal distance from (n, e) to the obstacle's footprint (0 inside)."""
    kind = o["type"]
    if kind == "cylinder":
        return max(0.0, math.hypot(n - o["north_m"], e - o["east_m"]) - o["radius_m"])
    if kind == "box":
        yaw = math.radians(o.get("yaw_deg", 0.0))
        dn, de = n - o["north_m"], e - o["east_m"]
        # into the box frame: x along its length (yawed clockwise from north)
        x = math.cos(yaw) * dn + math.sin(yaw) * de
        y = -math.sin(yaw) * dn + math.cos(yaw) * de
        ox, oy = abs(x) - o["half_length_m"], abs(y) - o["half_width_m"]
        return math.hypot(max(ox, 0.0), max(oy, 0.0))
    if kind == "wall":
        (an, ae), (bn, be) = o["from"], o["to"]
        vn, ve = bn - an, be - ae
        L2 = vn * vn + ve * ve
        t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((n - an) * vn + (e - ae) * ve) / L2))
        return max(0.0, math.hypot(n - (an + t * vn), e - (ae + t * ve)) - o["thickness_m"] / 2)
    raise SystemExit(f"unknown obstacle type {kind!r} in the world file")


def pair(s, what):
    try:
        a, b = (float(v) for v in s.split(","))
        return a, b
    except ValueError:
        raise SystemExit(f"--{what} {s!r}: expected N,E")


def topic(ulog, name):
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0:
            return d.data
    raise SystemExit(f"the log has no {name} topic: is it PX4's flight log of an armed flight?")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ulg")
    ap.add_argument("--world", required=True)
    ap.add_argument("--spawn", required=True)
    ap.add_argument("--goal")
    ap.add_argument("--goal-radius-m", type=float, default=1.5)
    ap.add_argument("--clearance-m", type=float, default=0.9)
    ap.add_argument("--min-height-m", type=float, default=1.0)
    ap.add_argument("--min-path-m", type=float, default=5.0)
    args = ap.parse_args()
    sn, se = pair(args.spawn, "spawn")
    with open(args.world, "rb") as f:
        obstacles = tomllib.load(f).get("obstacles", [])

    ulog = ULog(args.ulg, ["vehicle_local_position", "vehicle_status", "vehicle_land_detected"])
    lp, st = topic(ulog, "vehicle_local_position"), topic(ulog, "vehicle_status")
    xs, ys, zs = lp["x"], lp["y"], lp["z"]
    # The height: SIH's distance to the ground (dist_bottom) where the log has it; the EKF's z
    # drifts by decimetres while the vehicle stands (0.85 -> 0.12 m seen over one flight).
    if "dist_bottom" in lp:
        heights = list(lp["dist_bottom"])
    else:
        heights = [zs[0] - z for z in zs]
    h0 = min(heights[:50])
    nearest, nearest_at, max_up, path, last = math.inf, None, 0.0, 0.0, None
    airborne = 0
    for x, y, h in zip(xs, ys, heights):
        up = h - h0
        max_up = max(max_up, up)
        if up < AIRBORNE_M:
            continue
        airborne += 1
        n, e = sn + x, se + y
        for o in obstacles:
            d = surface_distance(o, n, e)
            if d < nearest:
                nearest, nearest_at = d, (round(float(n), 2), round(float(e), 2), o["type"])
        if last is not None:
            path += math.dist(last, (x, y))
        last = (x, y)
    fails = []
    print(f"PX4 log: {len(xs)} vehicle_local_position samples, {airborne} airborne; "
          f"climbed {max_up:.2f} m, flew {path:.1f} m; nearest obstacle surface {nearest:.2f} m "
          f"at world {nearest_at}")
    if airborne == 0:
        fails.append("never airborne")
    if nearest < args.clearance_m:
        fails.append(f"an obstacle surface {nearest:.2f} m away (< {args.clearance_m} m) at {nearest_at}")
    if max_up < args.min_height_m:
        fails.append(f"climbed only {max_up:.2f} m")
    if path < args.min_path_m:
        fails.append(f"flew only {path:.1f} m")
    if args.goal:
        gn, ge = pair(args.goal, "goal")
        best = min(math.hypot(x - gn, y - ge) for x, y in zip(xs, ys))
        print(f"closest to the goal (local {gn}, {ge}): {best:.2f} m")
        if best > args.goal_radius_m:
            fails.append(f"never within {args.goal_radius_m} m of the goal ({best:.2f} m)")
    armed = list(st["arming_state"])
    if ARMING_STATE_ARMED not in armed:
        fails.append("vehicle_status never armed")
    if armed[-1] == ARMING_STATE_ARMED:
        fails.append("still armed at the end of the log")
    landed = [d for d in ulog.data_list if d.name == "vehicle_land_detected" and d.multi_id == 0]
    if landed:
        if not landed[0].data["landed"][-1]:
            fails.append("vehicle_land_detected: not landed at the end of the log")
    elif heights[-1] - h0 > AIRBORNE_M:
        fails.append(f"ended {heights[-1] - h0:.2f} m up, not landed")
    if fails:
        print("FAIL: " + "; ".join(fails))
        return 1
    print("PASS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
