#!/usr/bin/env python3
"""A UDP relay between an autopilot and the companion that can cut the link on command, for the
fault runs on the real autopilots (tests/peers/faults_real.sh). The autopilot sends to --listen;
each datagram goes on to the companion's udpin port --forward; the companion's replies go back
to the autopilot's address (the last one heard on --listen).

The mode is read from --mode-file every 20 ms: `pass` (everything through), `cut` (nothing either
way: the link cut), `nolidar` (everything but the lidar's messages, DISTANCE_SENSOR 132 and
OBSTACLE_DISTANCE 330, towards the companion: the lidar stops as the companion sees it). On
SIGTERM it writes its counters as JSON to --stats and exits 0.
Usage: cut_relay.py --listen PORT --forward PORT --mode-file F --stats F.json
"""
import argparse
import json
import selectors
import signal
import socket
import sys
import time

LIDAR_IDS = {132, 330}


def msg_id(d):
    """The MAVLink message id of a datagram's first frame (v2 0xFD or v1 0xFE), or None."""
    if len(d) >= 10 and d[0] == 0xFD:
        return d[7] | d[8] << 8 | d[9] << 16
    if len(d) >= 6 and d[0] == 0xFE:
        return d[5]
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--listen", type=int, required=True)
    ap.add_argument("--forward", type=int, required=True)
    ap.add_argument("--mode-file", required=True)
    ap.add_argument("--stats", required=True)
    args = ap.parse_args()
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        a.bind(("127.0.0.1", args.listen))
    except OSError as e:
        sys.exit(f"cut_relay: cannot bind 127.0.0.1:{args.listen}: {e}")
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    sel = selectors.DefaultSelector()
    sel.register(a, selectors.EVENT_READ, "a")
    sel.register(b, selectors.EVENT_READ, "b")
    autopilot = None
    stats = {"to_companion": 0, "to_autopilot": 0, "dropped_cut": 0, "dropped_lidar": 0, "cuts": 0}
    mode, next_read = "pass", 0.0
    running = True

    def stop(*_):
        nonlocal running
        running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    while running:
        now = time.monotonic()
        if now >= next_read:
            try:
                with open(args.mode_file) as f:
                    new = f.read().strip() or "pass"
            except OSError:
                new = "pass"
            if new == "cut" and mode != "cut":
                stats["cuts"] += 1
            mode, next_read = new, now + 0.02
        for key, _ in sel.select(timeout=0.02):
            sock = key.fileobj
            try:
                data, src = sock.recvfrom(65535)
            except OSError:
                continue
            if key.data == "a":
                autopilot = src
                if mode == "cut":
                    stats["dropped_cut"] += 1
                elif mode == "nolidar" and msg_id(data) in LIDAR_IDS:
                    stats["dropped_lidar"] += 1
                else:
                    b.sendto(data, ("127.0.0.1", args.forward))
                    stats["to_companion"] += 1
            else:
                if mode == "cut" or autopilot is None:
                    stats["dropped_cut"] += 1
                else:
                    a.sendto(data, autopilot)
                    stats["to_autopilot"] += 1
    with open(args.stats, "w") as f:
        json.dump(stats, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
