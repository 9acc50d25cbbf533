#!/usr/bin/env python3
"""One row of the fault table (docs/RELIABILITY.md) from one run of tests/peers/faults_real.sh:
what the autopilot did, read from its own record (PX4: vehicle_status in its .ulg, the fault's
start found as the gap in offboard_control_mode or obstacle_distance; ArduCopter: the HEARTBEAT
modes and STATUSTEXT seen by ap_monitor.py, timed from the script's wall clock), what the
companion did (exit code, its messages), and whether its decision log (JSON lines) and tlog read
back (pymavlink: BAD_DATA counted). Prints a markdown row; exit 1 when a log does not read back
or the vehicle ended armed.
Usage: faults_report.py --autopilot px4|ardupilot --fault F --dir RUN --exit1 N --exit2 N
       --seconds S (--ulg LOG.ulg | --monitor autopilot.jsonl)
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

PX4_NAV = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO.MISSION", 4: "AUTO.LOITER",
           5: "AUTO.RTL", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
           15: "STABILIZED", 17: "AUTO.TAKEOFF", 18: "AUTO.LAND", 20: "AUTO.PRECLAND"}
AP_MODE = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
           9: "LAND", 16: "POSHOLD", 17: "BRAKE"}
HERE = os.path.dirname(os.path.abspath(__file__))


def gap(ts, near, min_s=0.3):
    """(start, end) in s of the gap of at least `min_s` between samples that starts nearest to
    `near` (within 3 s), or None."""
    best = None
    for a, b in zip(ts, ts[1:]):
        if b - a >= min_s and abs(a - near) <= 3.0 and (best is None or abs(a - near) < abs(best[0] - near)):
            best = (a, b)
    return best


def ulg_wall_start(ulg):
    """The wall time (epoch s) PX4 started this log: its file name, .../YYYY-MM-DD/HH_MM_SS.ulg,
    is the host's UTC clock at the arming that opened it (1 s resolution)."""
    import calendar
    day, name = os.path.basename(os.path.dirname(ulg)), os.path.basename(ulg)[:-4]
    return calendar.timegm(time.strptime(f"{day} {name}", "%Y-%m-%d %H_%M_%S"))


def px4_part(ulg, fault, t_fault, speed):
    from pyulog import ULog
    u = ULog(ulg, ["vehicle_status", "offboard_control_mode", "obstacle_distance"])
    data = {d.name: d.data for d in u.data_list if d.multi_id == 0}
    st = data["vehicle_status"]
    ts = [t / 1e6 for t in st["timestamp"]]
    # where the fault should be in PX4's time: the log opened at u.start_timestamp, at the wall
    # time its name gives; PX4's clock runs `speed` times the wall's
    near = u.start_timestamp / 1e6 + (t_fault - ulg_wall_start(ulg)) * speed
    topic = "obstacle_distance" if fault == "lidar" else "offboard_control_mode"
    # PX4 logs while armed: a fault it ended with a disarm leaves no sample after the gap, so the
    # log's end closes it.
    samples = [t / 1e6 for t in data[topic]["timestamp"]] + [ts[-1]] if topic in data else []
    g = gap(samples, near) if samples else None
    if g is None:
        return f"no gap in {topic} found in the .ulg", True, ""
    start = g[0]
    changes, last = [], None
    for t, nav, arm, fs in zip(ts, st["nav_state"], st["arming_state"], st["failsafe"]):
        cur = (PX4_NAV.get(int(nav), str(nav)), int(arm) == 2, bool(fs))
        if t >= start - 0.05 and cur != last and last is not None:
            what = cur[0] + (" failsafe" if cur[2] else "") + ("" if cur[1] else " disarmed")
            changes.append(f"+{t - start:.1f} s {what}")
        last = cur
    # the logger stops at the disarm, so its last record may still say armed: land_now.py
    # (listening to the autopilot afterwards) says whether it ended disarmed
    ended_armed = False
    gap_s = f"{topic} silent {g[1] - g[0]:.1f} s"
    did = "; ".join(changes[:6]) if changes else "no mode change (stayed " + (last[0] if last else "?") + ")"
    corrupt = " (file corruption flagged)" if getattr(u, "file_corruption", False) else ""
    return f"{gap_s}: {did}", ended_armed, f".ulg reads back{corrupt}"


