"""Property-based fuzzing of the ground side's MAVLink input path (hypothesis), no sockets.

Datagrams go in where the transport delivers them (``MavConnection.receive``): decoding,
routing by source system, then ``VehicleLink.handle`` (telemetry, COMMAND_ACK,
detections). Frames are built with pymavlink's own MAVLink 2 encoder. Checked: nothing
raises (no handler errors either), malformed datagrams and messages with impossible
values are counted and dropped, the typed vehicle state only ever holds finite, plausible
numbers, messages from the system's other components never change the vehicle's state,
photos never become detections, and messages from or for other systems change nothing.
``tests/link/test_vehicle_link.py`` has the hand-written cases; examples here are bounded
and derandomized, so the file runs in seconds and the same way every time.
"""

from __future__ import annotations

import asyncio
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from link_helpers import settle

from gcs.clock import ManualClock
from gcs.link.codec import M, decode_datagram
from gcs.link.connection import MavConnection
from gcs.link.telemetry import MAX_POS_M, MAX_VEL_MPS
from gcs.link.vehicle import VehicleLink

FUZZ = settings(max_examples=80, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
SYSID = 1


class FakeConn(MavConnection):
    """A connection without a transport that keeps what the ground sends."""

    def __init__(self) -> None:
        super().__init__("udpin:127.0.0.1:0")
        self.frames: list[bytes] = []

    def send(self, frame: bytes) -> None:
        super().send(frame)
        self.frames.append(frame)


class _Out:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, b: bytes) -> None:
        self.frames.append(bytes(b))


def encode(msg, sysid: int = SYSID, compid: int = 1) -> bytes:
    out = _Out()
    M.MAVLink(out, srcSystem=sysid, srcComponent=compid).send(msg)
    return out.frames[-1]


def run(body) -> None:
    """``body(conn, link)`` inside an event loop (camera recovery starts tasks)."""
    async def main() -> None:
        conn = FakeConn()
        link = VehicleLink(conn=conn, sysid=SYSID, clock=ManualClock(1.0))
        try:
            await body(conn, link)
        finally:
            link.close()
            await settle()

    asyncio.run(main())


def assert_sane(conn: FakeConn, link: VehicleLink) -> None:
    c = conn.counters
    assert c.handler_errors == 0
    assert c.malformed <= c.datagrams and c.messages <= c.datagrams * 300
    s = link.state
    if s.pos_ned_m is not None:
        assert all(math.isfinite(v) and abs(v) <= MAX_POS_M for v in s.pos_ned_m)
        assert all(math.isfinite(v) and abs(v) <= MAX_VEL_MPS for v in s.vel_ned_mps)
    for lat, lon in ((s.lat_deg, s.lon_deg), (s.home_wgs84 or (0, 0))[:2],
                     (s.origin_wgs84 or (0, 0))[:2]):
        assert lat is None or (abs(lat) <= 90 and abs(lon) <= 180)
    assert s.battery_fraction is None or 0.0 <= s.battery_fraction <= 1.0
    if s.home_ned_m is not None:
        assert all(math.isfinite(v) and abs(v) <= MAX_POS_M for v in s.home_ned_m)
    for det in list(link.detections._queue):  # type: ignore[attr-defined]
        assert abs(det.lat_deg) <= 90 and abs(det.lon_deg) <= 180
        assert det.component != 1


# ----- strategies -----------------------------------------------------------------------

f32 = st.floats(width=32)
PLAUSIBLE = st.floats(-50, 50, width=32)
ABSURD = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -2e6, 2e3]), f32)
u8, u16 = st.integers(0, 255), st.integers(0, 0xFFFF)
u32, i32 = st.integers(0, 0xFFFFFFFF), st.integers(-(2**31), 2**31 - 1)
i8 = st.integers(-128, 127)
LAT = st.one_of(st.integers(-900_000_000, 900_000_000), i32)
LON = st.one_of(st.integers(-1_800_000_000, 1_800_000_000), i32)


@st.composite
def floats(draw, n: int) -> list[float]:
    """Plausible float32 fields with up to two absurd ones, or all drawn freely."""
    if draw(st.booleans()):
        return [draw(f32) for _ in range(n)]
    values = [draw(PLAUSIBLE) for _ in range(n)]
    for k in draw(st.lists(st.integers(0, n - 1), max_size=2)):
        values[k] = draw(ABSURD)
    return values


