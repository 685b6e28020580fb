"""Bad input: 10,000 random, truncated and corrupted datagrams, and random valid messages."""

import random
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vsim_helpers import M

from vehicle_sim.transport import decode_datagram

pytestmark = pytest.mark.integration
N = 10_000
HANDLED = [mavlink.MAVLink_command_long_message, mavlink.MAVLink_command_int_message,
           mavlink.MAVLink_set_position_target_local_ned_message,
           mavlink.MAVLink_set_position_target_global_int_message,
           mavlink.MAVLink_param_set_message, mavlink.MAVLink_param_request_read_message,
           mavlink.MAVLink_set_mode_message, mavlink.MAVLink_heartbeat_message,
           mavlink.MAVLink_timesync_message, mavlink.MAVLink_mission_request_list_message]
COMMANDS = [400, 22, 21, 20, 176, 511, 512, 510, 520, 31000]


class _Buf:
    def __init__(self):
        self.out = b""

    def write(self, b):
        self.out = bytes(b)


def valid_packets(rng: random.Random) -> list[bytes]:
    """Well-formed messages of the handled types with random field values, for system 1."""
    buf = _Buf()
    mav = mavlink.MAVLink(buf, srcSystem=254, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    mav.send(heartbeat)
    template = bytearray(buf.out)
    out = []
    for _ in range(200):
        cls = rng.choice(HANDLED)
        payload = bytes(rng.getrandbits(8) for _ in range(cls.unpacker.size))
        try:
            msg = cls.unpacker.unpack(payload)
            m = cls(*_fields(cls, msg))
        except Exception:  # noqa: BLE001 - e.g. undecodable strings; skip this one
            continue
        if hasattr(m, "target_system"):
            m.target_system, m.target_component = 1, rng.choice([0, 1, 100])
        if hasattr(m, "command"):
            m.command = rng.choice(COMMANDS)
        try:
            mav.send(m)
        except Exception:  # noqa: BLE001
            continue
        out.append(buf.out)
    assert template
    return out


def _fields(cls, values):
    """Unpacked wire-order values to constructor order (pymavlink orders fields by size)."""
    by_wire = dict(zip(cls.ordered_fieldnames, values, strict=False))
    out = []
    for name in cls.fieldnames:
        v = by_wire.get(name, 0)
        if isinstance(v, bytes):
            v = v.split(b"\0", 1)[0].decode("ascii", errors="ignore").encode()
        out.append(v)
    return out


def corpus(rng: random.Random) -> tuple[list[bytes], int]:
    """N datagrams, and how many of them are malformed."""
    good = valid_packets(rng)
    data, bad = [], 0
    for k in range(N):
        kind = k % 4
        if kind == 0:
            d = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
        elif kind == 1:
            p = rng.choice(good)
            d = p[: rng.randint(0, len(p) - 1)]
        elif kind == 2:
            p = bytearray(rng.choice(good))
            p[rng.randrange(len(p))] ^= 1 << rng.randrange(8)
            d = bytes(p)
        else:
            d = rng.choice(good)
        data.append(d)
        bad += decode_datagram(d)[1]
    return data, bad


def test_random_and_truncated_datagrams_neither_crash_nor_silence_the_vehicle(start_sim):
    data, expected_bad = corpus(random.Random(5))
    assert expected_bad >= N // 2
    sim = start_sim(profile="px4", speedup=5.0)
    port = sim.ports()[0]
    c = start_sim.client(port)
    c.heartbeat_of(1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k in range(0, N, 100):
            for d in data[k:k + 100]:
                s.sendto(d, ("127.0.0.1", port))
            # barrier: once this answer arrives the batch before it has been read
            c.m.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
            c.recv("PARAM_VALUE", cond=lambda p: p.param_id == "COM_OF_LOSS_T")
    link = sim.running.links[0]
    assert sim.alive
    assert link.malformed == expected_bad
    hb = c.heartbeat_of(1)
    assert hb.type == M.MAV_TYPE_QUADROTOR
    status = c.recv("SYS_STATUS", fresh=True)
    assert status.errors_comm == expected_bad
    assert link.handler_errors == 0 and sim.running.endpoints[0].telemetry_errors == 0
