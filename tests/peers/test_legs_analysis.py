#!/usr/bin/env python3
"""Tests of legs_analysis.py (scripts/bendyruler-compare's judge) on a synthetic flight: the
post geometry against hand-computed distances, the leg segmentation and measures of a track
flown north and back, and a real tlog written with pymavlink and read back (EKF origin placed on
the post grid). Runs in about a second; tests/peers/run.sh runs it.
Usage: test_legs_analysis.py   (pymavlink needed, as every peer here)
"""
import math
import os
import sys
import tempfile
import time
import unittest

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import legs_analysis as la  # noqa: E402

LEGS = [(40.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 40.0, 1.0)]


def track_north_and_back(dt_s=0.1, speed_mps=2.5):
    """Climb to 3 m at home, fly north 40 m, back home, then east 10 m and land there (the
    east leg is never reached)."""
    out, t = [], 0.0
    for up in [0.0, 1.0, 2.0, 2.6, 3.0]:
        out.append((t, 0.0, 0.0, up))
        t += dt_s
    path = [(i * speed_mps * dt_s, 0.0) for i in range(1, 161)]            # to 40 N
    path += [(40.0 - i * speed_mps * dt_s, 0.0) for i in range(1, 161)]    # back to 0
    path += [(0.0, i * speed_mps * dt_s) for i in range(1, 41)]             # 10 m east
    for n, e in path:
        out.append((t, n, e, 3.0))
        t += dt_s
    out += [(t, 0.0, 10.0, 0.5), (t + dt_s, 0.0, 10.0, 0.0)]
    return out


class Geometry(unittest.TestCase):
    def test_surface_distance_by_hand(self):
        # Posts at 10 x + 3 N, 10 y + 2 E of the post origin, radius 1 m.
        self.assertAlmostEqual(la.nearest_post_surface_m(0.0, 0.0), math.hypot(3, 2) - 1)
        self.assertAlmostEqual(la.nearest_post_surface_m(3.0, 2.0), -1.0)
        self.assertAlmostEqual(la.nearest_post_surface_m(13.0, 2.5), -0.5)
        self.assertAlmostEqual(la.nearest_post_surface_m(-27.0, -26.0), 1.0)
        # The field ends at x, y = 9 (93 N): beyond it only the last row counts.
        self.assertAlmostEqual(la.nearest_post_surface_m(103.0, 2.0), 9.0)

    def test_latlon_to_grid(self):
        n, e = la.ne_of_latlon(*la.POST_ORIGIN_DEG)
        self.assertEqual((n, e), (0.0, 0.0))
        # run-arducopter's home is 1e-6 deg east of the post origin: 0.069 m at 51.9 N.
        n, e = la.ne_of_latlon(51.8752066, 14.6487840)
        self.assertAlmostEqual(n, 0.0)
        self.assertAlmostEqual(e, 0.0688, places=3)


class LegsFile(unittest.TestCase):
    # Where run-arducopter's home sits on the post grid (see test_latlon_to_grid).
    HOME_ON_GRID_NE_M = (0.0, 0.0688)
    CLEARANCE_M = 2.0

    def test_every_point_of_the_compared_legs_is_2_m_from_a_post(self):
        # A point nearer a post than the pilots' margin (1.2 m) plus the acceptance radius
        # (1 m) cannot be reached without going nearer than the margin: the legs must not ask it.
        legs = la.load_legs(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                         "bendyruler_legs.toml"))
        points = [(0.0, 0.0)] + [(n, e) for n, e, _ in legs]
        for n, e in points:
            at = (n + self.HOME_ON_GRID_NE_M[0], e + self.HOME_ON_GRID_NE_M[1])
            clear = la.nearest_post_surface_m(*at)
            self.assertGreaterEqual(clear, self.CLEARANCE_M,
                                    f"leg point {n} N, {e} E lies {clear:.2f} m from a post")

    def test_the_rule_catches_the_old_south_west_point(self):
        self.assertLess(la.nearest_post_surface_m(-28.28, -28.28 + 0.0688), self.CLEARANCE_M)


