"""RTL's return altitude per firmware: the rule itself, and two vehicles over real UDP
returning at different altitudes."""

from __future__ import annotations

import pytest
from vsim_helpers import READY, Client, M, send_position, stream_for

from vehicle_sim.clock import ScaledClock, wall_seconds
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import SimVehicle, VehicleConfig


def autopilot(profile: str, **params):
    return SimVehicle(VehicleConfig(sysid=1, profile=profile, params=params)).autopilot


def test_ardupilot_return_altitude():
    """ModeRTL::compute_return_target: max(RTL_ALT, min_rtl_alt), the cone
    min(., max(dist * RTL_CONE_SLOPE, min_rtl_alt)), the fence's safe altitude, never
    below the current altitude."""
    ap = autopilot("ardupilot")
    assert ap.rtl_return_alt_m(100.0, 5.0) == pytest.approx(15.0)  # RTL_ALT 1500 cm
    assert ap.rtl_return_alt_m(2.0, 3.0) == pytest.approx(6.0)  # cone: 2 m * 3
    assert ap.rtl_return_alt_m(0.05, 0.0) == pytest.approx(0.3)  # RTL_ALT_MIN 30 cm
    assert ap.rtl_return_alt_m(100.0, 40.0) == pytest.approx(40.0)  # never descends
    climb = autopilot("ardupilot", RTL_CLIMB_MIN=500.0)
    assert climb.rtl_return_alt_m(100.0, 14.0) == pytest.approx(19.0)  # +5 m from 14
    no_cone = autopilot("ardupilot", RTL_CONE_SLOPE=0.0)
    assert no_cone.rtl_return_alt_m(2.0, 3.0) == pytest.approx(15.0)
    fenced = autopilot("ardupilot", FENCE_ALT_MAX=10.0)
    assert fenced.rtl_return_alt_m(100.0, 5.0) == pytest.approx(8.0)  # 10 m - 2 m margin


def test_px4_return_altitude():
    """RTL::computeReturnAltitude (RTL_RETURN_ALT 30, RTL_MIN_DIST 10, RTL_CONE_ANG 45,
    NAV_ACC_RAD 2): within NAV_ACC_RAD 2d; within RTL_MIN_DIST the cone d / tan(45)
    (at least 2 NAV_ACC_RAD); beyond, RTL_RETURN_ALT; constrained to [current, max]."""
    ap = autopilot("px4")
    assert ap.rtl_return_alt_m(100.0, 5.0) == pytest.approx(30.0)
    assert ap.rtl_return_alt_m(7.0, 2.0) == pytest.approx(7.0)  # the cone
    assert ap.rtl_return_alt_m(3.0, 2.0) == pytest.approx(4.0)  # 2 * NAV_ACC_RAD
    assert ap.rtl_return_alt_m(1.0, 0.5) == pytest.approx(2.0)  # 2 d
    assert ap.rtl_return_alt_m(1.0, 5.0) == pytest.approx(5.0)  # never below now
    assert ap.rtl_return_alt_m(100.0, 50.0) == pytest.approx(50.0)  # above the maximum
    no_cone = autopilot("px4", RTL_CONE_ANG=0)
    assert no_cone.rtl_return_alt_m(7.0, 2.0) == pytest.approx(30.0)


def idle(clients: list[Client], wall_s: float, log: list[list] | None = None) -> None:
    """Read every client for ``wall_s`` (an unread socket overflows and drops), keeping
    their LOCAL_POSITION_NED in ``log``."""
    end = wall_seconds() + wall_s
    while wall_seconds() < end:
        stream_for(clients[0], 0.02, 50, lambda: None)
        for k, c in enumerate(clients):
            c._pump()
            if log is not None:
                log[k].extend(c.box.get("LOCAL_POSITION_NED", ()))
            c.box.clear()


