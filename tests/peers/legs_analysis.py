#!/usr/bin/env python3
"""Judges a flight over legs among ArduCopter SITL's posts from the vehicle's own data, the same
code for every pilot (scripts/bendyruler-compare: qavoid and ArduPilot's BendyRuler).

What lives here: the post field's geometry, the leg segmentation of a track, the per-leg and
per-run measures, and the Markdown table of several runs.

The posts: ArduPilot's SITL casts its simulated lidar rays against a grid of posts of 1 m
radius, at `post_origin.offset(10 x + 3, 10 y + 2)` metres north/east for x, y in -10..9
(libraries/SITL/SIM_SerialProximitySensor.cpp, measure_distance_at_angle_bf), with
`post_origin` 51.8752066 N, 14.6487830 E (libraries/SITL/SITL.cpp). The track
(LOCAL_POSITION_NED, metres from the EKF origin) is placed on the grid by the EKF origin
ArduCopter announces (GPS_GLOBAL_ORIGIN, sent unasked once it is set), so home vs post grid needs
no assumption; where GLOBAL_POSITION_INT is in the log too, the median offset between the two
is reported as a cross-check. `lidar_check` compares the geometry with ArduPilot's own
proximity readings (DISTANCE_SENSOR), which see the same posts.

The legs (a waypoint TOML, src/goal/route.rs): leg 0 starts at the first LOCAL_POSITION_NED
sample at or above ALTITUDE - 0.5 m (take-off done); leg k ends at the first sample within the
acceptance radius (horizontal) of waypoint k, and leg k+1 starts there. A leg never reached
ends the flight's legs: it and every later leg count as not reached (both pilots give up a
route at its first unreachable waypoint). Its path runs to the end of the airborne track.
Times are ArduCopter's time_boot_ms: simulated seconds.

Usage:
  legs_analysis.py flight FLIGHT.tlog --legs LEGS.toml --pilot NAME --run N --out RUN.json
                   [--origin-on-grid N E]   (no GPS_GLOBAL_ORIGIN: the built-in SITL, 0 0)
  legs_analysis.py table RUN.json...      (prints the Markdown table)
"""
import argparse
import bisect
import json
import math
import os
import statistics
import sys
import tomllib

POST_ORIGIN_DEG = (51.8752066, 14.6487830)
POST_RADIUS_M = 1.0
POST_SPACING_M = 10.0
POST_OFFSET_NE_M = (3.0, 2.0)
POST_INDEX_RANGE = range(-10, 10)
# ArduPilot's flat-earth metres per 1e-7 degree of latitude (AP_Math/location.h).
LOCATION_SCALING_FACTOR = 0.011131884502145034
TAKEOFF_MARGIN_M = 0.5
AIRBORNE_M = 1.0


def ne_of_latlon(lat_deg, lon_deg):
    """Metres north/east of the post origin, as ArduPilot's Location::get_distance_NE."""
    lat0, lon0 = POST_ORIGIN_DEG
    scale = math.cos(math.radians((lat_deg + lat0) / 2.0))
    return ((lat_deg - lat0) * 1e7 * LOCATION_SCALING_FACTOR,
            (lon_deg - lon0) * 1e7 * LOCATION_SCALING_FACTOR * scale)


def nearest_post_surface_m(n_m, e_m):
    """Distance from (n, e) north/east of the post origin to the nearest post's surface, metres
    (negative: inside a post). Only the four posts around the point can be nearest (outside
    the field: those of its nearest edge, hence the clamping)."""
    def around(v_m, offset_m):
        i = math.floor((v_m - offset_m) / POST_SPACING_M)
        lo, hi = POST_INDEX_RANGE[0], POST_INDEX_RANGE[-1]
        return {min(max(i, lo), hi), min(max(i + 1, lo), hi)}
    best = math.inf
    for x in around(n_m, POST_OFFSET_NE_M[0]):
        for y in around(e_m, POST_OFFSET_NE_M[1]):
            pn = x * POST_SPACING_M + POST_OFFSET_NE_M[0]
            pe = y * POST_SPACING_M + POST_OFFSET_NE_M[1]
            best = min(best, math.hypot(n_m - pn, e_m - pe) - POST_RADIUS_M)
    return best


