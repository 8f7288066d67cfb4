#!/usr/bin/env python3
"""MAVSDK (the self-contained mavsdk 4.x wheel) as a ground station for the bridge tests.

Listens on udpin://127.0.0.1:PORT (and writes OUT.ready once it does), discovers the
vehicle, reads its position, attitude, home and health (waiting until every health flag is
true), reads the adaptive law's Γ, sets it, and reads it back. Writes what it saw as JSON to
--out.
"""
import argparse
import asyncio
import json
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def first(subscription, timeout):
    """The next value of an async generator, within `timeout` s."""
    return await asyncio.wait_for(subscription.__anext__(), timeout)


async def fly(args):
    out = {}
    configuration = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(configuration) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{args.port}")
        with open(args.out + ".ready", "w") as f:
            f.write("listening\n")
        t0 = time.monotonic()
        system = await sdk.first_autopilot(timeout_s=30.0)
        if system is None:
            return {"error": "no autopilot discovered"}
        out["discovered_s"] = time.monotonic() - t0
        out["system_id"] = await system.get_system_id()
        telemetry = TelemetryAsync(system)
        p = await first(telemetry.subscribe_position(), 10)
        out["position"] = [p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m]
        e = await first(telemetry.subscribe_attitude_euler(), 10)
        out["attitude_deg"] = [e.roll_deg, e.pitch_deg, e.yaw_deg]
        h = await first(telemetry.subscribe_home(), 10)
        out["home"] = [h.latitude_deg, h.longitude_deg, h.absolute_altitude_m]
        health = telemetry.subscribe_health()
        flags = {}
        end = time.monotonic() + 10.0
        while time.monotonic() < end:
            flags = dict(vars(await first(health, 5)))
            if flags and all(flags.values()):
                break
        out["health"] = flags
        out["health_s"] = time.monotonic() - t0
        param = ParamAsync(system)
        out["gamma"] = await param.get_param_float("ADAPT_GAMMA")
        await param.set_param_float("ADAPT_GAMMA", 0.4)
        out["gamma_after"] = await param.get_param_float("ADAPT_GAMMA")
        out["done_s"] = time.monotonic() - t0
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    try:
        result = asyncio.run(asyncio.wait_for(fly(args), 90))
    except Exception as e:  # the test reads the reason from the JSON
        result = {"error": f"{type(e).__name__}: {e}"}
    with open(args.out, "w") as f:
        json.dump(result, f, default=str)
    return 0 if "error" not in result else 1


if __name__ == "__main__":
    sys.exit(main())
