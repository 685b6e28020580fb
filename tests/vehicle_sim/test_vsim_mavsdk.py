"""MAVSDK (the native C++ MAVSDK through the ``mavsdk`` 4.x package) flies the simulator."""

import asyncio
import math

import pytest
from vsim_helpers import READY, free_udp_ports

from vehicle_sim.clock import ScaledClock
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import VehicleConfig

mavsdk = pytest.importorskip("mavsdk.asyncio")
pytestmark = pytest.mark.integration
SPEEDUP = 4.0
GOAL = (5.0, -3.0, -4.0)


async def first(gen, cond, timeout_s: float):
    """The first item of an async generator that satisfies ``cond`` (wall-time bounded)."""
    async def scan():
        async for item in gen:
            if cond(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await gen.aclose()


def dist(p, goal) -> float:
    return math.dist((p.position.north_m, p.position.east_m, p.position.down_m), goal)


async def fly(port: int) -> dict:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

    out = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await m.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK found no autopilot"
        action, offboard = ActionAsync(system), OffboardAsync(system)
        tel = TelemetryAsync(system)
        pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5.0)
        out["start"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        await action.set_takeoff_altitude(3.0)
        await action.arm()
        await action.takeoff()
        await first(tel.subscribe_position_velocity_ned(),
                    lambda p: p.position.down_m < -2.8, 10.0)
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        # let MAVSDK stream setpoints for 2 s of simulated time (two position reports at
        # PX4's normal-mode 1 Hz); PX4 needs one newer than COM_OF_LOSS_T (offboardCheck.cpp)
        n = [0]

        def count(_p) -> bool:
            n[0] += 1
            return n[0] >= 2
        await first(tel.subscribe_position_velocity_ned(), count, 10.0)
        await offboard.start()
        out["mode"] = await first(tel.subscribe_flight_mode(), lambda f: True, 5.0)
        out["offboard_enum"] = FlightMode.OFFBOARD
        await offboard.set_position_ned(PositionNedYaw(*GOAL, 0.0))
        await first(tel.subscribe_position_velocity_ned(), lambda p: dist(p, GOAL) < 0.5, 15.0)
        # still within 0.5 m once settled (a report 1 s later)
        n[0] = 1
        settled = await first(tel.subscribe_position_velocity_ned(), count, 5.0)
        out["settled_dist"] = dist(settled, GOAL)
        await offboard.stop()
        await action.land()
        await first(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 20.0)
        await action.disarm()
        out["armed_after"] = await first(tel.subscribe_armed(), lambda a: not a, 5.0)
    return out


def test_mavsdk_arms_takes_off_flies_offboard_lands_and_disarms():
    port = free_udp_ports(1)
    cfg = SimConfig(vehicles=[VehicleConfig(sysid=1, profile="px4", params=dict(READY))],
                    conns=[ConnSpec(mode="udpout", host="127.0.0.1", port=port)])
    sim = SimThread(cfg, ScaledClock(SPEEDUP))
    try:
        out = asyncio.run(asyncio.wait_for(fly(port), 60.0))
        v = sim.running.vehicles[0]
        assert math.dist(out["start"], (0, 0, 0)) < 0.1
        assert out["mode"] == out["offboard_enum"]
        assert out["settled_dist"] < 0.5
        assert out["armed_after"] is False and not v.autopilot.armed
        assert v.state().on_ground
        assert v.autopilot.params["MIS_TAKEOFF_ALT"] == 3.0  # set by MAVSDK over PARAM_SET
    finally:
        sim.stop()
