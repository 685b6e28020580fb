"""VehicleLink without sockets: telemetry, components, detections, malformed input, tlog."""

from __future__ import annotations

import asyncio
import random
import shutil
import subprocess
import sys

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


def captured(index: int):
    """A photo: CAMERA_IMAGE_CAPTURED, which says an image was taken, nothing more."""
    return M.MAVLink_camera_image_captured_message(
        1000 + index, 0, 0, 473977420, 85455940, 488000, 0, [1, 0, 0, 0], index, 1,
        f"photo_{index:04d}.jpg".encode())


def tracking(lat_e7: int, lon_e7: int, status: int = M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE):
    nan = float("nan")
    return M.MAVLink_camera_tracking_geo_status_message(status, lat_e7, lon_e7, 489.5, 0.5,
                                                        0.5, 0, 0, 0, nan, 12.0, nan, nan, 0)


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


def test_detections_are_tracking_reports_from_other_components_and_photos_are_not():
    async def main():
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=1, clock=ManualClock())
        conn.receive(frame(M.MAVLink_heartbeat_message(M.MAV_TYPE_CAMERA,
                                                       M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3),
                           comp=100))
        conn.receive(frame(tracking(473977420, 85455940), comp=100))
        conn.receive(frame(tracking(473977500, 85456000), comp=191))  # a companion computer
        conn.receive(frame(tracking(0, 0, status=0), comp=100))  # IDLE: tracking nothing
        conn.receive(frame(tracking(0, 0), comp=100))  # ACTIVE without a position
        for k in range(5):  # an interval camera's photos
            conn.receive(frame(captured(k), comp=100))
        conn.receive(frame(tracking(473977420, 85455940), comp=1))  # not from the autopilot
        got = []
        while not link.detections.empty():
            got.append(link.detections.get_nowait())
        assert [(round(d.lat_deg, 7), d.component) for d in got] == [(47.397742, 100),
                                                                      (47.3977500, 191)]
        assert got[0].alt_amsl_m == 489.5 and got[0].h_acc_m == 0.5
        d = link.detector
        assert (d.reports, d.idle, d.rejected, d.photos) == (2, 1, 1, 5)
        assert link.components == {100: (M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID)}
        link.close()

    asyncio.run(main())


def test_a_companions_heartbeat_does_not_set_the_vehicles_mode_or_armed_state():
    """A companion computer on the vehicle's own sysid (component 191) sends HEARTBEAT
    with its own type and base_mode; only the autopilot's (component 1) is the vehicle's."""
    async def main():
        conn = FakeConn()
        clock = ManualClock(1.0)
        link = VehicleLink(conn=conn, sysid=1, clock=clock)
        armed = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        conn.receive(frame(M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, armed, 6 << 16, 4, 3)))
        clock.advance(0.5)
        for comp, mav_type in ((191, M.MAV_TYPE_ONBOARD_CONTROLLER), (236, M.MAV_TYPE_ODID)):
            conn.receive(frame(M.MAVLink_heartbeat_message(
                mav_type, M.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3), comp=comp))
        s = link.state
        assert s.armed and s.custom_mode == 6 << 16 and s.heartbeat_t_s == 1.0
        assert s.vehicle_type == M.MAV_TYPE_QUADROTOR and s.autopilot == M.MAV_AUTOPILOT_PX4
        assert set(link.components) == {191, 236}
        link.close()

    asyncio.run(main())


def test_home_and_the_ekf_origin_are_kept_apart():
    """LOCAL_POSITION_NED is relative to the EKF origin; home (set at arming) is elsewhere
    in that frame, so the altitude above home is home_z - z, not -z."""
    async def main():
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=1, clock=ManualClock(1.0))
        conn.receive(frame(M.MAVLink_gps_global_origin_message(473977420, 85455940, 489825)))
        conn.receive(frame(M.MAVLink_home_position_message(
            473977420, 85455940, 490495, 0.0, 0.0, -0.67, [1, 0, 0, 0], 0, 0, 0)))
        conn.receive(frame(M.MAVLink_local_position_ned_message(5, 3.0, 4.0, -10.67, 0, 0, 0)))
        s = link.state
        assert s.home_ned_m[:2] == (0.0, 0.0) and abs(s.home_ned_m[2] + 0.67) < 1e-6
        assert s.home_wgs84[2] == 490.495
        assert abs(s.alt_above_home_m - 10.0) < 1e-6
        nan = float("nan")  # an autopilot that cannot place home: from the two WGS84 points
        conn.receive(frame(M.MAVLink_home_position_message(
            473977420, 85455940, 490495, nan, nan, nan, [1, 0, 0, 0], 0, 0, 0)))
        s = link.state
        assert s.home_ned_m is None and abs(s.home_local_m[2] - (-0.67)) < 1e-6
        assert abs(s.alt_above_home_m - 10.0) < 1e-6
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
