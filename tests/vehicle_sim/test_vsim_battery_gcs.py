"""Battery reporting and which heartbeats count as the ground station, over real UDP."""

from __future__ import annotations

import pytest
from vsim_helpers import PX4_LAND, Client, M, arm_and_takeoff_px4, stream_for, wait_for

from vehicle_sim.clock import ScaledClock
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import VehicleConfig

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("monitor, remaining, current", [(4, 100, 0), (3, -1, -1)])
def test_ardupilot_battery_remaining_is_unknown_without_a_current_sensor(start_sim, monitor,
                                                                        remaining, current):
    """GCS_Common.cpp send_sys_status: battery_remaining_pct is -1 when
    AP_BattMonitor_Backend::capacity_remaining_pct fails (no current sensor:
    BATT_MONITOR 3), and current_battery -1 without a current."""
    sim = start_sim(profile="ardupilot", speedup=5.0, params={"BATT_MONITOR": monitor})
    c = start_sim.client(sim.ports()[0])
    c.m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
    s = c.recv("SYS_STATUS", timeout=3.0)
    assert (s.battery_remaining, s.current_battery) == (remaining, current)
    assert 16_000 <= s.voltage_battery <= 16_800  # 4 cells, full


def gcs_client(port: int, sysid: int) -> Client:
    return Client(port, sysid=sysid)


def test_ardupilot_counts_only_heartbeats_from_mav_gcs_sysid():
    """GCS_MAVLINK::handle_heartbeat: a HEARTBEAT (of any type) whose sysid is
    MAV_GCS_SYSID is the GCS's; Copter::failsafe_gcs_check fires FS_GCS_ENABLE after
    FS_GCS_TIMEOUT without one, once one was seen. Vehicle 1 (MAV_GCS_SYSID 255) hears
    255, then only 254: RTL. Vehicle 2 (MAV_GCS_SYSID 254) hears the same: no failsafe."""
    params = {"VSIM_EKF_ORIG_S": 0.0, "VSIM_HOME_S": 0.0, "VSIM_EKF_GPS_S": 0.0,
              "VSIM_PREARM_S": 0.0, "FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0}
    vehicles = [VehicleConfig(sysid=1, profile="ardupilot", params=params),
                VehicleConfig(sysid=2, profile="ardupilot", start_xy_m=(5.0, 0.0),
                              params={**params, "MAV_GCS_SYSID": 254})]
    cfg = SimConfig(vehicles=vehicles, conns=[ConnSpec(mode="udpin", host="127.0.0.1",
                                                       port=0)])
    sim = SimThread(cfg, ScaledClock(5.0))
    port = sim.ports()[0]
    gcs, other = gcs_client(port, 255), None
    try:
        for sysid in (1, 2):
            gcs.heartbeat_of(sysid)
            assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4, target=sysid).result == 0
            assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=sysid).result == 0
            assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 3.0,
                               target=sysid).result == 0
        # from now on only sysid 254 sends heartbeats (a GCS-type one, at 2 Hz)
        other = gcs_client(port, 254)
        stream_for(other, 5.0 / 5.0, 2 * 5.0, other.hello)
        gcs._pump()  # the heartbeats the vehicles sent while 254 was still talking
        last = {h.get_srcSystem(): h for h in gcs.box["HEARTBEAT"] if h.get_srcComponent() == 1}
        assert last[1].custom_mode == 6  # RTL
        assert last[2].custom_mode == 4  # still GUIDED
        assert any("GCS" in text for _, text in sim.running.vehicles[0].autopilot.statustexts)
    finally:
        gcs.close()
        if other is not None:
            other.close()
        sim.stop()


def test_ardupilot_gcs_failsafe_needs_a_gcs_heartbeat_first(start_sim):
    """Copter::failsafe_gcs_check: no failsafe when no GCS heartbeat was ever seen."""
    sim = start_sim(profile="ardupilot", speedup=5.0,
                    params={"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0, "MAV_GCS_SYSID": 200})
    c = start_sim.client(sim.ports()[0])
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 3.0).result == 0
    stream_for(c, 5.0 / 5.0, 10.0, c.hello)
    assert c.heartbeat_of(1).custom_mode == 4


def test_px4_counts_a_gcs_type_heartbeat_from_any_sysid(start_sim):
    """MavlinkReceiver::handle_message_heartbeat: type MAV_TYPE_GCS from any system is the
    GCS; NAV_DLL_ACT 3 lands after COM_DL_LOSS_T without one (COM_FAIL_ACT_T 0 here)."""
    sim = start_sim(profile="px4", speedup=5.0,
                    params={"NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 5.0, "COM_FAIL_ACT_T": 0.0})
    port = sim.ports()[0]
    c = start_sim.client(port)
    odd = start_sim.client(port, sysid=42, compid=7)
    arm_and_takeoff_px4(c)
    stream_for(odd, 8.0 / 5.0, 2 * 5.0, odd.hello)  # only system 42 for 8 s
    assert c.heartbeat_of(1).custom_mode != PX4_LAND
    wait_for(c, lambda h: h.custom_mode == PX4_LAND, "land", 3.0)  # silence: 5 s later
