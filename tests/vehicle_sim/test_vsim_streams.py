"""Per-channel telemetry streams, ArduPilot's and PX4's, over real UDP sockets on
127.0.0.1 (pymavlink clients, scaled clock). The rules and their firmware sources are in
``vehicle_sim/streams.py``."""

from __future__ import annotations

import collections

import pytest
from vsim_helpers import Client, M, free_udp_ports

from vehicle_sim.clock import ScaledClock
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import VehicleConfig

pytestmark = pytest.mark.integration
ACCEPTED, DENIED, FAILED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
ATT, GPI, LPN = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)


def interval_of(c: Client, msg_id: int, expect: int = ACCEPTED) -> int:
    """GET_MESSAGE_INTERVAL: the MESSAGE_INTERVAL answer's interval_us."""
    c.box.pop("MESSAGE_INTERVAL", None)
    assert c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id).result == expect
    return c.recv("MESSAGE_INTERVAL", cond=lambda m: m.message_id == msg_id).interval_us


def rate_hz(msgs: list, mtype: str) -> float:
    """Messages of ``mtype`` per simulated second, from their time_boot_ms."""
    t = [m.time_boot_ms for m in msgs if m.get_type() == mtype]
    assert len(t) >= 3, (mtype, len(t))
    return (len(t) - 1) / ((t[-1] - t[0]) / 1000.0)


def test_ardupilot_sends_only_heartbeat_and_timesync_until_asked_and_texts_only_when_active():
    """ArduCopter: every MAV<n>_ stream rate 0 (GCS_MAVLink_Parameters.cpp), a TIMESYNC
    request every 10 s (GCS_Common.cpp send_timesync), HOME_POSITION and GPS_GLOBAL_ORIGIN
    once when home is set (AP_AHRS::set_home), and STATUSTEXT only to a channel that has
    received something (GCS::statustext_send_channel_mask)."""
    port = free_udp_ports(1)
    listener = Client(port, listen=True, hello=False)
    cfg = SimConfig(vehicles=[VehicleConfig(sysid=1, profile="ardupilot")],
                    conns=[ConnSpec(mode="udpout", host="127.0.0.1", port=port)])
    sim = SimThread(cfg, ScaledClock(20.0))
    try:
        msgs = listener.collect(1.45)  # about 29 s of simulated time
        types = collections.Counter(m.get_type() for m in msgs)
        assert set(types) == {"HEARTBEAT", "TIMESYNC", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"}
        assert types["HEARTBEAT"] >= 26
        assert types["TIMESYNC"] == 2 and all(m.tc1 == 0 for m in msgs
                                              if m.get_type() == "TIMESYNC")
        assert types["HOME_POSITION"] == 1 and types["GPS_GLOBAL_ORIGIN"] == 1
        ap = sim.running.vehicles[0].autopilot
        assert (6, "EKF3 IMU0 origin set") in ap.statustexts  # posted, but not sent
        listener.hello()  # the link is active from now on
        text = listener.recv("STATUSTEXT", timeout=2.0)
        assert text.text == "EKF3 IMU0 is using GPS"  # posted at 41.5 s
    finally:
        listener.close()
        sim.stop()


def test_ardupilot_stream_commands(start_sim):
    sim = start_sim(profile="ardupilot", speedup=10.0, ready=False)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    # REQUEST_MESSAGE (handle_command_request_message): known id ACCEPTED even when there
    # is nothing to send (home is set at 20 s); an unknown id FAILED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == ACCEPTED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == FAILED
    # SET_MESSAGE_INTERVAL: param3 DENIED, unknown DENIED, negative other than -1 DENIED,
    # faster than cap_message_interval DENIED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ATT, 100_000, 1).result == DENIED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000).result == DENIED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ATT, -2).result == DENIED
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ATT, 2000).result == DENIED
    # 0 is the default: off on Copter; GET_MESSAGE_INTERVAL says -1
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ATT, 0).result == ACCEPTED
    assert interval_of(c, ATT) == -1
    assert interval_of(c, 9999, FAILED) == 0
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, ATT, 200_000).result == ACCEPTED
    assert interval_of(c, ATT) == 200_000
    assert rate_hz(c.collect(0.6), "ATTITUDE") == pytest.approx(5.0, rel=0.1)
    # REQUEST_DATA_STREAM (GCS_Param.cpp): POSITION at 4 Hz; LOCAL_POSITION_NED stays
    # silent until the EKF uses GPS (41.5 s); a 0 interval is now the group's rate
    c.m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 1)
    msgs = c.collect(0.6)
    assert rate_hz(msgs, "GLOBAL_POSITION_INT") == pytest.approx(4.0, rel=0.1)
    assert not any(m.get_type() == "LOCAL_POSITION_NED" for m in msgs)
    assert sim.running.vehicles[0].autopilot.params["MAV1_POSITION"] == 4
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, GPI, 0).result == ACCEPTED
    assert interval_of(c, GPI) == 250_000
    # MAV_DATA_STREAM_ALL: every group, but EXTENDED_SYS_STATE and HOME_POSITION are in
    # none; start_stop 0 stops them all
    c.m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 5, 1)
    types = {m.get_type() for m in c.collect(0.6)}
    assert {"SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME",
            "BATTERY_STATUS", "EKF_STATUS_REPORT"} <= types
    assert not types & {"EXTENDED_SYS_STATE", "HOME_POSITION", "POSITION_TARGET_LOCAL_NED"}
    c.m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)
    c.collect(0.1)
    types = {m.get_type() for m in c.collect(0.6)}
    assert types <= {"HEARTBEAT", "TIMESYNC", "STATUSTEXT", "HOME_POSITION",
                     "GPS_GLOBAL_ORIGIN"}, types
    # EXTENDED_SYS_STATE only by its own interval
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                     500_000).result == ACCEPTED
    c.recv("EXTENDED_SYS_STATE", timeout=1.0)