class Legs(unittest.TestCase):
    def test_segmentation_and_measures(self):
        track = track_north_and_back()
        prox = [(5.0, 0, 1.5), (20.0, 3, 0.7), (100.0, 0, 0.1)]  # (t_s, sector, m)
        rows = la.measure(track, LEGS, 3.0, (0.0, 0.0), prox)
        self.assertEqual([r["reached"] for r in rows], [True, True, False])
        # Each leg's nearest reading is from its own time span; none after the landing.
        self.assertEqual([r["nearest_lidar_m"] for r in rows], [1.5, 0.7, None])
        # Leg 0 starts at 2.6 m (altitude - 0.5 m, t 0.3 s), ends at 39 N (1 m off, t 16 s).
        self.assertAlmostEqual(rows[0]["time_s"], 15.7, places=6)
        self.assertAlmostEqual(rows[0]["path_m"], 39.0, places=6)
        self.assertAlmostEqual(rows[0]["straight_m"], 40.0)
        # Leg 1 starts at 39 N, turns at 40 N and ends at 1 N: 40 m at 2.5 m/s.
        self.assertAlmostEqual(rows[1]["time_s"], 16.0, places=6)
        self.assertAlmostEqual(rows[1]["path_m"], 40.0, places=6)
        self.assertAlmostEqual(rows[1]["straight_m"], 39.0, places=6)
        # Straight north along E 0 passes the posts at E 2 at 1 m from their surface.
        self.assertAlmostEqual(rows[0]["nearest_surface_m"], 1.0, places=6)
        # Leg 2 is flown until the landing, never reached, 11 m of path (1 N to 0, 10 E).
        self.assertFalse(rows[2]["reached"])
        self.assertTrue(rows[2]["flown"])
        self.assertAlmostEqual(rows[2]["path_m"], 11.0, places=6)
        s = la.run_summary(rows, 1.2)
        self.assertEqual((s["reached"], s["legs_within_collision"], s["legs_inside_post"]),
                         (2, 2, 0))
        self.assertAlmostEqual(s["total_time_s"], 31.7, places=6)
        self.assertAlmostEqual(s["mean_leg_time_s"], 31.7 / 2, places=6)

    def test_later_legs_are_not_flown_and_offset_moves_the_track(self):
        rows = la.measure(track_north_and_back(), LEGS + [(0.0, 0.0, 1.0)], 3.0, (3.0, 2.0))
        self.assertEqual([r["flown"] for r in rows], [True, True, True, False])
        # Shifted by the post at (3, 2): the take-off point sits in the post's centre.
        self.assertAlmostEqual(rows[0]["nearest_surface_m"], -1.0)
        self.assertEqual(la.run_summary(rows, 1.2)["legs_inside_post"], 3)

    def test_no_takeoff_no_legs(self):
        rows = la.measure([(0.0, 0.0, 0.0, 0.0), (1.0, 5.0, 0.0, 0.5)], LEGS, 3.0, (0.0, 0.0))
        self.assertEqual([r["flown"] for r in rows], [False] * 3)


class Tlog(unittest.TestCase):
    def test_real_tlog_round_trip(self):
        from pymavlink.dialects.v20 import ardupilotmega as mav
        track = track_north_and_back()
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "flight.tlog")
            with open(path, "wb") as f:
                def put(m):
                    f.write(int(time.time() * 1e6).to_bytes(8, "big") + m.pack(enc))
                lat0, lon0 = 518752066, 146487840  # run-arducopter's home
                put(mav.MAVLink_gps_global_origin_message(lat0, lon0, 54000, 0))
                for t, n, e, up in track:
                    ms = int(round(t * 1000))
                    put(mav.MAVLink_local_position_ned_message(ms, n, e, -up, 0, 0, 0))
                    lat = lat0 + round(n / la.LOCATION_SCALING_FACTOR)
                    lon = lon0 + round(e / (la.LOCATION_SCALING_FACTOR *
                                            math.cos(math.radians(51.8752066))))
                    put(mav.MAVLink_global_position_int_message(ms + 3, lat, lon, 0, 0,
                                                                0, 0, 0, 0))
            local, glob, prox, origin = la.read_tlog(path)
        self.assertEqual(len(local), len(track))
        self.assertEqual(prox, [])
        self.assertAlmostEqual(origin[0], 0.0)
        self.assertAlmostEqual(origin[1], 0.0688, places=3)
        cross = la.grid_offset(local, glob)
        self.assertAlmostEqual(cross[0], origin[0], places=2)
        self.assertAlmostEqual(cross[1], origin[1], places=2)
        rows = la.measure(local, LEGS, 3.0, origin)
        self.assertEqual([r["reached"] for r in rows], [True, True, False])
        self.assertAlmostEqual(rows[0]["nearest_surface_m"], 1.0 - 0.0688, places=2)


if __name__ == "__main__":
    unittest.main(verbosity=1)
