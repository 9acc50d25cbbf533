#!/usr/bin/env python3
"""An independent MAVLink peer for the mission microservice: pymavlink uploads a mission to
`qavoid sitl --profile px4` (MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ... ->
MISSION_ACK), downloads it back and compares item by item, arms, starts it with
MAV_CMD_MISSION_START and waits for a MISSION_ITEM_REACHED of every item (take-off, three
waypoints, land) and the disarm after landing. Every wait has a timeout; exit code 0 = pass.
"""
import argparse
import sys
import time

from gcs import M, connect, recv as recv_on, upload

# The SITL's default home (qavoid sitl prints it; HOME_POSITION says it too).
HOME_WAIT_S = 10


def fail(msg):
    print(f"pymavlink mission peer: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the SITL sends to")
    args = ap.parse_args()
    conn = connect(args.port)

    def recv(types, timeout, cond=lambda m: True):
        return recv_on(conn, types, timeout, cond)

    hb = recv("HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1)
    if hb is None:
        fail("no HEARTBEAT")
    # A home of 0, 0 is no home yet: the real PX4 answers before its GPS has set one (seen with
    # PEER_TARGET=px4-real: waypoints 5335 km away); ask again until it has one.
    home, end = None, time.time() + HOME_WAIT_S
    while home is None and time.time() < end:
        conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 242, 0, 0, 0, 0, 0, 0)
        home = recv("HOME_POSITION", 1.0, lambda m: m.latitude != 0 or m.longitude != 0)
    if home is None:
        fail(f"no HOME_POSITION with a position within {HOME_WAIT_S} s")
    lat0, lon0 = home.latitude, home.longitude
    # ~1.1e-5 deg latitude is 1.2 m; 4.5e-5 deg = 5 m north.
    dlat, dlon = 450, 665
    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    nan = float("nan")
    items = [
        (M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 3.0),
        (M.MAV_CMD_NAV_WAYPOINT, 0, 0.5, lat0 + dlat, lon0, 3.0),
        (M.MAV_CMD_NAV_WAYPOINT, 0, 0.5, lat0 + dlat, lon0 + dlon, 3.0),
        (M.MAV_CMD_NAV_WAYPOINT, 0, 0.5, lat0, lon0 + dlon, 3.0),
        (M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0.0),
    ]

    def send_item(seq):
        cmd, p1, p2, x, y, z = items[seq]
        conn.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, nan, x, y, z,
                                       M.MAV_MISSION_TYPE_MISSION)

    # Upload, answering each request; the count is resent if nothing comes back.
    result = upload(conn, len(items), send_item)
    if result != M.MAV_MISSION_ACCEPTED:
        fail(f"upload ended with {result}")
    print(f"uploaded {len(items)} items")

    # Download and compare.
    conn.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    c = recv("MISSION_COUNT", 5)
    if c is None or c.count != len(items):
        fail(f"download count {c.count if c else None}, uploaded {len(items)}")
    for seq in range(c.count):
        conn.mav.mission_request_int_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        it = recv("MISSION_ITEM_INT", 5, lambda m, s=seq: m.seq == s)
        if it is None:
            fail(f"no MISSION_ITEM_INT {seq}")
        cmd, p1, p2, x, y, z = items[seq]
        if (it.command, it.x, it.y, abs(it.z - z) < 1e-6, it.param2) != (cmd, x, y, True, p2):
            fail(f"item {seq} downloaded as {it}")
    conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
    print("downloaded identical")

    # Arm once pre-arm checks pass, start, follow progress.
    end = time.time() + 20
    while time.time() < end:
        conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        a = recv("COMMAND_ACK", 1.0, lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
        if a is not None and a.result == M.MAV_RESULT_ACCEPTED:
            break
        time.sleep(0.5)
    else:
        fail("arming refused")
    conn.mav.command_long_send(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    a = recv("COMMAND_ACK", 2, lambda m: m.command == M.MAV_CMD_MISSION_START)
    if a is None or a.result != M.MAV_RESULT_ACCEPTED:
        fail(f"MISSION_START answered {a}")
    seen = []
    end = time.time() + 120
    while time.time() < end and len(seen) < len(items):
        r = recv("MISSION_ITEM_REACHED", 1.0)
        if r is not None and (not seen or r.seq != seen[-1]):
            seen.append(r.seq)
            print(f"reached item {r.seq}")
    if seen != list(range(len(items))):
        fail(f"items reached {seen}")
    d = recv("HEARTBEAT", 30, lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)
    if d is None:
        fail("no disarm after landing")
    print("pymavlink mission peer: PASS")


if __name__ == "__main__":
    main()