def test_ardupilot_system_time_is_launch_time_plus_simulated_time(start_sim):
    sim = start_sim(profile="ardupilot", speedup=10.0, unix_start_s=1_700_000_000.0)
    c = start_sim.client(sim.ports()[0])
    assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYSTEM_TIME,
                     500_000).result == ACCEPTED
    st = c.recv("SYSTEM_TIME")
    assert st.time_unix_usec - st.time_boot_ms * 1000 == pytest.approx(1.7e15, abs=2000)


def test_px4_normal_mode_default_rates(start_sim):
    """Mavlink::configure_streams_to_default, MAVLINK_MODE_NORMAL."""
    sim = start_sim(profile="px4", speedup=5.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    msgs = c.collect(2.5)  # about 12 s of simulated time
    expected = {"ATTITUDE": 15.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 5.0,
                "LOCAL_POSITION_NED": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0,
                "POSITION_TARGET_LOCAL_NED": 1.5}
    for mtype, hz in expected.items():
        n = sum(m.get_type() == mtype for m in msgs)
        assert n == pytest.approx(hz * 12.5, abs=hz * 1.5 + 1.5), (mtype, n)
    for mtype in ("BATTERY_STATUS", "HOME_POSITION"):  # 0.5 Hz
        assert 5 <= sum(m.get_type() == mtype for m in msgs) <= 8
    assert not any(m.get_type() in ("SYSTEM_TIME", "TIMESYNC") for m in msgs)


def test_px4_stream_commands(start_sim):
    """MavlinkReceiver::set_message_interval, get_message_interval,
    handle_request_message_command."""
    sim = start_sim(profile="px4", speedup=5.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    cmd = M.MAV_CMD_SET_MESSAGE_INTERVAL
    assert c.command(cmd, M.MAVLINK_MSG_ID_HEARTBEAT, 100_000).result == FAILED
    assert c.command(cmd, ATT, 100_000, 1).result == FAILED  # param3
    assert c.command(cmd, ATT, 100_000, 0, 2).result == FAILED  # param4
    assert c.command(cmd, ATT, 100_000, 0, 0, 0, 0, 1).result == FAILED  # param7
    assert c.command(cmd, 9999, 100_000).result == FAILED
    assert c.command(cmd, ATT, -1).result == ACCEPTED
    assert interval_of(c, ATT) == -1
    assert c.command(cmd, ATT, 0).result == ACCEPTED  # back to normal mode's 15 Hz
    assert interval_of(c, ATT) == pytest.approx(66_667, abs=1)
    sys_time = M.MAVLINK_MSG_ID_SYSTEM_TIME
    assert c.command(cmd, sys_time, 0).result == ACCEPTED  # not in normal mode: off
    assert interval_of(c, sys_time) == -1
    assert c.command(cmd, LPN, 50_000).result == ACCEPTED
    assert rate_hz(c.collect(0.6), "LOCAL_POSITION_NED") == pytest.approx(20.0, rel=0.1)
    req = M.MAV_CMD_REQUEST_MESSAGE
    assert c.command(req, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN).result == ACCEPTED
    c.recv("GPS_GLOBAL_ORIGIN")
    assert c.command(req, 9999).result == DENIED


def test_px4_requests_before_home_and_origin_are_denied(start_sim):
    sim = start_sim(profile="px4", speedup=1.0, ready=False,
                    params={"VSIM_EKF_ORIG_S": 30.0, "VSIM_HOME_S": 30.0})
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    req = M.MAV_CMD_REQUEST_MESSAGE
    assert c.command(req, M.MAVLINK_MSG_ID_HOME_POSITION).result == DENIED
    assert c.command(req, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN).result == DENIED


def test_px4_onboard_mode_rates_and_system_time(start_sim):
    sim = start_sim(profile="px4", speedup=5.0, mavlink_mode="onboard",
                    unix_start_s=1_700_000_000.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    msgs = c.collect(1.0)
    assert rate_hz(msgs, "LOCAL_POSITION_NED") == pytest.approx(30.0, rel=0.05)
    assert rate_hz(msgs, "GLOBAL_POSITION_INT") == pytest.approx(50.0, rel=0.05)
    t = [m.time_boot_ms for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    n = sum(m.get_type() == "SYS_STATUS" for m in msgs)
    assert n == pytest.approx(5.0 * (t[-1] - t[0]) / 1000.0, abs=1.5)
    st = [m for m in msgs if m.get_type() == "SYSTEM_TIME"]
    assert 4 <= len(st) <= 6
    assert st[0].time_unix_usec - st[0].time_boot_ms * 1000 == pytest.approx(1.7e15, abs=2000)
    assert interval_of(c, LPN) == pytest.approx(33_333, abs=1)