def load_legs(path):
    """The waypoints (north, east, acceptance radius) of a waypoint TOML, with clear errors."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        sys.exit(f"legs_analysis: cannot read the legs {path}: {e}")
    default_r = doc.get("acceptance_radius_m", 1.0)
    legs = []
    for i, w in enumerate(doc.get("waypoint", [])):
        if "north_m" not in w or "east_m" not in w:
            sys.exit(f"legs_analysis: {path} waypoint[{i}]: needs north_m and east_m (local)")
        legs.append((float(w["north_m"]), float(w["east_m"]),
                     float(w.get("acceptance_radius_m", default_r))))
    if not legs:
        sys.exit(f"legs_analysis: {path}: no [[waypoint]]")
    return legs


def read_tlog(path):
    """The vehicle's (system 1, component 1) samples: local track (t_s, n, e, up), global
    positions (t_s, n, e on the post grid), valid proximity readings (t_s, sector, m) and the
    EKF origin on the post grid (n, e) or None."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    local, glob, prox = [], [], []
    z0, origin = None, None
    for m in iter(log.recv_msg, None):
        t = m.get_type()
        if t == "BAD_DATA" or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
            continue
        if t == "LOCAL_POSITION_NED":
            z0 = m.z if z0 is None else z0
            local.append((m.time_boot_ms / 1000.0, m.x, m.y, z0 - m.z))
        elif t == "GLOBAL_POSITION_INT" and (m.lat or m.lon):
            n, e = ne_of_latlon(m.lat * 1e-7, m.lon * 1e-7)
            glob.append((m.time_boot_ms / 1000.0, n, e))
        elif t == "GPS_GLOBAL_ORIGIN":
            origin = ne_of_latlon(m.latitude * 1e-7, m.longitude * 1e-7)
        elif t == "DISTANCE_SENSOR" and m.min_distance <= m.current_distance <= m.max_distance:
            prox.append((m.time_boot_ms / 1000.0, m.orientation, m.current_distance / 100.0))
    local.sort()
    glob.sort()
    prox.sort()
    return local, glob, prox, origin


def grid_offset(local, glob):
    """(north, east) to add to a LOCAL_POSITION_NED position to put it on the post grid, from
    GLOBAL_POSITION_INT: the median over pairs at most 15 ms apart (time_boot_ms), or None."""
    times = [s[0] for s in local]
    dn, de = [], []
    for t, n, e in glob:
        i = bisect.bisect_left(times, t)
        near = [j for j in (i - 1, i) if 0 <= j < len(local)]
        j = min(near, key=lambda j: abs(times[j] - t), default=None)
        if j is not None and abs(times[j] - t) <= 0.015:
            dn.append(n - local[j][1])
            de.append(e - local[j][2])
    if not dn:
        return None
    return statistics.median(dn), statistics.median(de)


def segment_legs(local, legs, altitude_m):
    """Per leg: (start index, end index or None) into `local`; see the module doc."""
    start = next((i for i, s in enumerate(local) if s[3] >= altitude_m - TAKEOFF_MARGIN_M), None)
    out = []
    for n, e, r in legs:
        if start is None:
            out.append((None, None))
            continue
        end = next((i for i in range(start, len(local))
                    if math.hypot(local[i][1] - n, local[i][2] - e) <= r), None)
        out.append((start, end))
        start = end
    return out


def airborne_end(local, start):
    """The last index at or after `start` before the vehicle came down below AIRBORNE_M."""
    i = start
    while i + 1 < len(local) and local[i + 1][3] >= AIRBORNE_M:
        i += 1
    return i


