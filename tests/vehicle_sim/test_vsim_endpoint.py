"""The MAVLink endpoint over real UDP sockets on 127.0.0.1, with pymavlink as the client."""

import pytest
from vsim_helpers import M

pytestmark = pytest.mark.integration


def test_heartbeat_and_telemetry_streams(start_sim):
    sim = start_sim(profile="px4", speedup=10.0)
    c = start_sim.client(sim.ports()[0])
    hb = c.heartbeat_of(1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == (4 << 16 | 3 << 24)  # AUTO.LOITER
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    for name in ("SYS_STATUS", "BATTERY_STATUS", "ATTITUDE", "LOCAL_POSITION_NED",
                 "GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE", "HOME_POSITION",
                 "POSITION_TARGET_LOCAL_NED"):
        c.recv(name, timeout=3.0)
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = c.recv("AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_set_message_interval_follows_simulated_time(start_sim):
    sim = start_sim(speedup=10.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.drain()
    first = c.recv("ATTITUDE")
    stamps = [c.recv("ATTITUDE").time_boot_ms for _ in range(4)]
    gaps = [b - a for a, b in zip([first.time_boot_ms] + stamps, stamps, strict=False)]
    assert all(480 <= g <= 520 for g in gaps), gaps  # 2 Hz of simulated time
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, -1)
    # PX4 MavlinkReceiver::set_message_interval: HEARTBEAT's rate is fixed, FAILED
    assert ack.result == M.MAV_RESULT_FAILED
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.drain()
    c.heartbeat_of(1)
    c.heartbeat_of(1)
    assert c.m.recv_match(type="ATTITUDE", blocking=False) is None


def test_unknown_command_is_unsupported_and_other_systems_are_ignored(start_sim):
    sim = start_sim(speedup=10.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    assert c.command(31999).result == M.MAV_RESULT_UNSUPPORTED
    c.m.mav.command_long_send(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    with pytest.raises(AssertionError):
        c.recv("COMMAND_ACK", timeout=0.5)
    assert not c.heartbeat_of(1).base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_parameters_list_read_set(start_sim):
    sim = start_sim(profile="px4", speedup=10.0)
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    c.m.mav.param_request_list_send(1, 1)
    first = c.recv("PARAM_VALUE")
    names = {first.param_id}
    for _ in range(first.param_count - 1):
        names.add(c.recv("PARAM_VALUE").param_id)
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "GF_ACTION", "MIS_TAKEOFF_ALT"} <= names
    c.m.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    assert c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OF_LOSS_T").param_value == 1.0
    c.m.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32)
    v = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OF_LOSS_T")
    assert v.param_value == 2.5
    c.m.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 1e6, M.MAV_PARAM_TYPE_REAL32)  # out of range
    v = c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OF_LOSS_T")
    assert v.param_value == 2.5
    assert sim.running.vehicles[0].autopilot.params["COM_OF_LOSS_T"] == 2.5


def test_two_vehicles_share_one_port_and_only_the_target_answers(start_sim):
    sim = start_sim(profile="px4", count=2, shared=True, speedup=10.0)
    assert len(sim.ports()) == 1
    c = start_sim.client(sim.ports()[0])
    c.heartbeat_of(1)
    c.heartbeat_of(2)
    ack = c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=2)
    assert ack.get_srcSystem() == 2 and ack.result == M.MAV_RESULT_ACCEPTED
    assert c.heartbeat_of(2).base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert not c.heartbeat_of(1).base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
