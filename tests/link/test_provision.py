"""Signing key provisioning (gcs.link.provision) against a fake autopilot on a real UDP
socket that signs with pymavlink's own signing: an ArduPilot-like vehicle takes the key
and the link then signs both ways; an armed vehicle is refused before anything is sent;
a vehicle that ignores SETUP_SIGNING (a PX4 without signing) and one that refuses it fail
with one line, and the connection is left as it was."""

from __future__ import annotations

import asyncio
import secrets

import pytest
from fake_signing_vehicle import ARMED_TEXT, FakeSigningVehicle

from gcs.clock import WallClock, unix_time_s
from gcs.link.codec import M
from gcs.link.connection import MavConnection
from gcs.link.provision import ProvisionError, provision_signing
from gcs.link.signing import LinkSigner, SigningKey, TimestampStore
from gcs.link.tlog import TlogWriter
from gcs.link.vehicle import VehicleLink


def key_and_stamps(tmp_path) -> tuple[SigningKey, TimestampStore]:
    path = tmp_path / "fleet.key"
    secret = secrets.token_bytes(32)
    path.write_text(secret.hex() + "\n")
    return SigningKey(secret), TimestampStore.beside(path, unix_now=unix_time_s)


async def ground(port: int, tmp_path) -> VehicleLink:
    conn = await MavConnection(f"udpout:127.0.0.1:{port}").open()
    clock = WallClock()
    tlog = TlogWriter(tmp_path / "v1.tlog", now=clock.now, epoch_s=1.7e9)
    link = VehicleLink(conn=conn, sysid=1, clock=clock, tlog=tlog)
    link.beat = asyncio.ensure_future(link.heartbeat_loop())
    return link


async def shut(link: VehicleLink) -> None:
    link.beat.cancel()
    link.close()
    link.conn.close()
    link.tlog.close()


def test_an_ardupilot_like_vehicle_takes_the_key_and_the_link_then_signs(tmp_path):
    key, stamps = key_and_stamps(tmp_path)

    async def main(v):
        link = await ground(v.port, tmp_path)
        try:
            result = await provision_signing(link, key, stamps, timeout_s=5.0)
            # after provisioning: a command signed with the key is acted on
            n_acks = len(v.of_type("COMMAND_LONG"))
            await link.command(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HEARTBEAT,))
            return link, result, n_acks
        finally:
            await shut(link)

    with FakeSigningVehicle() as v:
        link, result, n_commands = asyncio.run(main(v))
    setups = v.of_type("SETUP_SIGNING")
    # the first copy turned signing on; the vehicle dropped the later, unsigned ones
    assert len(setups) == 1 and result.setup_sent == 3 and v.rejected >= 2
    assert not setups[0].signed  # the link did not sign yet
    sent = setups[0].msg
    assert bytes(sent.secret_key) == key.secret and sent.target_system == 1
    assert sent.initial_timestamp == result.initial_timestamp > 0
    assert v.mav.signing.secret_key == key.secret and v.signing
    assert isinstance(link.conn.signer, LinkSigner) and link.conn.signer.key is key
    assert result.signed_in > 0 and result.ack_name == "ACCEPTED" and result.key_id == key.key_id
    commands = v.of_type("COMMAND_LONG")
    assert len(commands) == n_commands + 1 and all(c.signed for c in commands)
    assert link.conn.signer.counters(1).signed >= result.signed_in
    # the key never reaches the tlog (SETUP_SIGNING bypasses it)
    assert key.secret not in (tmp_path / "v1.tlog").read_bytes()


def test_an_armed_vehicle_is_refused_and_nothing_is_sent(tmp_path):
    key, stamps = key_and_stamps(tmp_path)

    async def main(v):
        link = await ground(v.port, tmp_path)
        try:
            with pytest.raises(ProvisionError) as info:
                await provision_signing(link, key, stamps, timeout_s=5.0)
            return link, str(info.value)
        finally:
            await shut(link)

    with FakeSigningVehicle(armed=True) as v:
        link, text = asyncio.run(main(v))
    assert text == ("vehicle 1: signing: refused: the vehicle is armed (autopilots take no "
                    "key while armed); disarm it first")
    assert not v.of_type("SETUP_SIGNING") and link.conn.signer is None


def test_a_vehicle_that_ignores_setup_signing_fails_with_one_line_and_a_px4_hint(tmp_path):
    key, stamps = key_and_stamps(tmp_path)

    async def main(v):
        link = await ground(v.port, tmp_path)
        try:
            with pytest.raises(ProvisionError) as info:
                await provision_signing(link, key, stamps, timeout_s=1.5)
            return link, str(info.value)
        finally:
            await shut(link)

    with FakeSigningVehicle(autopilot=M.MAV_AUTOPILOT_PX4, takes_key=False) as v:
        link, text = asyncio.run(main(v))
    assert text.startswith(f"vehicle 1: signing: the vehicle did not take key {key.key_id}: "
                           "no frame signed with it within 1.5 s of SETUP_SIGNING (only ")
    assert " unsigned)" in text and "PX4 without MAVLink signing support" in text
    assert "\n" not in text and key.secret.hex() not in text
    assert len(v.of_type("SETUP_SIGNING")) == 3
    assert link.conn.signer is None  # put back: the link goes on unsigned


def test_a_refusal_by_the_vehicle_quotes_what_it_said(tmp_path):
    """The heartbeat said disarmed, but the vehicle refused (armed in between)."""
    key, stamps = key_and_stamps(tmp_path)

    async def main(v):
        link = await ground(v.port, tmp_path)
        try:
            with pytest.raises(ProvisionError) as info:
                await provision_signing(link, key, stamps, timeout_s=1.0)
            return str(info.value)
        finally:
            await shut(link)

    with FakeSigningVehicle(refuses_as_armed=True) as v:
        text = asyncio.run(main(v))
    assert text.endswith(f"; it said: {ARMED_TEXT!r}") and "PX4" not in text


def test_after_provisioning_frames_signed_with_another_key_are_not_trusted(tmp_path):
    key, stamps = key_and_stamps(tmp_path)

    async def main(v):
        link = await ground(v.port, tmp_path)
        try:
            await provision_signing(link, key, stamps, timeout_s=5.0)
            v.mav.signing.secret_key = secrets.token_bytes(32)  # now signs with another key
            signer = link.conn.signer
            trusted = signer.counters(1).signed
            loop = asyncio.get_running_loop()
            end = loop.time() + 5.0
            while signer.counters(1).bad_signature < 3:
                assert loop.time() < end, "no wrongly signed frames seen"
                await asyncio.sleep(0.02)
            assert signer.counters(1).signed == trusted
        finally:
            await shut(link)

    with FakeSigningVehicle() as v:
        asyncio.run(main(v))
