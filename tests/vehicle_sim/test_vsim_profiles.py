"""Autopilot profile behaviour over real UDP sockets (pymavlink client, scaled clock)."""

import numpy as np
import pytest
from vsim_helpers import (
    POS_ONLY,
    PX4_LAND,
    PX4_LOITER,
    PX4_OFFBOARD,
    PX4_RTL,
    M,
    arm_and_takeoff_px4,
    latest_time_ms,
    request_ap_streams,
    request_rates,
    send_position,
    stream_for,
    wait_for,
)

from vehicle_sim.scene import load_scene

pytestmark = pytest.mark.integration
SPEEDUP = 5.0


def set_px4_offboard(c):
    return c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0)


def enter_px4_offboard(c, send, sim_s: float = 0.3, attempts: int = 3) -> None:
    """Stream setpoints for ``sim_s`` simulated seconds, then switch to OFFBOARD, where
    that is a test's precondition, not what it tests (the entry rule has its own test).
    Retried, as a ground station does, at most ``attempts`` times."""
    for _ in range(attempts):
        stream_for(c, sim_s / SPEEDUP, 5 * SPEEDUP, send)
        ack = set_px4_offboard(c)
        if ack.result != M.MAV_RESULT_TEMPORARILY_REJECTED:
            break
    assert ack.result == M.MAV_RESULT_ACCEPTED


def test_px4_offboard_entry_needs_only_a_recent_setpoint(start_sim):
    """UserModeIntention::change: disarmed, every mode change is accepted (always_allow);
    armed, OFFBOARD must be able to run, which OffboardChecks::checkAndReport grants on
    one setpoint newer than COM_OF_LOSS_T (no minimum stream length in the firmware)."""
    sim = start_sim(profile="px4", speedup=SPEEDUP)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    assert set_px4_offboard(c).result == M.MAV_RESULT_ACCEPTED  # disarmed, no stream
    assert c.heartbeat_of(1).custom_mode == PX4_OFFBOARD
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == M.MAV_RESULT_ACCEPTED
    arm_and_takeoff_px4(c)
    assert set_px4_offboard(c).result == M.MAV_RESULT_TEMPORARILY_REJECTED  # armed, none
    send_position(c, 0, 0, -2.5)  # one setpoint, then at once
    assert set_px4_offboard(c).result == M.MAV_RESULT_ACCEPTED
    assert c.heartbeat_of(1).custom_mode == PX4_OFFBOARD


def test_px4_offboard_entry_refused_once_the_setpoint_is_older_than_com_of_loss_t(start_sim):
    sim = start_sim(profile="px4", speedup=SPEEDUP, params={"COM_OF_LOSS_T": 2.0})
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    arm_and_takeoff_px4(c)
    send_position(c, 0, 0, -2.5)
    t0 = latest_time_ms(c)
    wait_for(c, lambda p: p.time_boot_ms > t0 + 2500, "2.5 s", 3.0, "LOCAL_POSITION_NED")
    assert set_px4_offboard(c).result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_px4_offboard_loss_without_rc_returns_and_comes_back_when_setpoints_resume(start_sim):
    """Failsafe::checkModeFallback: COM_OBL_RC_ACT 0 (position) needs RC, so NAV_RCL_ACT
    (default 2, Return) is used, at once (cannotBeDeferred), "Failsafe activated"; the
    condition clears when setpoints are back, and the vehicle is in OFFBOARD again."""
    sim = start_sim(profile="px4", speedup=SPEEDUP)
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    arm_and_takeoff_px4(c)
    enter_px4_offboard(c, lambda: send_position(c, 3, 0, -2.5))
    stream_for(c, 1.0 / SPEEDUP, 5 * SPEEDUP, lambda: send_position(c, 3, 0, -2.5))
    t_stop = latest_time_ms(c)
    send_position(c, 3, 0, -2.5)  # the last setpoint
    hb = wait_for(c, lambda h: h.custom_mode == PX4_RTL, "RTL", 4.0)
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Failsafe activated")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    p = c.recv("LOCAL_POSITION_NED", fresh=True)
    assert 1000 <= p.time_boot_ms - t_stop <= 2400
    stream_for(c, 0.5 / SPEEDUP, 5 * SPEEDUP, lambda: send_position(c, 3, 0, -2.5))
    assert c.heartbeat_of(1).custom_mode == PX4_OFFBOARD


def test_px4_offboard_loss_fires_the_configured_failsafe(start_sim):
    sim = start_sim(profile="px4", speedup=SPEEDUP, params={"COM_OBL_RC_ACT": 4})
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    arm_and_takeoff_px4(c)
    enter_px4_offboard(c, lambda: send_position(c, 1, 0, -2.5))
    stream_for(c, 1.0 / SPEEDUP, 5 * SPEEDUP, lambda: send_position(c, 1, 0, -2.5))
    t_stop = latest_time_ms(c)
    send_position(c, 1, 0, -2.5)  # the last setpoint
    # the landing target (z position ignored, descent velocity) appears COM_OF_LOSS_T later
    pt = wait_for(c, lambda p: p.type_mask & 4, "land target", 4.0, "POSITION_TARGET_LOCAL_NED")
    assert 1000 <= pt.time_boot_ms - t_stop <= 1600
    assert c.heartbeat_of(1).custom_mode == PX4_LAND
    c.recv("STATUSTEXT", cond=lambda s: "Failsafe activated" in s.text)


