"""VehicleLink without sockets: telemetry, camera gap recovery, malformed input, tlog."""

from __future__ import annotations

import asyncio
import random
import shutil
import subprocess
import sys

from link_helpers import settle
from pymavlink import mavutil

from gcs.clock import ManualClock
from gcs.link.codec import Codec, M, decode_datagram
from gcs.link.connection import MavConnection
from gcs.link.tlog import TlogWriter
from gcs.link.vehicle import VehicleLink


class FakeConn(MavConnection):
    def __init__(self) -> None:
        super().__init__("udpin:127.0.0.1:0")
        self.frames: list[bytes] = []

    def send(self, frame: bytes) -> None:
        self.frames.append(frame)

    def sent(self):
        return [decode_datagram(f)[0][0] for f in self.frames]


def captured(index: int, target: int):
    return M.MAVLink_camera_image_captured_message(
        1000 + index, 0, 0, 473977420, 85455940, 488000, 0, [1, 0, 0, 0], index, 1,
        f"vsim:target={target}".encode())


def frame(msg, comp=1):
    return Codec(sysid=1, compid=comp).encode(msg)


def test_telemetry_becomes_a_typed_state():
    async def main():
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=1, clock=ManualClock(3.0))
        armed = M.MAV_MODE_FLAG_SAFETY_ARMED
        conn.receive(frame(M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, armed, 6 << 16, 4, 3)))
        conn.receive(frame(M.MAVLink_local_position_ned_message(10, 1.0, 2.0, -3.0, 0.5, 0, 0)))
        conn.receive(frame(M.MAVLink_global_position_int_message(
            10, 473977420, 85455940, 491000, 3000, 0, 0, 0, 0)))
        conn.receive(frame(M.MAVLink_sys_status_message(0, 0, 0, 0, 16000, 0, 87, 0, 0, 0, 0, 0,
                                                        0)))
        s = link.state
        assert s.armed and s.autopilot == M.MAV_AUTOPILOT_PX4 and s.custom_mode == 6 << 16
        assert s.pos_ned_m == (1.0, 2.0, -3.0) and s.vel_ned_mps == (0.5, 0.0, 0.0)
        assert abs(s.lat_deg - 47.397742) < 1e-9 and s.rel_alt_m == 3.0
        assert s.battery_fraction == 0.87 and s.battery_v == 16.0 and s.heartbeat_t_s == 3.0

    asyncio.run(main())


def test_a_missed_detection_is_requested_again_and_duplicates_are_dropped():
    async def main():
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=1, clock=ManualClock())
        conn.receive(frame(captured(0, 5), comp=100))
        conn.receive(frame(captured(2, 7), comp=100))  # index 1 was lost
        conn.receive(frame(M.MAVLink_camera_capture_status_message(0, 0, 0, 0, 0, 0, 3, 0),
                           comp=100))
        await settle()
        reqs = [m for m in conn.sent() if m.get_type() == "COMMAND_LONG"]
        assert len(reqs) == 1
        r = reqs[0]
        assert r.command == M.MAV_CMD_REQUEST_MESSAGE and r.target_component == 100
        assert (r.param1, r.param2) == (M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED, 1)
        conn.receive(frame(captured(1, 9), comp=100))
        conn.receive(frame(captured(1, 9), comp=100))  # re-sent twice
        got = []
        while not link.detections.empty():
            got.append(link.detections.get_nowait())
        assert [d.index for d in got] == [0, 2, 1]
        assert [d.label for d in got] == ["vsim:target=5", "vsim:target=7", "vsim:target=9"]
        assert link.camera.duplicates == 1 and link.camera.recovered == 1
        assert link.camera.missing() == []
        link.close()

    asyncio.run(main())


def test_malformed_input_is_dropped_and_counted_never_raised():
    async def main():
        conn = FakeConn()
        VehicleLink(conn=conn, sysid=1, clock=ManualClock())
        good = frame(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
        bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
        noise = random.Random(7).randbytes(300)  # seeded: the same junk every run
        for junk in (b"", b"\xfd", b"hello world", bad_crc, good[:7], noise):
            conn.receive(junk)
        conn.receive(frame(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)))
        c = conn.counters
        assert c.datagrams == 7 and c.malformed >= 5 and c.handler_errors == 0
        other = Codec(sysid=9).encode(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
        conn.receive(other)
        assert c.unrouted == 1

    asyncio.run(main())


def test_tlog_holds_every_frame_both_ways_and_pymavlink_reads_it(tmp_path):
    async def main():
        clock = ManualClock(0.0)
        tlog = TlogWriter(tmp_path / "v1.tlog", now=clock.now, epoch_s=1_700_000_000.0)
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=1, clock=clock, tlog=tlog)
        for k in range(20):
            clock.set(k * 0.1)
            link.send_setpoint((k, 0, -2.6), (1, 0, 0), (0, 0, 0))
            conn.receive(frame(M.MAVLink_local_position_ned_message(k, k, 0, -2.6, 1, 0, 0)))
        tlog.close()
        return tlog.frames

    assert asyncio.run(main()) == 40
    m = mavutil.mavlink_connection(str(tmp_path / "v1.tlog"))
    kinds, stamps = [], []
    while (msg := m.recv_match()) is not None:
        kinds.append(msg.get_type())
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            stamps.append(m.timestamp)
            assert msg.type_mask == M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    assert kinds.count("SET_POSITION_TARGET_LOCAL_NED") == 20
    assert kinds.count("LOCAL_POSITION_NED") == 20
    assert abs(stamps[1] - stamps[0] - 0.1) < 1e-6 and abs(stamps[0] - 1_700_000_000.0) < 1e-6
    dump = shutil.which("mavlogdump.py")
    if dump is None:
        dump_cmd = [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    else:
        dump_cmd = [sys.executable, dump]
    out = subprocess.run([*dump_cmd, "--types", "LOCAL_POSITION_NED", str(tmp_path / "v1.tlog")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("LOCAL_POSITION_NED") == 20
