"""The EKF origin is not home: local positions are relative to the origin, HOME_POSITION's
x, y, z are home relative to it, and home is re-set at arming. Real UDP on 127.0.0.1.

ArduPilot: GCS_Common.cpp send_local_position (get_relative_position_NED_origin),
send_home_position, send_gps_global_origin; GCS_MAVLink_Copter.cpp
handle_message_set_position_target_local_ned + mode_guided.cpp (ABOVE_ORIGIN);
AP_Arming_Copter::arm (set_home_to_current_location). PX4: ekf2 origin at the first GNSS
(EKF/ekf_helper.cpp), streams/HOME_POSITION.hpp, Commander::arm (setHomePosition)."""

from __future__ import annotations

import pytest
from vsim_helpers import (
    PX4_LOITER,
    M,
    arm_and_takeoff_px4,
    request_ap_streams,
    request_rates,
    send_position,
    stream_for,
    wait_for,
)

from vehicle_sim.geo import DEFAULT_ORIGIN

pytestmark = pytest.mark.integration
SPEEDUP = 5.0
#: the EKF origin 5 m north, 3 m west and 4 m above the start point (home)
OFFSET = (5.0, -3.0, -4.0)


def fly_10_m_above_home(c, profile: str):
    """Take off, then a LOCAL_NED position setpoint at home's x, y and home z - 10."""
    request_rates(c, {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
                      M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
                      M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0})
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    home = c.recv("HOME_POSITION")
    if profile == "px4":
        arm_and_takeoff_px4(c)
        mode = (1, 6, 0)
    else:
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 2.5).result == 0
        wait_for(c, lambda p: p.relative_alt > 2300, "2.5 m", 8.0, "GLOBAL_POSITION_INT")
        mode = None
    target = (home.x, home.y, home.z - 10.0)
    send_position(c, *target)
    if mode is not None:
        assert c.command(M.MAV_CMD_DO_SET_MODE, *mode).result == 0
    stream_for(c, 4.0 / SPEEDUP, 5 * SPEEDUP, lambda: send_position(c, *target))
    gpi = recv_streaming(c, "GLOBAL_POSITION_INT", lambda p: abs(p.relative_alt - 10_000) < 200,
                         lambda: send_position(c, *target))
    return home, target, gpi


def recv_streaming(c, mtype: str, cond, send, timeout_s: float = 6.0):
    """The first new ``mtype`` for which ``cond`` holds, with ``send()`` called every 40 ms
    (wall) meanwhile: the setpoint stream goes on while the test reads, so the vehicle
    never takes the setpoint-loss failsafe between the stream and the reading."""
    from vehicle_sim.clock import wall_seconds

    end, fresh = wall_seconds() + timeout_s, True
    while True:
        send()
        try:
            return c.recv(mtype, 0.04, cond=cond, fresh=fresh)
        except AssertionError:
            if wall_seconds() > end:
                raise
        fresh = False


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_local_frame_is_the_ekf_origin_and_home_position_carries_home_in_it(start_sim,
                                                                             profile):
    sim = start_sim(profile=profile, speedup=SPEEDUP, origin_offset_ned_m=OFFSET)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    if profile == "ardupilot":
        request_ap_streams(c, 2)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN).result == 0
    origin = c.recv("GPS_GLOBAL_ORIGIN")
    lat, lon, alt = DEFAULT_ORIGIN.enu_to_wgs84(-3.0, 5.0, 4.0)  # ENU of the NED offset
    assert (origin.latitude, origin.longitude) == (round(lat * 1e7), round(lon * 1e7))
    assert origin.altitude == pytest.approx(alt * 1000, abs=1)
    home, target, gpi = fly_10_m_above_home(c, profile)
    # home: at the start point, so 5 m south, 3 m east and 4 m below the origin
    assert (home.x, home.y, home.z) == pytest.approx((-5.0, 3.0, 4.0), abs=0.01)
    assert home.altitude == pytest.approx(488_000, abs=1)
    # the vehicle is 10 m above home: LOCAL_POSITION_NED z is home.z - 10 = -6 ...
    hold = lambda: send_position(c, *target)  # noqa: E731
    lp = recv_streaming(c, "LOCAL_POSITION_NED", None, hold)
    assert (lp.x, lp.y, lp.z) == pytest.approx(target, abs=0.2)
    # ... GLOBAL_POSITION_INT says 498 m AMSL, 10 m above home, right above it ...
    assert gpi.alt == pytest.approx(498_000, abs=200)
    assert (gpi.lat, gpi.lon) == pytest.approx((home.latitude, home.longitude), abs=20)
    # ... the target it reports is the one sent, in the origin's frame
    pt = recv_streaming(c, "POSITION_TARGET_LOCAL_NED", None, hold)
    assert (pt.x, pt.y, pt.z) == pytest.approx(target, abs=0.01)
    assert sim.running.vehicles[0].state().alt_m == pytest.approx(10.0, abs=0.2)


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_home_is_set_again_at_arming_to_the_measured_position(start_sim, profile):
    """With GPS noise the home set at arming is not the one set at boot, and ArduPilot
    sends the new HOME_POSITION at once (AP_AHRS::set_home, GCS_SEND_MESSAGE(MSG_HOME))."""
    sim = start_sim(profile=profile, speedup=SPEEDUP, gps_noise_m=2.0, seed=3)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    boot_home = c.recv("HOME_POSITION")
    wait_for(c, lambda h: True, "a few seconds", 3.0)  # the GPS error drifts meanwhile
    wait_for(c, lambda h: True, "a few seconds", 3.0)
    c.box.pop("HOME_POSITION", None)
    if profile == "ardupilot":
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    if profile == "ardupilot":
        armed_home = c.recv("HOME_POSITION", timeout=1.0)  # pushed, not requested
    else:
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == 0
        # one sent after the arm was acknowledged (a streamed one sent before may be
        # buffered: the px4 profile streams HOME_POSITION on a normal-mode link)
        armed_home = c.recv("HOME_POSITION", timeout=5.0, fresh=True)
    moved = abs(armed_home.x - boot_home.x) + abs(armed_home.y - boot_home.y)
    assert 0.005 < moved < 10.0
    ap = sim.running.vehicles[0].autopilot
    assert ap.home_set_count == 2
    assert (armed_home.x, armed_home.y, armed_home.z) == pytest.approx(ap.home_ned_m, abs=1e-3)


def test_px4_takeoff_and_loiter_over_a_moved_home(start_sim):
    """PX4 NAV_TAKEOFF with NaN altitude: current altitude + MIS_TAKEOFF_ALT
    (navigator/takeoff.cpp), then AUTO.LOITER; relative_alt is above the (re-set) home."""
    sim = start_sim(profile="px4", speedup=SPEEDUP, origin_offset_ned_m=(0.0, 0.0, -1.0))
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    nan = float("nan")
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan).result == 0
    wait_for(c, lambda h: h.custom_mode == PX4_LOITER, "loiter", 8.0)
    gpi = c.recv("GLOBAL_POSITION_INT", fresh=True)
    lp = c.recv("LOCAL_POSITION_NED", fresh=True)
    assert gpi.relative_alt == pytest.approx(2500, abs=150)
    assert lp.z == pytest.approx(-2.5 + 1.0, abs=0.15)  # the origin is 1 m above home
