#!/usr/bin/env python3
"""An independent ground station for `qavoid fly --mission` (tests/peers/goal_mission.sh):
pymavlink reads the vehicle's HOME_POSITION and uploads a mission with the MAVLink mission
protocol (MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ... -> MISSION_ACK): take-off,
a waypoint 2 m north of home, one 12 m north (a post stands between them), then LAND (PX4) or
RTL (ArduPilot, whose seq 0 is home, as MAVProxy and QGroundControl upload it). Every wait has a
timeout; exit code 0 = uploaded and accepted.
"""
import argparse
import math
import sys

from gcs import M, connect, recv as recv_on, upload

EARTH_M = 6378137.0


def fail(msg):
    print(f"goal mission upload: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the SITL sends to")
    ap.add_argument("--profile", choices=["px4", "ardupilot"], required=True)
    args = ap.parse_args()
    conn = connect(args.port)

    def recv(types, timeout, cond=lambda m: True):
        return recv_on(conn, types, timeout, cond)

    if recv("HEARTBEAT", 10, lambda m: m.get_srcSystem() == 1) is None:
        fail("no HEARTBEAT")
    home = None
    for _ in range(10):
        conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
        home = recv("HOME_POSITION", 1.0)
        if home is not None:
            break
    if home is None:
        fail("no HOME_POSITION")
    lat0, lon0 = home.latitude * 1e-7, home.longitude * 1e-7

    def at(north_m, east_m):
        lat = lat0 + math.degrees(north_m / EARTH_M)
        lon = lon0 + math.degrees(east_m / (EARTH_M * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    nan = float("nan")
    # (command, param1 hold s, param2 acceptance m, (north, east) or None, z)
    items = [
        (M.MAV_CMD_NAV_TAKEOFF, 0, 0, None, 2.0),
        (M.MAV_CMD_NAV_WAYPOINT, 0, 1.0, (2.0, 0.0), 2.0),
        (M.MAV_CMD_NAV_WAYPOINT, 0, 1.0, (12.0, 0.0), 2.0),
    ]
    if args.profile == "px4":
        items.append((M.MAV_CMD_NAV_LAND, 0, 0, None, 0.0))
    else:
        items.insert(0, (M.MAV_CMD_NAV_WAYPOINT, 0, 0, (0.0, 0.0), 0.0))  # seq 0: home
        items.append((M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, None, 0.0))

    def send_item(seq):
        cmd, p1, p2, ne, z = items[seq]
        x, y = at(*ne) if ne is not None else (0, 0)
        conn.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, nan, x, y, z,
                                       M.MAV_MISSION_TYPE_MISSION)

    result = upload(conn, len(items), send_item)
    if result != M.MAV_MISSION_ACCEPTED:
        fail(f"upload ended with {result}")
    print(f"goal mission upload: PASS ({len(items)} items, {args.profile})")


if __name__ == "__main__":
    main()
