#!/usr/bin/env python3
"""An independent MAVLink peer: pymavlink flies `qavoid sitl --profile px4`.

Checks framing and CRC (no receive errors over the whole flight), the PX4 heartbeat and mode
encoding, then arms, takes off (NAV_TAKEOFF with NaN altitude -> MIS_TAKEOFF_ALT), streams
setpoints, enters OFFBOARD, flies to a setpoint and sees LOCAL_POSITION_NED converge, lands.
Every wait has a timeout; exit code 0 = pass.
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


def fail(msg):
    print(f"pymavlink peer: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the SITL sends to")
    ap.add_argument("--speedup", type=float, default=1.0)
    args = ap.parse_args()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{args.port}", source_system=245,
                                      source_component=190, dialect="ardupilotmega")

    def recv(types, timeout, cond=lambda m: True):
        end = time.time() + timeout
        while time.time() < end:
            m = conn.recv_match(type=types, blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA" and cond(m):
                return m
        fail(f"timed out after {timeout} s waiting for {types}")

    def drain():
        # Read the backlog, so a reply is not queued behind old telemetry (this script is slower
        # at parsing than the SITL at sending, and it ignores telemetry while it streams).
        while conn.recv_match(blocking=False) is not None:
            pass

    def command(cmd, *params, timeout=1.0):
        # MAVSDK's rule is an ACK within 0.5 s (the Rust tests hold the SITL to it); a Python
        # reader on a loaded machine gets 1 s.
        drain()
        p = list(params) + [0.0] * (7 - len(params))
        conn.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = recv("COMMAND_ACK", timeout, lambda m: m.command == cmd)
        return ack.result

    hb = recv("HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
    if hb.autopilot != M.MAV_AUTOPILOT_PX4 or hb.type != M.MAV_TYPE_QUADROTOR:
        fail(f"heartbeat autopilot {hb.autopilot} type {hb.type}")
    if hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED == 0:
        fail("base_mode lacks CUSTOM_MODE_ENABLED")
    main_mode, sub_mode = (hb.custom_mode >> 16) & 0xFF, hb.custom_mode >> 24
    print(f"heartbeat: PX4 quadrotor, main {main_mode} sub {sub_mode}, mode {conn.flightmode}")
    if (main_mode, sub_mode) != (4, 3):
        fail(f"boot mode should be AUTO.LOITER (4, 3), got ({main_mode}, {sub_mode})")

    # Wait for the pre-arm checks (SYS_STATUS PREARM_CHECK healthy).
    recv("SYS_STATUS", 10, lambda m: m.onboard_control_sensors_health & 0x10000000)
    if command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
        fail("arming refused")
    recv("HEARTBEAT", 3, lambda m: m.get_srcComponent() == 1 and m.base_mode & 128)
    nan = float("nan")
    if command(M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan) != M.MAV_RESULT_ACCEPTED:
        fail("take-off refused")
    p = recv("LOCAL_POSITION_NED", 30, lambda m: abs(m.z + 2.5) < 0.15)
    print(f"took off to {-p.z:.2f} m (MIS_TAKEOFF_ALT)")

    target = (4.0, -2.0, -3.0)
    mask = 0x09F8  # position + yaw, as MAVSDK's set_position_ned

    def setpoint():
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                                    *target, nan, nan, nan, nan, nan, nan,
                                                    0.0, nan)

    # PX4 (offboardCheck.cpp): OFFBOARD needs one setpoint younger than COM_OF_LOSS_T, no more.
    if command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) != M.MAV_RESULT_DENIED:
        fail("OFFBOARD accepted without any setpoint")
    setpoint()
    if command(M.MAV_CMD_DO_SET_MODE, 129, 6, 0) != M.MAV_RESULT_ACCEPTED:
        fail("OFFBOARD refused right after a setpoint")
    recv("HEARTBEAT", 3, lambda m: m.get_srcComponent() == 1 and m.custom_mode == 6 << 16)
    print("in OFFBOARD")
    converged = None
    end = time.time() + 60
    last_sp = 0.0
    while time.time() < end and converged is None:
        if time.time() - last_sp >= 0.05:
            setpoint()
            last_sp = time.time()
        m = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
        if m is not None and math.dist((m.x, m.y, m.z), target) < 0.2:
            converged = m
    if converged is None:
        fail(f"LOCAL_POSITION_NED did not converge on {target}")
    print(f"converged on ({converged.x:.2f}, {converged.y:.2f}, {converged.z:.2f})")

    if command(M.MAV_CMD_NAV_LAND) != M.MAV_RESULT_ACCEPTED:
        fail("land refused")
    recv("HEARTBEAT", 120, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
    print("landed and disarmed")
    errors = conn.mav.total_receive_errors
    if errors:
        fail(f"{errors} receive errors (bad CRC or framing)")
    print(f"pymavlink peer: PASS ({conn.mav.total_packets_received} packets, 0 errors)")


if __name__ == "__main__":
    main()