@st.composite
def telemetry(draw):
    """(message, source component): what a vehicle, its detector and its other components
    send, any field values."""
    kind = draw(st.sampled_from(["heartbeat", "local", "global", "home", "origin", "sys",
                                 "ext", "text", "ack", "tracking", "photo"]))
    if kind == "heartbeat":
        return M.MAVLink_heartbeat_message(draw(u8), draw(u8), draw(u8), draw(u32), draw(u8),
                                           3), draw(st.sampled_from([1, 1, 100, 191, 236]))
    if kind == "local":
        return M.MAVLink_local_position_ned_message(draw(u32), *draw(floats(6))), 1
    if kind == "global":
        return M.MAVLink_global_position_int_message(
            draw(u32), draw(LAT), draw(LON), draw(i32), draw(i32), 0, 0, 0, draw(u16)), 1
    if kind in ("home", "origin"):
        lat, lon, alt = draw(LAT), draw(LON), draw(i32)
        if kind == "origin":
            return M.MAVLink_gps_global_origin_message(lat, lon, alt), 1
        return M.MAVLink_home_position_message(lat, lon, alt, *draw(floats(3)), [1, 0, 0, 0],
                                               0, 0, 0), 1
    if kind == "sys":
        return M.MAVLink_sys_status_message(0, 0, 0, draw(u16), draw(u16), 0, draw(i8), 0, 0, 0,
                                            0, 0, 0), 1
    if kind == "ext":
        return M.MAVLink_extended_sys_state_message(draw(u8), draw(u8)), 1
    if kind == "text":
        return M.MAVLink_statustext_message(draw(u8), draw(st.binary(max_size=50))), 1
    if kind == "ack":
        return M.MAVLink_command_ack_message(draw(u16), draw(u8), 0, 0, draw(u8), draw(u8)), 1
    comp = draw(st.sampled_from([100, 191, 1]))
    if kind == "photo":
        index = draw(st.one_of(st.integers(-2, 20), i32))
        return M.MAVLink_camera_image_captured_message(
            draw(u32), 0, 0, draw(LAT), draw(LON), draw(i32), draw(i32), [1, 0, 0, 0], index,
            draw(st.sampled_from([1, 0, -1])), draw(st.binary(max_size=30))), comp
    return M.MAVLink_camera_tracking_geo_status_message(
        draw(st.sampled_from([0, 1, 2, 5, 255])), draw(LAT), draw(LON), *draw(floats(10)),
        0), comp


@st.composite
def bad_datagrams(draw):
    msg, comp = draw(telemetry())
    frame = encode(msg, compid=comp)
    kind = draw(st.sampled_from(["junk", "truncated", "flipped"]))
    if kind == "junk":
        return draw(st.binary(max_size=300)), False
    if kind == "truncated":
        return frame[: draw(st.integers(0, len(frame) - 1))], True
    k, bit = draw(st.integers(0, len(frame) - 1)), draw(st.integers(0, 7))
    flipped = bytearray(frame)
    flipped[k] ^= 1 << bit  # CRC-16 catches every single-bit error
    return bytes(flipped), True


# ----- properties -----------------------------------------------------------------------


@FUZZ
@given(datagrams=st.lists(bad_datagrams(), min_size=1, max_size=20))
def test_garbage_is_counted_and_changes_nothing(datagrams):
    async def body(conn, link):
        before = link.state
        certain = 0
        for data, malformed in datagrams:
            if malformed:
                certain += 1
                assert decode_datagram(data) == ([], True)
            conn.receive(data)
        assert conn.counters.malformed >= certain
        if all(m for _, m in datagrams):
            assert conn.counters.messages == 0 and link.state == before
        assert_sane(conn, link)

    run(body)


@FUZZ
@given(msgs=st.lists(telemetry(), min_size=1, max_size=15))
def test_absurd_telemetry_is_dropped_and_counted_and_the_state_stays_plausible(msgs):
    from gcs.link.telemetry import plausible

    async def body(conn, link):
        for msg, comp in msgs:
            rejected, state = link.stats.rx_rejected, link.state
            conn.receive(encode(msg, compid=comp))
            if not plausible(msg):
                assert link.stats.rx_rejected == rejected + 1 and link.state == state
            await settle(2)
            assert_sane(conn, link)
        assert conn.counters.malformed == 0
        assert conn.counters.messages == len(msgs)

    run(body)