def command_all(clients: list[Client], cmd: int, *params: float) -> list[int]:
    """The same command to every vehicle (client k to system k + 1) at once; the results."""
    p = list(params) + [0.0] * (7 - len(params))
    for k, c in enumerate(clients):
        c.m.mav.command_long_send(k + 1, 1, cmd, 0, *p)
    return [c.recv("COMMAND_ACK", 5.0, cond=lambda a: a.command == cmd).result for c in clients]


def fly_and_return(profile: str, params: list[dict]) -> tuple[list[float], list[float]]:
    """Two vehicles fly 30 m north at 5 m, then RTL; from their LOCAL_POSITION_NED: the
    highest altitude each reaches, and how long each waits above home (within 0.5 m)
    before it descends (simulated seconds)."""
    vehicles = [VehicleConfig(sysid=k + 1, profile=profile, start_xy_m=(10.0 * k, 0.0),
                              params={**READY, **p}) for k, p in enumerate(params)]
    cfg = SimConfig(vehicles=vehicles,
                    conns=[ConnSpec(mode="udpin", host="127.0.0.1", port=0)] * len(vehicles))
    sim = SimThread(cfg, ScaledClock(10.0))
    clients = [Client(port) for port in sim.ports()]
    try:
        for k, c in enumerate(clients):
            c.heartbeat_of(k + 1)
        assert command_all(clients, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                           M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000) == [0, 0]
        if profile == "ardupilot":
            assert command_all(clients, M.MAV_CMD_DO_SET_MODE, 1, 4) == [0, 0]
        assert command_all(clients, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == [0, 0]
        alt = 5.0 if profile == "ardupilot" else 493.0
        assert command_all(clients, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, alt) == [0, 0]
        idle(clients, 0.8)  # takeoff (8 s simulated)

        def goal() -> None:
            for k, c in enumerate(clients):
                send_position(c, 30.0, 0.0, -5.0, target=k + 1)

        goal()
        if profile == "px4":
            assert command_all(clients, M.MAV_CMD_DO_SET_MODE, 1, 6) == [0, 0]
        for _ in range(10):
            goal()
            idle(clients, 0.1)
        assert command_all(clients, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == [0, 0]
        log: list[list] = [[] for _ in clients]
        end = wall_seconds() + 8.0
        while wall_seconds() < end and any(v.autopilot.armed for v in sim.running.vehicles):
            idle(clients, 0.2, log)
        assert all(not v.autopilot.armed for v in sim.running.vehicles)  # landed, disarmed
        top, waited = [], []
        for msgs in log:
            top.append(max(-m.z for m in msgs))
            over = next(m.time_boot_ms for m in msgs if abs(m.x) < 0.5 and abs(m.y) < 0.5)
            down = next(m.time_boot_ms for m in msgs if m.time_boot_ms > over and m.vz > 0.1)
            waited.append((down - over) / 1000.0)
        return top, waited
    finally:
        for c in clients:
            c.close()
        sim.stop()


@pytest.mark.integration
def test_two_ardupilot_vehicles_return_at_their_rtl_alt():
    fast_land = {"LAND_SPEED": 200.0}  # the whole descent is at LAND_SPEED here
    top, waited = fly_and_return("ardupilot", [{"RTL_ALT": 1200.0, **fast_land},
                                               {"RTL_ALT": 2000.0, **fast_land}])
    assert top == pytest.approx([12.0, 20.0], abs=0.4)
    assert waited == pytest.approx([5.0, 5.0], abs=0.6)  # RTL_LOIT_TIME 5000 ms


@pytest.mark.integration
def test_two_px4_vehicles_return_at_their_rtl_return_alt():
    top, waited = fly_and_return("px4", [{"RTL_RETURN_ALT": 12.0}, {"RTL_RETURN_ALT": 20.0}])
    assert top == pytest.approx([12.0, 20.0], abs=0.4)
    assert waited == pytest.approx([0.0, 0.0], abs=0.6)  # RTL_LAND_DELAY 0: lands at once