def measure(local, legs, altitude_m, offset_ne, prox=()):
    """Per-leg measures: reached, time_s, path_m, straight_m, nearest post surface (m) and
    ArduPilot's nearest proximity reading in the leg (m, None without readings)."""
    rows = []
    for k, (s, e) in enumerate(segment_legs(local, legs, altitude_m)):
        n, ea, _ = legs[k]
        if s is None:
            rows.append({"leg": k, "reached": False, "flown": False})
            continue
        last = e if e is not None else airborne_end(local, s)
        path = sum(math.hypot(local[i + 1][1] - local[i][1], local[i + 1][2] - local[i][2])
                   for i in range(s, last))
        near = min(nearest_post_surface_m(local[i][1] + offset_ne[0], local[i][2] + offset_ne[1])
                   for i in range(s, last + 1))
        t0, t1 = local[s][0], local[last][0]
        lidar = [d for (t, _, d) in prox if t0 <= t <= t1]
        rows.append({
            "leg": k, "reached": e is not None, "flown": True,
            "nearest_lidar_m": min(lidar) if lidar else None,
            "time_s": local[e][0] - local[s][0] if e is not None else None,
            "path_m": path, "straight_m": math.hypot(n - local[s][1], ea - local[s][2]),
            "nearest_surface_m": near,
        })
    return rows


def lidar_check(local, prox, offset_ne):
    """ArduPilot's nearest proximity reading vs the geometry's nearest surface, airborne, where
    the geometry says a post is within 0.3-8 m: (samples, median |diff|, max |diff|) or None.
    The reading is the minimum of the 8 sectors' latest values within 0.25 s."""
    latest, diffs, j = {}, [], 0
    for t, n, e, up in local:
        while j < len(prox) and prox[j][0] <= t:
            latest[prox[j][1]] = prox[j]
            j += 1
        fresh = [d for (tp, _, d) in latest.values() if t - tp <= 0.25]
        if up < AIRBORNE_M or len(fresh) < 8:
            continue
        g = nearest_post_surface_m(n + offset_ne[0], e + offset_ne[1])
        if 0.3 <= g <= 8.0:
            diffs.append(abs(min(fresh) - g))
    if not diffs:
        return None
    return len(diffs), statistics.median(diffs), max(diffs)


def run_summary(rows, collision_m):
    reached = [r for r in rows if r["reached"]]
    flown = [r for r in rows if r["flown"]]
    ratios = [r["path_m"] / r["straight_m"] for r in reached if r["straight_m"] > 0]
    return {
        "legs": len(rows),
        "reached": len(reached),
        "total_time_s": sum(r["time_s"] for r in reached) if reached else None,
        "mean_leg_time_s": statistics.mean(r["time_s"] for r in reached) if reached else None,
        "mean_path_ratio": statistics.mean(ratios) if ratios else None,
        "nearest_surface_m": min((r["nearest_surface_m"] for r in flown), default=None),
        "nearest_lidar_m": min((r["nearest_lidar_m"] for r in flown
                                if r.get("nearest_lidar_m") is not None), default=None),
        "legs_within_collision": sum(r["nearest_surface_m"] < collision_m for r in flown),
        "legs_inside_post": sum(r["nearest_surface_m"] < 0.0 for r in flown),
    }


def cmd_flight(a):
    legs = load_legs(a.legs)
    local, glob, prox, offset = read_tlog(a.tlog)
    if not local:
        sys.exit(f"legs_analysis: {a.tlog}: no LOCAL_POSITION_NED from the vehicle")
    cross = grid_offset(local, glob)
    if a.origin_on_grid is not None:
        # The built-in SITL's world frame is the post grid's (tests/peers/posts_world.toml).
        offset = tuple(a.origin_on_grid)
    if offset is None:
        sys.exit(f"legs_analysis: {a.tlog}: no GPS_GLOBAL_ORIGIN from the vehicle: cannot place "
                 "the track on the post grid (was the log started before the EKF had its origin?)")
    rows = measure(local, legs, a.altitude_m, offset, prox)
    out = {"pilot": a.pilot, "run": a.run, "tlog": os.path.basename(a.tlog),
           "origin_on_grid_ne_m": offset, "origin_from_global_position_ne_m": cross,
           "per_leg": rows,
           "lidar_check": lidar_check(local, prox, offset),
           **run_summary(rows, a.collision_m)}
    for r in rows:
        if not r["flown"]:
            print(f"{a.pilot} run {a.run} leg {r['leg']}: not flown")
            continue
        t = f"{r['time_s']:.1f} s" if r["reached"] else "not reached"
        print(f"{a.pilot} run {a.run} leg {r['leg']}: {t}, path {r['path_m']:.1f} m / straight "
              f"{r['straight_m']:.1f} m, nearest post surface {r['nearest_surface_m']:.2f} m, "
              f"nearest lidar reading {r['nearest_lidar_m']} m")
    lc = out["lidar_check"]
    print(f"{a.pilot} run {a.run}: EKF origin on the post grid at N {offset[0]:.2f} m, "
          f"E {offset[1]:.2f} m (GLOBAL_POSITION_INT: " +
          ("none" if cross is None else f"N {cross[0]:.2f} m, E {cross[1]:.2f} m") +
          "); lidar vs geometry: " + (
              "no samples" if lc is None else
              f"{lc[0]} samples, median |diff| {lc[1]:.2f} m, max {lc[2]:.2f} m"))
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)


