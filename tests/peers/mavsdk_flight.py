#!/usr/bin/env python3
"""An independent MAVLink peer: MAVSDK (PyPI `mavsdk`, the native MAVSDK C++ core) flies
`qavoid sitl --profile px4`.

Connects with udpin://0.0.0.0:<port> (the SITL sends there), waits for health (global and home
position ok, armable), sets the take-off altitude (parameter protocol), arms, takes off, starts
OFFBOARD with set_position_ned and flies to a point, returns to Hold and lands. Every wait has a
timeout; exit code 0 = pass.
"""
import asyncio
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw

from mavsdk_common import autopilot, parse_port


def fail(msg):
    print(f"MAVSDK peer: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


async def first(gen, cond, timeout, what):
    async def go():
        async for x in gen:
            if cond(x):
                return x
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        fail(f"timed out after {timeout} s waiting for {what}")


async def main():
    async with autopilot(parse_port(), fail) as system:
        action, tel, off = ActionAsync(system), TelemetryAsync(system), OffboardAsync(system)
        print("connected")
        await first(tel.subscribe_health(),
                    lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
                    30, "health (global position, home, armable)")
        print("healthy")
        await asyncio.wait_for(action.set_takeoff_altitude(3.0), 10)
        alt = await asyncio.wait_for(action.get_takeoff_altitude(), 10)
        if abs(alt - 3.0) > 1e-3:
            fail(f"take-off altitude parameter reads back {alt}")
        await asyncio.wait_for(action.arm(), 10)
        await first(tel.subscribe_armed(), lambda a: a, 5, "armed")
        # The climb is measured from where it stood: the real PX4's local origin (its EKF's)
        # lies decimetres off the ground (PEER_TARGET=px4-real: 3 m up read as down -2.5 m).
        ground = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5, "a position")
        ground_down_m = ground.position.down_m
        await asyncio.wait_for(action.takeoff(), 10)
        pv = await first(tel.subscribe_position_velocity_ned(),
                         lambda p: p.position.down_m < ground_down_m - 2.85, 30, "take-off to 3 m")
        print(f"took off to {ground_down_m - pv.position.down_m:.2f} m above where it stood")

        # MAVSDK's canonical offboard sequence: one setpoint, then start() at once (no sleep).
        # PX4 accepts it: its commander only asks for a setpoint younger than COM_OF_LOSS_T
        # (commander/HealthAndArmingChecks/checks/offboardCheck.cpp); so must the SITL.
        await off.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await asyncio.wait_for(off.start(), 10)
        target = (5.0, 3.0, -3.0)
        await off.set_position_ned(PositionNedYaw(*target, 90.0))
        pv = await first(
            tel.subscribe_position_velocity_ned(),
            lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m),
                                target) < 0.3,
            60, f"offboard flight to {target}")
        print(f"reached ({pv.position.north_m:.2f}, {pv.position.east_m:.2f}, "
              f"{pv.position.down_m:.2f}) in offboard")
        await asyncio.wait_for(off.stop(), 10)
        await asyncio.wait_for(action.land(), 10)
        await first(tel.subscribe_in_air(), lambda a: not a, 120, "landing")
        await first(tel.subscribe_armed(), lambda a: not a, 30, "disarm after landing")
        print("MAVSDK peer: PASS")


if __name__ == "__main__":
    asyncio.run(main())
