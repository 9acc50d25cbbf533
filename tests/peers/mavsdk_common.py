"""What the MAVSDK peers share: the `--port` command line and the connection to `qavoid sitl`
(MAVSDK as a ground station on udpin://0.0.0.0:<port>, where the SITL sends), as an async
context that yields the autopilot's `System` or calls `fail` when none shows within 15 s."""
import argparse
import contextlib

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk


def parse_port():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True, help="UDP port the SITL sends to")
    return ap.parse_args().port


@contextlib.asynccontextmanager
async def autopilot(port, fail):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        if system is None:
            fail("no autopilot found within 15 s")
        yield system
