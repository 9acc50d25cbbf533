#!/usr/bin/env python3
"""An independent MAVLink peer: MAVSDK's mission plugin (PyPI `mavsdk`, the native MAVSDK core)
flies `qavoid sitl --profile px4` with the sequence of MAVSDK's canonical mission example
(`examples/mission.py`, ported to the v4 binding's names, nothing else changed): its three
waypoints (25 m up, 10 m/s, fly-through, about 30-45 m from PX4's default home, which is also
ours), RTL after the mission, upload, wait for global and home position, arm, start_mission,
print the mission progress, and stop once the vehicle was in the air and is back on the ground.

On top of the example, it checks what the example only prints: the upload is downloaded back
unchanged, the progress counts up to `current == total`, `is_mission_finished` is true, the
vehicle disarms and ends within 2 m of where it took off, and each waypoint was passed within
its acceptance (3 m, + 1 m for sampling). Every wait has a timeout; exit code 0 = pass.
"""
import asyncio
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission import MissionItem, MissionPlan

from mavsdk_common import autopilot, parse_port

NAN = float("nan")


def fail(msg):
    print(f"MAVSDK mission peer: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def example_items():
    """The example's mission, item for item."""
    def wp(lat, lon):
        return MissionItem(lat, lon, 25, 10, True, NAN, NAN, MissionItem.CameraAction.NONE,
                           NAN, NAN, NAN, NAN, NAN, MissionItem.VehicleAction.NONE)
    return [
        wp(47.398039859999997, 8.5455725400000002),
        wp(47.398036222362471, 8.5450146439425509),
        wp(47.397825620791885, 8.5450092830163271),
    ]


def metres_between(lat1, lon1, lat2, lon2):
    """Flat-earth distance, metres (tens of metres apart: plenty)."""
    n = math.radians(lat2 - lat1) * 6371000.0
    e = math.radians(lon2 - lon1) * 6371000.0 * math.cos(math.radians(lat1))
    return math.hypot(n, e)


async def main():
    async with autopilot(parse_port(), fail) as system:
        action, tel, mission = ActionAsync(system), TelemetryAsync(system), MissionAsync(system)
        print("-- Connected to drone!")

        progress = []
        nearest_m = [math.inf] * 3
        items = example_items()

        async def print_mission_progress():
            async for p in mission.subscribe_mission_progress():
                progress.append((p.current, p.total))
                print(f"Mission progress: {p.current}/{p.total}")

        async def track_waypoints():
            async for pos in tel.subscribe_position():
                for i, it in enumerate(items):
                    d = metres_between(pos.latitude_deg, pos.longitude_deg,
                                       it.latitude_deg, it.longitude_deg)
                    nearest_m[i] = min(nearest_m[i], d)

        async def observe_is_in_air():
            was_in_air = False
            async for is_in_air in tel.subscribe_in_air():
                if is_in_air:
                    was_in_air = True
                if was_in_air and not is_in_air:
                    return

        running = [asyncio.ensure_future(print_mission_progress()),
                   asyncio.ensure_future(track_waypoints())]
        termination = asyncio.ensure_future(observe_is_in_air())

        await mission.set_return_to_launch_after_mission(True)
        print("-- Uploading mission")
        await asyncio.wait_for(mission.upload_mission(MissionPlan(items)), 30)
        back = await asyncio.wait_for(mission.download_mission(), 30)
        got = [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), i.relative_altitude_m)
               for i in back.mission_items]
        want = [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), 25.0) for i in items]
        if got != want:
            fail(f"downloaded {got}, uploaded {want}")
        print("-- Downloaded it back unchanged")

        print("Waiting for drone to have a global position estimate...")
        async def healthy():
            async for h in tel.subscribe_health():
                if h.is_global_position_ok and h.is_home_position_ok:
                    return
        await asyncio.wait_for(healthy(), 30)
        home = await asyncio.wait_for(tel.home(), 10)
        print("-- Arming")
        await asyncio.wait_for(action.arm(), 10)
        print("-- Starting mission")
        await asyncio.wait_for(mission.start_mission(), 10)
        try:
            await asyncio.wait_for(termination, 240)
        except asyncio.TimeoutError:
            fail(f"not back on the ground within 240 s (progress {progress[-3:]})")
        finished = await asyncio.wait_for(mission.is_mission_finished(), 10)

        async def disarmed():
            async for a in tel.subscribe_armed():
                if not a:
                    return
        await asyncio.wait_for(disarmed(), 30)
        pos = await asyncio.wait_for(tel.position(), 10)
        for t in running:
            t.cancel()

        if not finished:
            fail(f"is_mission_finished is false after landing (progress {progress})")
        if not progress or progress[-1][0] != progress[-1][1] or progress[-1][1] != len(items):
            fail(f"mission progress ended at {progress[-1:] or None}, want {len(items)}/{len(items)}")
        currents = [c for c, _ in progress]
        if currents != sorted(currents):
            fail(f"mission progress went backwards: {progress}")
        # Fly-through waypoints: passed within MAVSDK's 3 m fly-through acceptance radius (+ 1 m
        # for the 10 Hz position samples and the estimate's noise).
        for i, d in enumerate(nearest_m):
            if d > 4.0:
                fail(f"waypoint {i} passed {d:.1f} m away")
        d_home = metres_between(home.latitude_deg, home.longitude_deg,
                                pos.latitude_deg, pos.longitude_deg)
        if d_home > 2.0:
            fail(f"landed {d_home:.1f} m from home after RTL")
        print(f"waypoints passed within {', '.join(f'{d:.2f}' for d in nearest_m)} m; "
              f"landed {d_home:.2f} m from home; progress {progress[-1][0]}/{progress[-1][1]}")
        print("MAVSDK mission peer: PASS")


if __name__ == "__main__":
    asyncio.run(main())
