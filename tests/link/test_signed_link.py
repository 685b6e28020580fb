"""A signed link without sockets: a MavConnection that signs what it sends and hands on
only correctly signed messages, and a VehicleLink whose tlog holds no signatures and
whose timeouts say when a vehicle does not sign."""

from __future__ import annotations

import asyncio

import pytest
from test_signing import ARM, HEARTBEAT, NOW, pymavlink_sender, signer

from gcs.clock import ManualClock
from gcs.link.codec import Codec, M
from gcs.link.connection import MavConnection
from gcs.link.tlog import TlogWriter
from gcs.link.vehicle import LinkTimeout, VehicleLink


class Capture:
    datagrams = True

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def send(self, frame: bytes) -> None:
        self.frames.append(frame)


def test_a_signed_connection_signs_what_it_sends_and_hands_on_only_signed_messages(tmp_path):
    s = signer(tmp_path)
    conn = MavConnection("udpin:127.0.0.1:0", signer=s)
    conn.transport = Capture()
    got = []
    conn.register(1, got.append)
    conn.send(Codec().encode(HEARTBEAT))
    (frame,) = conn.transport.frames
    assert frame[2] & M.MAVLINK_IFLAG_SIGNED and frame[-13] == 7
    good, bad = pymavlink_sender(s.key.secret), pymavlink_sender(None)
    for mav in (bad, good, bad, good):
        conn.receive(mav_frame(mav, ARM))
        conn.receive(mav_frame(mav, HEARTBEAT))
    assert [m.get_type() for m in got] == ["COMMAND_LONG", "HEARTBEAT"] * 2
    assert conn.counters.unverified == 4 and s.counters(1).untrusted == 2


def mav_frame(mav, msg) -> bytes:
    return msg.pack(mav)


def test_the_tlog_holds_frames_without_signatures_and_a_timeout_says_why(tmp_path):
    from pymavlink import mavutil

    s = signer(tmp_path)

    async def main():
        clock = ManualClock()
        conn = MavConnection("udpin:127.0.0.1:0", signer=s)
        conn.transport = Capture()
        tlog = TlogWriter(tmp_path / "v1.tlog", now=clock.now, epoch_s=NOW)
        link = VehicleLink(conn=conn, sysid=1, clock=clock, tlog=tlog)
        link.send(HEARTBEAT)
        conn.receive(mav_frame(pymavlink_sender(s.key.secret), HEARTBEAT))
        for _ in range(3):
            conn.receive(mav_frame(pymavlink_sender(None), HEARTBEAT))
        waiter = asyncio.ensure_future(link.wait_for("armed", lambda st: st.armed, 5.0))
        await asyncio.sleep(0)
        clock.advance(6.0)
        with pytest.raises(LinkTimeout) as info:
            await waiter
        tlog.close()
        return link, info.value

    link, timeout = asyncio.run(main())
    assert timeout.hint is None  # a signed heartbeat came: nothing to say about signing
    m = mavutil.mavlink_connection(str(tmp_path / "v1.tlog"))
    frames = []
    while (msg := m.recv_match()) is not None:
        frames.append(bytes(msg.get_msgbuf()))
    assert len(frames) == 2 and not any(f[2] & M.MAVLINK_IFLAG_SIGNED for f in frames)
    assert s.key.secret not in (tmp_path / "v1.tlog").read_bytes()


def test_a_vehicle_that_does_not_sign_gets_a_preflight_timeout_that_says_so(tmp_path):
    s = signer(tmp_path)

    async def main():
        clock = ManualClock()
        conn = MavConnection("udpin:127.0.0.1:0", signer=s)
        conn.transport = Capture()
        link = VehicleLink(conn=conn, sysid=1, clock=clock)
        for _ in range(4):
            conn.receive(mav_frame(pymavlink_sender(None), HEARTBEAT))
        assert link.state.heartbeat_t_s is None  # an unsigned heartbeat changes nothing
        waiter = asyncio.ensure_future(
            link.wait_for("heartbeat", lambda st: st.heartbeat_t_s is not None, 30.0))
        await asyncio.sleep(0)
        clock.advance(31.0)
        with pytest.raises(LinkTimeout) as info:
            await waiter
        return str(info.value)

    text = asyncio.run(main())
    assert text.startswith("vehicle 1: heartbeat: not within 30 s (signing: no correctly "
                           "signed frame from it, only 4 unsigned;")
    assert s.key.key_id in text and s.key.secret.hex() not in text and "\n" not in text


def test_a_relayed_frame_that_cannot_be_signed_is_neither_sent_nor_logged(tmp_path):
    """What a MAVSDK bridge relays goes out signed by our link, or not at all."""
    s = signer(tmp_path)
    clock = ManualClock()
    conn = MavConnection("udpin:127.0.0.1:0", signer=s)
    conn.transport = Capture()
    tlog = TlogWriter(tmp_path / "v1.tlog", now=clock.now, epoch_s=NOW)
    link = VehicleLink(conn=conn, sysid=1, clock=clock, tlog=tlog)
    relayed = Codec(sysid=245, compid=190).encode(ARM)
    link.send_frame(relayed)
    link.send_frame(ARM.pack(M.MAVLink(None, srcSystem=245, srcComponent=190),
                             force_mavlink1=True))
    tlog.close()
    (sent,) = conn.transport.frames
    assert sent[:5] == relayed[:2] + bytes([relayed[2] | 1]) + relayed[3:5]  # its own seq, ids
    assert sent[5] == 245 and s.unsignable == 1 and link.stats.tx_messages == 1
    assert tlog.frames == 1
