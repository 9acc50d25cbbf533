#!/usr/bin/env python3
"""After a fault run (tests/peers/faults_real.sh): listens where the autopilot sends its
companion link (udpin 127.0.0.1:--listen), and if the vehicle is still armed lands it (PX4:
MAV_CMD_NAV_LAND; ArduPilot: mode LAND) and waits for the disarm, so its logs close. Prints what
it found and did; exit code 0 = disarmed at the end.
Usage: land_now.py --listen PORT"""
import argparse
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", type=int, required=True)
    args = ap.parse_args()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{args.listen}", source_system=246,
                                      source_component=190)
    t_end, hb = time.time() + 20, None
    while time.time() < t_end:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        if m is not None and m.get_srcComponent() == 1 and m.autopilot in (
                M.MAV_AUTOPILOT_PX4, M.MAV_AUTOPILOT_ARDUPILOTMEGA):
            hb = m
            break
    if hb is None:
        sys.exit("land_now: no autopilot HEARTBEAT within 20 s")
    sysid = hb.get_srcSystem()
    if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
        print("land_now: the vehicle was already disarmed")
        return 0
    px4 = hb.autopilot == M.MAV_AUTOPILOT_PX4
    print(f"land_now: still armed (custom_mode {hb.custom_mode:#x}): landing it")
    t_end, next_cmd = time.time() + 120, 0.0
    while time.time() < t_end:
        now = time.time()
        if now >= next_cmd:
            conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if px4:
                conn.mav.command_long_send(sysid, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, float("nan"),
                                           float("nan"), float("nan"), float("nan"))
            else:
                conn.mav.command_long_send(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                           M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9, 0, 0, 0, 0, 0)
            next_cmd = now + 1.0
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None and m.get_srcComponent() == 1 and m.get_srcSystem() == sysid \
                and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            print("land_now: landed and disarmed")
            return 0
    sys.exit("land_now: still armed 120 s after the land command")


if __name__ == "__main__":
    sys.exit(main())
