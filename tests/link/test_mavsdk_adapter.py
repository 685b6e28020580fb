"""The MAVSDK adapter: its error mapping (unit), and a flight of vehicle_sim through our
link with MAVSDK on a ``raw://`` bridge (integration, loopback)."""

from __future__ import annotations

import asyncio
import math

import pytest

pytest.importorskip("mavsdk")

from mavsdk.plugins.action import ActionError, ActionResult  # noqa: E402
from mavsdk.plugins.offboard import OffboardError, OffboardResult  # noqa: E402

from gcs.clock import ScaledClock  # noqa: E402
from gcs.link.adapters import AdapterError, PreflightError, make_adapter  # noqa: E402
from gcs.link.adapters.mavsdk import MavsdkAdapter, adapter_error  # noqa: E402
from gcs.link.connection import MavConnection  # noqa: E402
from gcs.link.tlog import TlogWriter  # noqa: E402
from gcs.link.vehicle import VehicleLink  # noqa: E402
from vehicle_sim.clock import ScaledClock as SimClock  # noqa: E402
from vehicle_sim.runner import SimConfig, SimThread  # noqa: E402
from vehicle_sim.transport import ConnSpec  # noqa: E402
from vehicle_sim.vehicle import VehicleConfig  # noqa: E402

SPEEDUP = 4.0


@pytest.mark.parametrize(("error", "action", "result"), [
    (ActionError(ActionResult.COMMAND_DENIED, "arm()"), "arm", "COMMAND_DENIED"),
    (ActionError(ActionResult.TIMEOUT, "takeoff()"), "takeoff", "TIMEOUT"),
    (OffboardError(OffboardResult.NO_SETPOINT_SET, "start()"), "offboard start",
     "NO_SETPOINT_SET"),
])
def test_mavsdk_errors_become_one_line_adapter_errors(error, action, result):
    e = adapter_error(action, error)
    assert isinstance(e, AdapterError) and (e.action, e.result) == (action, result)
    assert str(e) == f"{action} failed: {result}" and "\n" not in str(e)


def test_an_error_without_a_result_keeps_its_text():
    e = adapter_error("discover", RuntimeError("no raw connection"))
    assert str(e) == "discover failed: no raw connection"


async def open_link(tmp_path, clock):
    conn = await MavConnection("udpin:127.0.0.1:0").open()
    tlog = TlogWriter(tmp_path / "v1.tlog", now=clock.now, epoch_s=1_700_000_000.0)
    link = VehicleLink(conn=conn, sysid=1, clock=clock, tlog=tlog)
    return conn, link


def start_sim(port: int, **params) -> SimThread:
    cfg = SimConfig(vehicles=[VehicleConfig(sysid=1, profile="px4", params=params)],
                    conns=[ConnSpec(mode="udpout", host="127.0.0.1", port=port)])
    return SimThread(cfg, SimClock(SPEEDUP))


async def stream_until(ap, clock, goal, done, timeout_s: float) -> None:
    """Setpoints at 15 Hz (clock time) toward ``goal`` until ``done()``."""
    t_end = clock.now() + timeout_s
    next_t = clock.now()
    while not done():
        assert clock.now() < t_end, "the vehicle did not get there in time"
        ap.send_setpoint(goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        next_t += 1 / 15
        await clock.sleep_until(next_t)


async def fly(tmp_path) -> dict:
    clock = ScaledClock(SPEEDUP)
    conn, link = await open_link(tmp_path, clock)
    sim = start_sim(conn.transport.bound[1])
    ap = make_adapter("mavsdk", link)
    assert isinstance(ap, MavsdkAdapter)
    hb = asyncio.ensure_future(link.heartbeat_loop())
    out: dict = {}
    try:
        await ap.start()
        s = await ap.preflight()
        out["start"] = s.pos_ned_m
        await ap.takeoff(3.0)
        goal = (s.pos_ned_m[0] + 4.0, s.pos_ned_m[1] - 2.0, -3.0)
        offboard = asyncio.ensure_future(ap.start_offboard())
        await stream_until(ap, clock, goal, offboard.done, 20.0)
        await offboard
        out["in_control"] = ap.in_control(ap.state)
        out["mode"] = ap.mode_name()
        await stream_until(ap, clock, goal,
                           lambda: math.dist(ap.state.pos_ned_m, goal) < 0.3, 20.0)
        await ap.go_home("land")
        s = await ap.wait_landed_disarmed(60.0)
        out.update(armed=s.armed, on_ground=s.on_ground, setpoints=link.stats.setpoints_sent,
                   bridge=ap.bridge.counters, sim_armed=sim.running.vehicles[0].autopilot.armed)
    finally:
        hb.cancel()
        await ap.close()
        link.close()
        link.tlog.close()
        conn.close()
        sim.stop()
    return out


@pytest.mark.integration
def test_mavsdk_adapter_flies_vehicle_sim_through_our_link_and_the_tlog_has_it(tmp_path):
    from pymavlink import mavutil

    out = asyncio.run(asyncio.wait_for(fly(tmp_path), 90.0))
    assert out["in_control"] and out["mode"] == "OFFBOARD"
    assert not out["armed"] and out["on_ground"] and not out["sim_armed"]
    assert out["bridge"].to_mavsdk > 100 and out["bridge"].from_mavsdk > 100
    # the tlog holds what MAVSDK sent (its sysid, its setpoints) and what the vehicle sent
    m = mavutil.mavlink_connection(str(tmp_path / "v1.tlog"))
    sent_by_mavsdk, setpoints, from_vehicle = set(), 0, 0
    while (msg := m.recv_match()) is not None:
        if msg.get_srcSystem() == ap_sysid():
            sent_by_mavsdk.add(msg.get_type())
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            setpoints += 1
            assert msg.get_srcSystem() == ap_sysid() and msg.target_system == 1
        from_vehicle += msg.get_srcSystem() == 1
    assert {"HEARTBEAT", "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"} <= sent_by_mavsdk
    assert setpoints == out["setpoints"] > 50 and from_vehicle > 100


def ap_sysid() -> int:
    from gcs.link.adapters.mavsdk_bridge import MAVSDK_SYSID

    return MAVSDK_SYSID


async def refused_arm(tmp_path) -> tuple[PreflightError, int]:
    clock = ScaledClock(SPEEDUP)
    conn, link = await open_link(tmp_path, clock)
    sim = start_sim(conn.transport.bound[1], VSIM_ARM_DENY=1.0)
    ap = make_adapter("mavsdk", link, arm_timeout_s=8.0)
    hb = asyncio.ensure_future(link.heartbeat_loop())
    try:
        await ap.start()
        await ap.preflight()
        with pytest.raises(PreflightError) as info:
            await ap.takeoff(3.0)
        return info.value, ap.arm_refusals
    finally:
        hb.cancel()
        await ap.close()
        link.close()
        conn.close()
        sim.stop()


@pytest.mark.integration
def test_a_refused_arm_is_tried_again_then_a_one_line_error_with_mavsdks_result(tmp_path):
    e, refusals = asyncio.run(asyncio.wait_for(refused_arm(tmp_path), 60.0))
    assert refusals >= 2  # pre-arm checks can pass later: a refusal is tried again
    assert str(e).startswith("vehicle 1: preflight: not ready to arm within 8 s "
                             "(run.arm_timeout_s): arm failed: COMMAND_DENIED")
    assert "\n" not in str(e)
