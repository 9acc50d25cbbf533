#!/usr/bin/env python3
"""Flies a waypoint TOML (local NED) with ArduPilot's own BendyRuler: a pymavlink client takes
off in GUIDED and sends each waypoint once as a SET_POSITION_TARGET_LOCAL_NED position target;
with OA_TYPE 1 and GUID_OPTIONS 64 ArduCopter routes it around the posts itself
(ArduCopter/mode_guided.cpp, set_destination -> AC_WPNav_OA). A waypoint is reached within its
acceptance radius (horizontal, LOCAL_POSITION_NED), as qavoid's; a leg not reached within
--leg-timeout-s simulated seconds ends the route, as qavoid's give-up does. Then LAND.
Writes a tlog of every packet both ways (pymavlink's format, as qavoid's --tlog) for
legs_analysis.py.

Usage: bendyruler_fly.py tcp:127.0.0.1:PORT LEGS.toml FLIGHT.tlog [--altitude-m 3]
       [--leg-timeout-s 120] [--speedup 10]        Exit code 0 = every leg reached and landed.
"""
import argparse
import math
import os
import struct
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from legs_analysis import load_legs  # noqa: E402

GUIDED, LAND = 4, 9
POSITION_ONLY = 0x0DF8  # SET_POSITION_TARGET type_mask: position, no velocity/accel/yaw


class Client:
    def __init__(self, address, tlog):
        self.m = mavutil.mavlink_connection(address, source_system=255, source_component=190,
                                            dialect="ardupilotmega")
        self.m.setup_logfile(tlog, "wb")  # every packet received
        self.tlog = self.m.logfile
        self.pos = None       # (t_s, n, e, z) of the latest LOCAL_POSITION_NED
        self.mode = None
        self.armed = False
        self.last_hb = 0.0

    def send(self, msg):
        """Send and log it (the tlog holds both ways, like qavoid's)."""
        self.m.mav.send(msg)
        usec = int(time.time() * 1e6) & ~3
        self.tlog.write(struct.pack(">Q", usec) + msg.get_msgbuf())

    def command(self, cmd, *p):
        p = list(p) + [0] * (7 - len(p))
        self.send(self.m.mav.command_long_encode(1, 1, cmd, 0, *p))

    def pump(self, wall_s):
        """Read for wall_s seconds; keep the state; send our HEARTBEAT once a second."""
        end = time.time() + wall_s
        while time.time() < end:
            if time.time() - self.last_hb >= 1.0:
                self.last_hb = time.time()
                self.send(self.m.mav.heartbeat_encode(mavutil.mavlink.MAV_TYPE_GCS,
                                                      mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                                      0, 0, 0))
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                continue
            t = msg.get_type()
            if t == "LOCAL_POSITION_NED":
                self.pos = (msg.time_boot_ms / 1000.0, msg.x, msg.y, msg.z)
            elif t == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
                self.mode = msg.custom_mode
                self.armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif t == "STATUSTEXT":
                print(f"bendyruler: ArduCopter says: {msg.text}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("address")
    ap.add_argument("legs")
    ap.add_argument("tlog")
    ap.add_argument("--altitude-m", type=float, default=3.0)
    ap.add_argument("--leg-timeout-s", type=float, default=120.0)
    ap.add_argument("--speedup", type=float, default=10.0)
    a = ap.parse_args()
    legs = load_legs(a.legs)
    c = Client(a.address, a.tlog)
    if c.m.wait_heartbeat(timeout=30) is None:
        sys.exit(f"bendyruler: no HEARTBEAT from {a.address} within 30 s")
    # LOCAL_POSITION_NED and DISTANCE_SENSOR as qavoid asks them; GLOBAL_POSITION_INT for
    # legs_analysis.py's cross-check of the EKF origin.
    for msg_id, hz in ((32, 50), (132, 10), (33, 10)):
        c.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    # Take-off: mode, arm and NAV_TAKEOFF once a second until it climbs (the EKF needs ~40 s
    # simulated after boot; ArduCopter disarms ~10 s after arming on the ground).
    deadline = time.time() + 120
    while c.pos is None or -c.pos[3] < a.altitude_m - 0.2:
        if time.time() > deadline:
            sys.exit(f"bendyruler: take-off to {a.altitude_m} m not done in 120 s (mode "
                     f"{c.mode}, armed {c.armed}, position {c.pos})")
        if c.mode != GUIDED:
            c.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        elif not c.armed:
            c.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        elif c.pos is None or -c.pos[3] < 0.3:
            c.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, a.altitude_m)
        # Short: ArduCopter disarms ~10 s simulated after arming on the ground, which is 1 s
        # of wall time at speed-up 10; the take-off must follow the arming quickly.
        c.pump(1.0 / a.speedup + 0.05)
    print(f"bendyruler: took off to {-c.pos[3]:.2f} m")

    reached = 0
    for k, (n, e, r) in enumerate(legs):
        c.send(c.m.mav.set_position_target_local_ned_encode(
            int(c.pos[0] * 1000), 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
            n, e, -a.altitude_m, 0, 0, 0, 0, 0, 0, 0, 0))
        t0 = c.pos[0]
        wall_end = time.time() + 3 * a.leg_timeout_s / a.speedup + 10
        while math.hypot(c.pos[1] - n, c.pos[2] - e) > r:
            if c.pos[0] - t0 > a.leg_timeout_s or time.time() > wall_end:
                break
            if c.mode != GUIDED or not c.armed:
                sys.exit(f"bendyruler: leg {k}: the vehicle left GUIDED or disarmed "
                         f"(mode {c.mode}, armed {c.armed})")
            c.pump(0.05)
        d = math.hypot(c.pos[1] - n, c.pos[2] - e)
        if d > r:
            print(f"bendyruler: leg {k} to ({n}, {e}) not reached in {a.leg_timeout_s} s "
                  f"simulated ({d:.1f} m away): the route ends here")
            break
        reached += 1
        print(f"bendyruler: leg {k} to ({n}, {e}) reached in {c.pos[0] - t0:.1f} s simulated")

    c.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, LAND)
    deadline = time.time() + 60
    while c.armed and time.time() < deadline:
        if c.mode != LAND:
            c.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, LAND)
        c.pump(0.5)
    c.tlog.flush()
    print(f"bendyruler: {reached}/{len(legs)} legs reached; landed: {not c.armed}")
    sys.exit(0 if reached == len(legs) and not c.armed else 1)


if __name__ == "__main__":
    main()
