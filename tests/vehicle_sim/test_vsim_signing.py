"""vehicle-sim with a signing key behaves like PX4 with signing on: only correctly signed
commands and setpoints are acted on; unsigned HEARTBEAT is presence only. The ground
station here is pymavlink's own ``mavutil`` with ``setup_signing``, talking over real UDP
on 127.0.0.1 to a real ``vehicle-sim`` process."""

from __future__ import annotations

import re
import secrets

import pytest
from vsim_helpers import POS_ONLY, PX4_OFFBOARD, READY_ARGS, Client, M, free_udp_ports, sim_process

from vehicle_sim.cli import main

ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize("content", [secrets.token_hex(16), secrets.token_bytes(32),
                                     "g" * 64, "00" * 32, None])
def test_a_bad_key_file_is_one_line_exit_2_and_never_shows_the_key(tmp_path, capsys, content):
    path = tmp_path / "fleet.key"
    if content is not None:
        path.write_bytes(content.encode() if isinstance(content, str) else content)
    assert main(["--signing-key-file", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vehicle-sim: error: --signing-key-file: ")
    assert "expected" in err or "not found" in err
    if isinstance(content, str) and len(content) > 8:
        assert content[:12] not in err
    assert "Traceback" not in err


def signed_client(port: int, key: bytes) -> Client:
    c = Client(port)  # its first hello is unsigned: presence only
    c.m.setup_signing(key, sign_outgoing=True)
    return c


def setpoint(c: Client) -> None:
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY,
                                               3.0, 4.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0)


def offboard_after_streaming(streamers: list[Client], asker: Client) -> int:
    """``streamers`` send setpoints at 10 Hz for 1.6 s (wall); after 1.3 s ``asker`` asks
    for OFFBOARD, which an armed PX4 grants only on a setpoint it accepted within
    COM_OF_LOSS_T (offboardCheck.cpp)."""
    import select

    from vehicle_sim.clock import wall_seconds

    t0 = wall_seconds()
    asked = False
    while (t := wall_seconds() - t0) < 1.6:
        for c in streamers:
            setpoint(c)
        if t > 1.3 and not asked:
            asker.m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            asked = True
        select.select([asker.m.port], [], [], 0.1)
        asker._pump()
    return asker.recv("COMMAND_ACK", 3.0, cond=lambda a: a.command == M.MAV_CMD_DO_SET_MODE).result


def no_ack(c: Client, wall_s: float = 1.0) -> bool:
    try:
        c.recv("COMMAND_ACK", wall_s)
    except AssertionError:
        return True
    return False


def stop(proc) -> str:
    proc.terminate()
    out, _ = proc.communicate(timeout=10)
    return out


@pytest.mark.integration
def test_pymavlink_with_the_key_commands_it_and_without_or_with_another_is_ignored(tmp_path):
    key = secrets.token_bytes(32)
    key_path = tmp_path / "fleet.key"
    key_path.write_text(key.hex() + "\n")
    port = free_udp_ports(1)
    args = ("--connect", f"udpin:127.0.0.1:{port}", "--speedup", "2",
            "--signing-key-file", str(key_path), *READY_ARGS)
    proc = sim_process(*args)
    clients: list[Client] = []
    try:
        ready = proc.stdout.readline()
        assert "signed (key id " in ready and key.hex() not in ready
        # no key: its unsigned HEARTBEAT is accepted (it is answered with telemetry) ...
        bare = Client(port)
        clients.append(bare)
        assert not bare.connect(1).base_mode & ARMED
        # ... but its commands are not: no ACK, no arming
        bare.m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0,
                                     0)
        assert no_ack(bare)
        # another key: the same (the unsigned client sees every frame the vehicle sends)
        wrong = signed_client(port, secrets.token_bytes(32))
        clients.append(wrong)
        wrong.hello()
        wrong.m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                      0, 0)
        assert no_ack(bare)
        assert not bare.heartbeat_of(1).base_mode & ARMED
        # the right key: pymavlink checks the vehicle's signatures and its commands work
        right = signed_client(port, key)
        clients.append(right)
        right.connect(1)
        ack = right.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
        assert right.heartbeat_of(1).base_mode & ARMED
        # armed (disarmed, PX4 accepts every mode change: UserModeIntention::change),
        # setpoints without the key never count as an offboard signal: OFFBOARD is refused
        assert offboard_after_streaming([bare, wrong], right) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert bare.heartbeat_of(1).custom_mode != PX4_OFFBOARD
        # ... while the same stream signed with the key makes it grantable
        assert offboard_after_streaming([right], right) == M.MAV_RESULT_ACCEPTED
        assert bare.heartbeat_of(1).custom_mode == PX4_OFFBOARD
        summary = stop(proc)
        # a restarted simulator signs with later timestamps: the same client still trusts it
        proc = sim_process(*args)
        assert "signed" in proc.stdout.readline()
        right.hello()
        assert right.heartbeat_of(1, timeout=5.0).get_signed()
        assert right.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == \
            M.MAV_RESULT_ACCEPTED
        stop(proc)
    finally:
        for c in clients:
            c.close()
        if proc.poll() is None:
            proc.kill()
    counts = {k: int(v) for v, k in re.findall(r"(\d+) (unsigned|wrongly signed|signed in|"
                                               r"rejected)", summary)}
    # the rejections were counted: at least the arm and 10 setpoints from each
    assert counts["unsigned"] >= 11 and counts["wrongly signed"] >= 11
    assert counts["rejected"] >= 22 and counts["signed in"] >= 15
    assert key.hex() not in summary


@pytest.mark.integration
@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_setup_signing_puts_a_key_on_the_ardupilot_profile_and_px4_ignores_it(tmp_path, profile):
    """ArduPilot takes SETUP_SIGNING on any link (GCS_Signing.cpp handle_setup_signing)
    and then refuses unsigned commands; PX4 at the tested commit has no handler."""
    key = secrets.token_bytes(32)
    port = free_udp_ports(1)
    proc = sim_process("--connect", f"udpin:127.0.0.1:{port}", "--profile", profile,
                       "--signing-store", str(tmp_path), *READY_ARGS)
    clients: list[Client] = []
    try:
        proc.stdout.readline()
        bare = Client(port)
        clients.append(bare)
        bare.connect(1)
        bare.m.mav.setup_signing_send(1, 1, key, 1 << 40)
        if profile == "px4":
            ack = bare.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
            assert ack.result == M.MAV_RESULT_ACCEPTED and not ack.get_signed()
            assert not (tmp_path / "sysid-1.key").exists()
            return
        bare.m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 1, 0,
                                     0, 0, 0, 0, 0)
        assert no_ack(bare)  # unsigned: refused
        right = signed_client(port, key)
        clients.append(right)
        right.connect(1)
        assert right.heartbeat_of(1, timeout=5.0).get_signed()  # it signs with the key now
        assert (tmp_path / "sysid-1.key").read_text().strip() == key.hex()
        ack = right.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
        # its timestamps go on from the initial timestamp given
        assert right.m.mav.signing.timestamp > 1 << 40
    finally:
        for c in clients:
            c.close()
        stop(proc)
