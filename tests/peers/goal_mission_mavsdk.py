#!/usr/bin/env python3
"""MAVSDK's mission plugin as the ground station of `qavoid fly --mission`
(tests/peers/goal_mission.sh): waits for the home, uploads two waypoints (2 m and 12 m north of
home, a post stands between them) with return-to-launch after the mission, reads the mission
back, and exits; the companion then downloads and flies it. PX4 profile only (MAVSDK's mission
plugin speaks PX4's dialect of the protocol). Every wait has a timeout; exit code 0 = uploaded.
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
    print(f"MAVSDK mission upload: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def item(lat, lon):
    nan = float("nan")
    return MissionItem(
        latitude_deg=lat, longitude_deg=lon, relative_altitude_m=2.0, speed_m_s=nan,
        is_fly_through=True, gimbal_pitch_deg=nan, gimbal_yaw_deg=nan,
        camera_action=MissionItem.CameraAction.NONE, loiter_time_s=nan,
        camera_photo_interval_s=nan, acceptance_radius_m=1.0, yaw_deg=nan,
        camera_photo_distance_m=nan, vehicle_action=MissionItem.VehicleAction.NONE)


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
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

        def at(north_m):
            return h.latitude_deg + math.degrees(north_m / EARTH_M), h.longitude_deg

        plan = MissionPlan(mission_items=[item(*at(2.0)), item(*at(12.0))])
        await asyncio.wait_for(mission.set_return_to_launch_after_mission(True), 10)
        await asyncio.wait_for(mission.upload_mission(plan), 30)
        back = await asyncio.wait_for(mission.download_mission(), 30)
        if len(back.mission_items) != 2:
            fail(f"downloaded {len(back.mission_items)} items, uploaded 2")
        print("MAVSDK mission upload: PASS (2 waypoints, RTL after the mission)")


if __name__ == "__main__":
    asyncio.run(main())