def test_the_plausibility_rules_name_what_is_impossible():
    """The rules themselves, on hand-picked values (the fuzz above uses the same function)."""
    from gcs.link.telemetry import plausible

    def local(*values):
        return M.MAVLink_local_position_ned_message(0, *values)

    assert plausible(local(1, 2, -3, 0.5, 0, 0))
    for bad in ((math.nan, 0, 0, 0, 0, 0), (0, 0, 0, 0, math.inf, 0), (2e6, 0, 0, 0, 0, 0),
                (0, 0, 0, 0, 0, -1001.0)):
        assert not plausible(local(*bad))
    assert not plausible(M.MAVLink_global_position_int_message(0, 900_000_001, 0, 0, 0, 0, 0,
                                                               0, 0))
    assert not plausible(M.MAVLink_gps_global_origin_message(0, -1_800_000_001, 0))
    assert not plausible(M.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 101, 0, 0, 0, 0, 0, 0))
    assert plausible(M.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 0))


@FUZZ
@given(msgs=st.lists(telemetry(), min_size=1, max_size=15))
def test_the_systems_other_components_never_change_the_vehicles_state(msgs):
    """A companion computer, a camera or a Remote ID unit shares the vehicle's sysid; only
    the autopilot component (1) says what the vehicle is doing."""
    async def body(conn, link):
        for msg, comp in msgs:
            if comp == 1:
                continue
            state = link.state
            conn.receive(encode(msg, compid=comp))
            assert link.state == state
        assert_sane(conn, link)

    run(body)


def test_a_thousand_photos_are_counted_and_are_never_detections():
    """A camera taking interval photos sends CAMERA_IMAGE_CAPTURED for every image; an
    image is not an object found."""
    async def body(conn, link):
        for k in range(1000):
            conn.receive(encode(M.MAVLink_camera_image_captured_message(
                k, 0, 0, 473977000 + k, 85455000, 500000, 12000, [1, 0, 0, 0], k, 1,
                f"photo_{k:04d}.jpg".encode()), compid=100))
        assert link.detector.photos == 1000 and link.detections.empty()
        assert_sane(conn, link)

    run(body)


@FUZZ
@given(msgs=st.lists(telemetry(), min_size=1, max_size=15), other=st.integers(2, 255))
def test_messages_from_other_systems_change_nothing(msgs, other):
    async def body(conn, link):
        state = link.state
        for msg, comp in msgs:
            conn.receive(encode(msg, sysid=other, compid=comp))
        assert conn.counters.unrouted == len(msgs)
        assert link.state == state and link.stats.rx_messages == 0
        assert link.detections.empty() and not conn.frames

    run(body)


@FUZZ
@given(target=st.integers(1, 254), result=u8, command=st.sampled_from([400, 22, 176]))
def test_an_ack_for_another_ground_station_does_not_answer_our_command(target, result, command):
    async def body(conn, link):
        task = asyncio.ensure_future(link.command(command, (1.0,)))
        await settle()
        conn.receive(encode(M.MAVLink_command_ack_message(command, result, 0, 0, target, 190)))
        await settle()
        assert not task.done()  # addressed to system `target`, not to us (255)
        assert link.commands.acks_unmatched == 1
        conn.receive(encode(M.MAVLink_command_ack_message(command, 0, 0, 0, 255, 190)))
        await settle()
        assert task.done() and task.exception() is None

    run(body)


def test_a_flood_of_telemetry_is_taken_in_order_and_stays_plausible():
    """3,000 position reports, a third of them absurd: the good ones are taken, in order."""
    async def body(conn, link):
        for k in range(3000):
            x = [math.nan, math.inf, 1e30][k // 3 % 3] if k % 3 == 0 else float(k)
            conn.receive(encode(M.MAVLink_local_position_ned_message(k, x, 0, -5, 1, 0, 0)))
        assert link.stats.rx_rejected == 1000
        assert link.state.pos_ned_m == (2999.0, 0.0, -5.0)
        assert conn.counters.messages == 3000 and conn.counters.malformed == 0
        assert_sane(conn, link)

    run(body)


def test_an_unknown_message_id_is_malformed_not_a_message():
    """pymavlink cannot check the CRC of an id it does not know (it has no CRC extra) and
    hands it over as MAVLink_unknown; a corrupted id looks just like that."""
    frame = bytearray(encode(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)))
    frame[7:10] = (0xFFFFFF).to_bytes(3, "little")  # msgid: the 3 bytes after the header
    assert 0xFFFFFF not in M.mavlink_map
    assert decode_datagram(bytes(frame)) == ([], True)

    async def body(conn, link):
        conn.receive(bytes(frame))
        assert conn.counters.malformed == 1 and conn.counters.messages == 0

    run(body)
