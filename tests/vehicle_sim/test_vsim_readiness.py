"""Boot sequence, pre-arm state and arming refusals, with the delays measured on each
SITL (the profiles' VSIM_* defaults), over real UDP on 127.0.0.1."""

from __future__ import annotations

import pytest
from vsim_helpers import PX4_LOITER, M, Timeline, wait_for

pytestmark = pytest.mark.integration
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def test_ardupilot_boot_sequence_and_mode_dependent_prearm(start_sim):
    """ArduCopter SITL measured: origin (HOME_POSITION + GPS_GLOBAL_ORIGIN once) at ~20 s;
    the pre-arm bit (GCS.cpp update_sensor_status_flags) in STABILIZE at ~23.6 s, in
    GUIDED only with the position estimate (AP_Arming_Copter::mandatory_gps_checks, "Need
    Position Estimate") at ~41.6 s; LOCAL_POSITION_NED from ~41.5 s; a refused arm is
    FAILED (handle_command_component_arm_disarm) with an "Arm: ..." text; "PreArm: ..."
    every 30 s (AP_Arming::update)."""
    sim = start_sim(profile="ardupilot", speedup=10.0, ready=False)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    for stream in (M.MAV_DATA_STREAM_EXTENDED_STATUS, M.MAV_DATA_STREAM_POSITION,
                   M.MAV_DATA_STREAM_EXTRA1):
        c.m.mav.request_data_stream_send(1, 1, stream, 4, 1)
    tl = Timeline(c)
    assert c.command(ARM, 1).result == M.MAV_RESULT_FAILED  # at ~0 s
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Arm: AHRS: Not healthy")
    home, t_home = tl.take("HOME_POSITION", 4.0)
    assert 19_900 <= home.time_usec / 1000 <= 20_200
    c.recv("GPS_GLOBAL_ORIGIN")
    _, t_ready = tl.take("SYS_STATUS", 3.0, lambda s: s.onboard_control_sensors_health & PREARM)
    assert 23_500 <= t_ready <= 25_300
    # GUIDED: the bit goes off again, arming is refused for want of a position estimate
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    tl.take("SYS_STATUS", 3.0, lambda s: not s.onboard_control_sensors_health & PREARM)
    assert c.command(ARM, 1).result == M.MAV_RESULT_FAILED
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Arm: Need Position Estimate")
    c.recv("STATUSTEXT", 3.0, cond=lambda s: s.text == "PreArm: Need Position Estimate")
    first_lp, _ = tl.take("LOCAL_POSITION_NED", 3.0)
    assert 41_400 <= first_lp.time_boot_ms <= 41_800
    _, t_gps = tl.take("SYS_STATUS", 3.0, lambda s: s.onboard_control_sensors_health & PREARM)
    assert 41_400 <= t_gps <= 43_500
    assert c.command(ARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_px4_boot_sequence_prearm_and_arming_refusals(start_sim):
    """PX4 SIH measured: AUTO.LOITER at boot, GPS_GLOBAL_ORIGIN at ~1.3 s, HOME_POSITION at
    ~2.3 s, GLOBAL_POSITION_INT from ~3.3 s, the pre-arm bit (streams/SYS_STATUS.hpp,
    health only) at ~6.5 s. A refused arm is TEMPORARILY_REJECTED with "Arming denied:
    Resolve system health failures first" (Commander::arm), also with the force magic
    21196 (external commands always run the checks)."""
    sim = start_sim(profile="px4", speedup=2.0, ready=False)
    c = start_sim.client(sim.ports()[0])
    hb = c.heartbeat_of(1)
    assert hb.custom_mode == PX4_LOITER
    origin = c.recv("GPS_GLOBAL_ORIGIN", 3.0)
    assert 1_250_000 <= origin.time_usec <= 1_400_000
    assert c.command(ARM, 1, 21196).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    c.recv("STATUSTEXT", cond=lambda s: s.text.startswith("Arming denied: Resolve system"))
    home = c.recv("HOME_POSITION", 3.0)
    assert 2_250_000 <= home.time_usec <= 2_400_000
    first_gpi = c.recv("GLOBAL_POSITION_INT", 3.0)
    assert 3_300 <= first_gpi.time_boot_ms <= 3_500
    assert not c.recv("SYS_STATUS", fresh=True).onboard_control_sensors_health & PREARM
    s = wait_for(c, lambda s: s.onboard_control_sensors_health & PREARM, "ready", 4.0,
                 "SYS_STATUS")
    assert s.onboard_control_sensors_present & PREARM == 0  # PX4: health only
    att = c.recv("ATTITUDE", fresh=True)
    assert 6_500 <= att.time_boot_ms <= 8_200
    # POSCTL needs RC (modeCheck.cpp): the mode change is accepted disarmed
    # (UserModeIntention::change), arming in it is not, and the pre-arm bit goes off
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == M.MAV_RESULT_ACCEPTED
    wait_for(c, lambda s: not s.onboard_control_sensors_health & PREARM, "POSCTL", 3.0,
             "SYS_STATUS")
    assert c.command(ARM, 1).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # Hold is armable
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == M.MAV_RESULT_ACCEPTED
    assert c.command(ARM, 1).result == M.MAV_RESULT_ACCEPTED
    c.recv("STATUSTEXT", cond=lambda s: s.text == "Armed by external command")
