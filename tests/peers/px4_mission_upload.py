#!/usr/bin/env python3
"""MAVSDK's mission plugin as the ground station of `qavoid fly --mission` on the real PX4
(tests/peers/px4_fly.sh): connects where PX4's offboard link sends (udpin://0.0.0.0:PORT),
waits for the home, uploads waypoints given as local north,east metres from the home (a post of
tests/peers/px4_world.toml stands on the second leg; the last one lands), reads the mission
back, and exits so
that the companion can take the port. Every wait has a timeout; exit code 0 = uploaded.
Usage: px4_mission_upload.py --port 14543 --waypoint 3,-2 --waypoint 14,0
"""
import argparse
import asyncio
import math
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission import MissionItem, MissionPlan

EARTH_M = 6378137.0


def fail(msg):
    print(f"MAVSDK mission upload (PX4): FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def item(lat, lon, action=MissionItem.VehicleAction.NONE):
    nan = float("nan")
    return MissionItem(
        latitude_deg=lat, longitude_deg=lon, relative_altitude_m=2.0, speed_m_s=nan,
        is_fly_through=True, gimbal_pitch_deg=nan, gimbal_yaw_deg=nan,
        camera_action=MissionItem.CameraAction.NONE, loiter_time_s=nan,
        camera_photo_interval_s=nan, acceptance_radius_m=1.0, yaw_deg=nan,
        camera_photo_distance_m=nan, vehicle_action=action)


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--waypoint", action="append", required=True, help="N,E metres from home")
    args = ap.parse_args()
    try:
        legs = [tuple(float(v) for v in w.split(",")) for w in args.waypoint]
        assert all(len(w) == 2 for w in legs)
    except (ValueError, AssertionError):
        fail(f"--waypoint expects N,E: {args.waypoint}")
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{args.port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        if system is None:
            fail("no autopilot found within 15 s")
        tel, mission = TelemetryAsync(system), MissionAsync(system)

        async def home():
            async for h in tel.subscribe_home():
                if h.latitude_deg == h.latitude_deg:
                    return h
        try:
            h = await asyncio.wait_for(home(), 30)
        except asyncio.TimeoutError:
            fail("no home within 30 s")

        def at(n, e):
            lat = h.latitude_deg + math.degrees(n / EARTH_M)
            lon = h.longitude_deg + math.degrees(e / (EARTH_M * math.cos(math.radians(h.latitude_deg))))
            return lat, lon

        # the last waypoint lands (MAVSDK adds a NAV_LAND there): the mission's own end
        items = [item(*at(n, e)) for n, e in legs[:-1]]
        items.append(item(*at(*legs[-1]), MissionItem.VehicleAction.LAND))
        plan = MissionPlan(mission_items=items)
        await asyncio.wait_for(mission.set_return_to_launch_after_mission(False), 10)
        await asyncio.wait_for(mission.upload_mission(plan), 30)
        back = await asyncio.wait_for(mission.download_mission(), 30)
        if len(back.mission_items) != len(legs):
            fail(f"downloaded {len(back.mission_items)} items, uploaded {len(legs)}")
        if back.mission_items[-1].vehicle_action != MissionItem.VehicleAction.LAND:
            fail("the last item read back does not land")
        print(f"MAVSDK mission upload (PX4): PASS ({len(legs)} waypoints, land at the last)")


if __name__ == "__main__":
    asyncio.run(main())