def ap_part(monitor, t_fault):
    rows = [json.loads(line) for line in open(monitor) if line.strip()]
    before = [r for r in rows if "mode" in r and r["t"] < t_fault]
    changes = []
    for r in rows:
        if r["t"] < t_fault - 0.05:
            continue
        if "mode" in r:
            changes.append(f"+{r['t'] - t_fault:.1f} s {AP_MODE.get(r['mode'], r['mode'])}"
                           + ("" if r["armed"] else " disarmed"))
        elif "text" in r and not r["text"].startswith(("PreArm", "EKF3 IMU")):
            changes.append(f"+{r['t'] - t_fault:.1f} s \"{r['text']}\"")
    modes = [r for r in rows if "mode" in r]
    ended_armed = bool(modes) and modes[-1]["armed"]
    was = AP_MODE.get(before[-1]["mode"], "?") if before else "?"
    did = "; ".join(changes[:6]) if changes else f"no mode change (stayed {was})"
    return did, ended_armed, "monitor record"


def read_jsonl(path):
    lines = open(path, "rb").read().split(b"\n")
    ok = bad = 0
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            json.loads(line)
            ok += 1
        except ValueError:
            bad += 1 if i < len(lines) - 1 else 0  # a cut-off last line: killed mid-write
    return ok, bad


def read_tlog(path):
    log = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    n = bad = 0
    while True:
        m = log.recv_msg()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            bad += 1
        else:
            n += 1
    return n, bad


def companion_part(d, n):
    out = open(os.path.join(d, f"fly{n}.out")).read() + open(os.path.join(d, f"fly{n}.err")).read()
    keys = re.compile(r"lost|resum|yield|took control|stale|flight completed|ended|not in|refus|giving up|error", re.I)
    said = []
    for line in out.splitlines():
        line = re.sub(r"\x1b\[[0-9;]*m", "", line).strip()
        if keys.search(line) and line not in said:
            said.append(re.sub(r"^\S+Z\s+\w+\s+", "", line)[:110])
    return said[:3]


def main():
    ap = argparse.ArgumentParser()
    for a in ("--autopilot", "--fault", "--dir", "--exit1", "--exit2", "--seconds", "--ulg", "--monitor",
              "--speed"):
        ap.add_argument(a)
    args = ap.parse_args()
    d = args.dir
    t_fault = float(open(os.path.join(d, "fault.start")).read())
    t_end = float(open(os.path.join(d, "fault.end")).read())
    if args.autopilot == "px4":
        did, ended_armed, own = px4_part(args.ulg, args.fault, t_fault, float(args.speed or 1))
        near = subprocess.run([sys.executable, os.path.join(HERE, "check_px4_flight.py"), args.ulg,
                               "--world", os.path.join(HERE, "px4_world.toml"), "--spawn=-6,6",
                               "--min-path-m", "0"], capture_output=True, text=True).stdout
        m = re.search(r"nearest obstacle surface ([0-9.]+|inf) m", near)
        own += f"; nearest obstacle {m.group(1)} m" if m else ""
    else:
        did, ended_armed, own = ap_part(args.monitor, t_fault)
    problems = []
    logs = []
    for n in (1, 2):
        j, t = os.path.join(d, f"fly{n}.jsonl"), os.path.join(d, f"fly{n}.tlog")
        if not os.path.exists(j):
            continue
        ok, bad = read_jsonl(j)
        pk, badpk = read_tlog(t) if os.path.exists(t) else (0, -1)
        logs.append(f"run {n}: log {ok} lines, tlog {pk} packets, {max(badpk, 0)} bad")
        if bad or badpk != 0 or pk == 0:
            problems.append(f"run {n}: {bad} bad log lines, tlog {pk} packets / {badpk} bad")
    comp = f"exit {args.exit1}" + (f", restarted: exit {args.exit2}" if args.exit2 != "none" else "")
    said = companion_part(d, 1) + (companion_part(d, 2) if args.exit2 != "none" else [])
    landed = open(os.path.join(d, "land.out")).read().strip().splitlines()[-1:] or ["?"]
    if "disarmed" not in landed[0]:
        problems.append(f"not disarmed after the flight: {landed[0]}")
    relay = json.load(open(os.path.join(d, "relay.json"))) if os.path.exists(os.path.join(d, "relay.json")) else {}
    row = (f"| {args.autopilot} | {args.fault} ({t_end - t_fault:.1f} s) | {did} ({own}) | {comp}: "
           f"{' / '.join(said) or 'nothing said'}; after: {landed[0].replace('land_now: ', '')} | "
           f"{'; '.join(logs)}; relay dropped {relay.get('dropped_cut', 0)} cut, "
           f"{relay.get('dropped_lidar', 0)} lidar | {args.seconds} s |")
    print(row.replace("\n", " "))
    if ended_armed:
        problems.append("the vehicle was still armed at the end of the autopilot's record")
    if problems:
        print("FAIL: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
