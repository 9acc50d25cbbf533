#!/usr/bin/env python3
"""A silent observer of a real ArduCopter SITL on a link of its own (TCP SERIAL0), for the fault
runs (tests/peers/faults_real.sh): it records, with the wall time, every change of the vehicle's
mode or arming in its HEARTBEAT (compid 1), every STATUSTEXT, and the height and position once a
second (it asks for LOCAL_POSITION_NED at 5 Hz). It sends no HEARTBEAT, so ArduPilot does not
take it for a ground station. Writes JSON lines to --out until SIGTERM.
Usage: ap_monitor.py --connect tcp:127.0.0.1:PORT --out events.jsonl
"""
import argparse
import json
import os
import signal
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    running = True

    def stop(*_):
        nonlocal running
        running = False

    signal.signal(signal.SIGTERM, stop)
    conn = None
    t_end = time.time() + 30
    while conn is None and time.time() < t_end and running:
        try:
            conn = mavutil.mavlink_connection(args.connect, source_system=250, source_component=190)
        except OSError:
            time.sleep(0.5)
    if conn is None:
        sys.exit(f"ap_monitor: cannot connect to {args.connect}")
    out = open(args.out, "w", buffering=1)
    last, asked, next_pos = None, False, 0.0
    while running:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        t, kind = time.time(), m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1 and m.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
            if not asked:
                conn.mav.command_long_send(m.get_srcSystem(), 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                           32, 200000, 0, 0, 0, 0, 0)
                asked = True
            now = (m.custom_mode, bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), m.system_status)
            if now != last:
                out.write(json.dumps({"t": t, "mode": now[0], "armed": now[1], "status": now[2]}) + "\n")
                last = now
        elif kind == "STATUSTEXT":
            out.write(json.dumps({"t": t, "text": m.text}) + "\n")
        elif kind == "LOCAL_POSITION_NED" and t >= next_pos:
            out.write(json.dumps({"t": t, "pos": [round(m.x, 2), round(m.y, 2), round(m.z, 2)]}) + "\n")
            next_pos = t + 1.0
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
