"""MAVSDK (PX4's own SDK, from PyPI, nobody here wrote it) flies vehicle_sim's px4 flavour through the whole
offboard sequence over real UDP: health, arm, takeoff, offboard velocity, stop, land, disarmed on the ground.

MAVSDK fills every parameter it does not set with NaN; each step here fails if vehicle_sim reads one of
them as a value. Waits are bounded in wall time (scaled by --speedup, generous for a loaded machine); what
is asserted is what a user sees in MAVSDK's telemetry, never how long it took.
"""
import asyncio
import math

import pytest

from vehicle_sim_support import start_process, stop_process

pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

SPEEDUP = 4.0
NORTH_M_S, EAST_M_S = 1.5, -1.5           # south-west would do too: any direction with both axes non-zero
LEG_M = 6.0


def wall_s(sim_s):
    return sim_s / SPEEDUP * 3.0 + 5.0


async def first(stream, cond, sim_s):
    """The first item of a MAVSDK subscription satisfying cond, within a bounded wait."""
    async def scan():
        async for item in stream:
            if cond(item):
                return item
    try:
        return await asyncio.wait_for(scan(), wall_s(sim_s))
    finally:
        await stream.aclose()


async def fly(port):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=wall_s(5.0))
        assert system is not None, "MAVSDK found no autopilot"
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await telemetry.set_rate_position_velocity_ned(10.0)
        pose = telemetry.subscribe_position_velocity_ned
        mode = telemetry.subscribe_flight_mode

        assert await first(telemetry.subscribe_health_all_ok(), bool, sim_s=10.0)
        await asyncio.wait_for(action.arm(), wall_s(5.0))
        assert await first(telemetry.subscribe_armed(), bool, sim_s=2.0)

        await asyncio.wait_for(action.takeoff(), wall_s(5.0))
        assert await first(telemetry.subscribe_in_air(), bool, sim_s=10.0)
        await first(mode(), lambda m: m == FlightMode.HOLD, sim_s=20.0)       # takeoff done: PX4 holds
        start = await first(pose(), lambda p: True, sim_s=2.0)
        assert -start.position.down_m > 2.0                                  # MIS_TAKEOFF_ALT 2.5 m

        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))  # a setpoint before start
        await asyncio.wait_for(offboard.start(), wall_s(5.0))
        await first(mode(), lambda m: m == FlightMode.OFFBOARD, sim_s=2.0)
        await offboard.set_velocity_ned(VelocityNedYaw(NORTH_M_S, EAST_M_S, 0.0, 0.0))
        p0 = start.position

        def far(p):
            return math.hypot(p.position.north_m - p0.north_m, p.position.east_m - p0.east_m) > LEG_M
        moved = await first(pose(), far, sim_s=30.0)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.wait_for(offboard.stop(), wall_s(5.0))
        held = await first(mode(), lambda m: m != FlightMode.OFFBOARD, sim_s=2.0)

        await asyncio.wait_for(action.land(), wall_s(5.0))
        assert not await first(telemetry.subscribe_in_air(), lambda a: not a, sim_s=30.0)
        disarmed = not await first(telemetry.subscribe_armed(), lambda a: not a, sim_s=10.0)
        return start, moved, held, disarmed


@pytest.mark.slow
def test_mavsdk_flies_the_offboard_sequence_against_the_px4_flavour():
    proc, ready = start_process(["--flavour", "px4", "--vehicles", 1, "--seed", 3, "--speedup", SPEEDUP,
                                 "--boot-s", 2, "--listen", "udp", "--base-port", 0])
    try:
        port = ready["links"][0][1][1]
        start, moved, held, disarmed = asyncio.run(fly(port))
    finally:
        assert stop_process(proc) == 0
    north, east = moved.position.north_m - start.position.north_m, moved.position.east_m - start.position.east_m
    bearing_error_deg = math.degrees(abs(math.atan2(east, north) - math.atan2(EAST_M_S, NORTH_M_S)))
    assert bearing_error_deg < 10.0                                          # flew the commanded direction
    assert moved.velocity.north_m_s == pytest.approx(NORTH_M_S, abs=0.3)
    assert moved.velocity.east_m_s == pytest.approx(EAST_M_S, abs=0.3)
    assert moved.position.down_m == pytest.approx(start.position.down_m, abs=0.5)    # held its altitude
    assert held == FlightMode.HOLD                                           # offboard stopped: Hold
    assert disarmed                                                          # landed and disarmed itself