def fmt(values, spec, unit=""):
    vals = [v for v in values if v is not None]
    if not vals:
        return "-"
    if len(vals) == 1:
        return f"{vals[0]:{spec}}{unit}"
    return f"{statistics.mean(vals):{spec}} ± {statistics.stdev(vals):{spec}}{unit}"


def cmd_table(a):
    runs = []
    for p in a.runs:
        with open(p) as f:
            runs.append(json.load(f))
    print("| pilot | run | legs reached | total time (sim s) | time per leg (sim s) | "
          "mean path / straight | "
          "nearest post surface (m) | nearest lidar reading (m) | legs < 1.2 m | "
          "legs inside a post |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    pilots = []
    for r in runs:
        if r["pilot"] not in pilots:
            pilots.append(r["pilot"])
        t = "-" if r["total_time_s"] is None else f"{r['total_time_s']:.1f}"
        t += "" if r["reached"] == r["legs"] else f" ({r['reached']} legs)"
        pr = "-" if r["mean_path_ratio"] is None else f"{r['mean_path_ratio']:.2f}"
        ns = "-" if r["nearest_surface_m"] is None else f"{r['nearest_surface_m']:.2f}"
        nl = "-" if r.get("nearest_lidar_m") is None else f"{r['nearest_lidar_m']:.2f}"
        lt = "-" if r.get("mean_leg_time_s") is None else f"{r['mean_leg_time_s']:.1f}"
        print(f"| {r['pilot']} | {r['run']} | {r['reached']}/{r['legs']} | {t} | {lt} | {pr} | {ns} | "
              f"{nl} | {r['legs_within_collision']} | {r['legs_inside_post']} |")
    for p in pilots:
        rs = [r for r in runs if r["pilot"] == p]
        full = [r["total_time_s"] for r in rs if r["reached"] == r["legs"]]
        near = [r["nearest_surface_m"] for r in rs if r["nearest_surface_m"] is not None]
        low = f" (min {min(near):.2f})" if near else ""
        print(f"| **{p}** | mean ± std ({len(rs)}) | {fmt([r['reached'] for r in rs], '.1f')} | "
              f"{fmt(full, '.1f')} (full runs: {len(full)}) | "
              f"{fmt([r.get('mean_leg_time_s') for r in rs], '.1f')} | "
              f"{fmt([r['mean_path_ratio'] for r in rs], '.2f')} | {fmt(near, '.2f')}{low} | "
              f"{fmt([r.get('nearest_lidar_m') for r in rs], '.2f')} | "
              f"{fmt([r['legs_within_collision'] for r in rs], '.1f')} | "
              f"{fmt([r['legs_inside_post'] for r in rs], '.1f')} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("flight", help="measure one flight from its tlog")
    f.add_argument("tlog")
    f.add_argument("--legs", required=True)
    f.add_argument("--pilot", required=True)
    f.add_argument("--run", type=int, required=True)
    f.add_argument("--out", required=True)
    f.add_argument("--altitude-m", type=float, default=3.0)
    f.add_argument("--collision-m", type=float, default=1.2)
    f.add_argument("--origin-on-grid", type=float, nargs=2, metavar=("N", "E"),
                   help="the local origin on the post grid, metres (a vehicle without "
                        "GPS_GLOBAL_ORIGIN: the built-in SITL in tests/peers/posts_world.toml, 0 0)")
    t = sub.add_parser("table", help="the Markdown table of several runs")
    t.add_argument("runs", nargs="+")
    a = ap.parse_args()
    cmd_flight(a) if a.cmd == "flight" else cmd_table(a)


if __name__ == "__main__":
    main()
