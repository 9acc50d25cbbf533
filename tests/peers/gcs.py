"""What the pymavlink ground-station peers share: the connection to `qavoid sitl`, a bounded
receive, and the mission upload (MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ... ->
MISSION_ACK, the count sent again when nothing answers)."""
import os
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


def connect(port):
    """A GCS link (system 245, component 190) listening where the SITL sends."""
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                      source_component=190, dialect="ardupilotmega")


def recv(conn, types, timeout, cond=lambda m: True):
    """The first message of `types` meeting `cond` within `timeout` s, else None."""
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=types, blocking=True, timeout=0.2)
        if m is not None and m.get_type() != "BAD_DATA" and cond(m):
            return m
    return None


def upload(conn, count, send_item, timeout_s=20):
    """Uploads `count` items to system 1, calling `send_item(seq)` for each request; returns
    the vehicle's MISSION_ACK result (None when it never came)."""
    conn.mav.mission_count_send(1, 1, count, M.MAV_MISSION_TYPE_MISSION)
    end = time.time() + timeout_s
    while time.time() < end:
        m = recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.0)
        if m is None:
            conn.mav.mission_count_send(1, 1, count, M.MAV_MISSION_TYPE_MISSION)
        elif m.get_type() == "MISSION_ACK":
            return m.type
        else:
            send_item(m.seq)
    return None