def test_ardupilot_rejects_a_bad_type_mask_and_times_out_velocity(start_sim):
    sim = start_sim(profile="ardupilot", speedup=SPEEDUP)
    c = start_sim.client(sim.ports()[0])
    hb = c.heartbeat_of(1)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
    request_ap_streams(c)
    # takeoff outside GUIDED fails; GUIDED, arm, takeoff works
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 3.0).result == M.MAV_RESULT_FAILED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 3.0).result == M.MAV_RESULT_ACCEPTED
    wait_for(c, lambda p: p.z < -2.9, "3 m", 6.0, "LOCAL_POSITION_NED")
    # position + acceleration without velocity: rejected, the vehicle stays put
    pos_acc = POS_ONLY & ~(0b111 << 6)
    send_position(c, 10, 0, -3, mask=pos_acc)
    c.recv("STATUSTEXT", cond=lambda s: "rejected" in s.text)
    t0 = latest_time_ms(c)
    p = wait_for(c, lambda p: p.time_boot_ms > t0 + 2000, "2 s", 3.0, "LOCAL_POSITION_NED")
    assert abs(p.x) < 0.2
    # a position target is accepted and persists
    send_position(c, 3, 0, -3)
    wait_for(c, lambda p: abs(p.x - 3) < 0.1 and abs(p.vx) < 0.05, "at 3 m", 6.0,
             "LOCAL_POSITION_NED")
    # a velocity target stops after GUID_TIMEOUT (3 s)
    vel_only = 0b110111000111
    t_send = latest_time_ms(c)
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, vel_only,
                                               0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0)
    wait_for(c, lambda p: p.vy > 0.9, "moving east", 3.0, "LOCAL_POSITION_NED")
    stop = wait_for(c, lambda p: abs(p.vy) < 0.05, "stopped", 6.0, "LOCAL_POSITION_NED")
    assert 3000 <= stop.time_boot_ms - t_send <= 4500
    assert 2.0 < stop.y < 5.0


def scene_file(tmp_path, w=20, h=20):
    p = tmp_path / "s.npz"
    np.savez(p, prior=np.ones((h, w)), cell_size=np.float64(1.0),
             targets=np.array([[10.0, 10.0]]))
    return load_scene(p)


def test_px4_geofence_polygon_from_the_scene_triggers_return(start_sim, tmp_path):
    sim = start_sim(profile="px4", speedup=SPEEDUP, scene=scene_file(tmp_path),
                    starts=[(10.0, 10.0)], params={"GF_ACTION": 3, "RTL_RETURN_ALT": 3.0})
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    arm_and_takeoff_px4(c)
    enter_px4_offboard(c, lambda: send_position(c, 0, 0, -2.5))
    # fly east, out of the 20 m scene (ENU x = 10 + y_ned): failsafe.cpp with
    # COM_FAIL_ACT_T 5 s holds first (framework.cpp FailsafeBase::notifyUser text), then
    # returns
    stream_for(c, 5.0 / SPEEDUP, 5 * SPEEDUP, lambda: send_position(c, 0, 15, -2.5))
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Failsafe activated: entering Hold for 5 seconds")
    wait_for(c, lambda h: h.custom_mode == PX4_RTL, "RTL", 3.0)
    # it never got far past the edge (y_ned = 10), and it comes back home
    wait_for(c, lambda p: abs(p.y) < 1.0, "home", 10.0, "LOCAL_POSITION_NED")


def test_ardupilot_geofence_altitude_triggers_rtl(start_sim):
    sim = start_sim(profile="ardupilot", speedup=SPEEDUP,
                    params={"FENCE_ALT_MAX": 10.0, "RTL_ALT": 500})
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    request_ap_streams(c)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 15.0).result == M.MAV_RESULT_ACCEPTED
    wait_for(c, lambda h: h.custom_mode == 6, "RTL", 10.0)
    c.recv("STATUSTEXT", cond=lambda s: "geofence altitude" in s.text)
    c.drain()
    tops = [c.recv("LOCAL_POSITION_NED").z for _ in range(5)]
    assert all(-11.0 < z < -9.0 for z in tops)  # caught just above 10 m, not at 15


def test_px4_low_battery_triggers_rtl(start_sim):
    sim = start_sim(profile="px4", speedup=SPEEDUP, params={"VSIM_BAT_DRAIN": 150.0,
                                                             "COM_FAIL_ACT_T": 0.0})
    c = start_sim.client(sim.ports()[0])
    arm_and_takeoff_px4(c)
    hb = wait_for(c, lambda h: h.custom_mode == PX4_RTL, "RTL", 10.0)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    s = c.recv("SYS_STATUS", fresh=True)
    assert s.battery_remaining <= 8
    # without the hold delay: straight to the action (framework.cpp notifyUser)
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Failsafe activated")


def test_command_retry_and_duplicate_rule(start_sim):
    sim = start_sim(profile="px4", speedup=SPEEDUP)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    request_rates(c)
    ep = sim.running.endpoints[0]
    hold = (1, 4, 3)
    assert c.command(M.MAV_CMD_DO_SET_MODE, *hold).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    n = ep.commands_executed
    # the same DO_SET_MODE datagram again (same confirmation): acknowledged, not re-executed
    assert c.command(M.MAV_CMD_DO_SET_MODE, *hold).result == M.MAV_RESULT_ACCEPTED
    # a retry (confirmation 1) after a "lost" ACK: the same
    ack = c.command(M.MAV_CMD_DO_SET_MODE, *hold, confirmation=1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert ep.commands_executed == n
    assert c.heartbeat_of(1).custom_mode == PX4_LAND
    # after the 3 s window the same command is new again and runs
    t0 = latest_time_ms(c)
    wait_for(c, lambda p: p.time_boot_ms > t0 + 3100, "window", 3.0, "LOCAL_POSITION_NED")
    assert c.command(M.MAV_CMD_DO_SET_MODE, *hold).result == M.MAV_RESULT_ACCEPTED
    assert ep.commands_executed == n + 1
    assert c.heartbeat_of(1).custom_mode == PX4_LOITER
