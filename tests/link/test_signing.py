"""MAVLink 2 signing: key files, persisted timestamps, and frames checked against
pymavlink's own signing (no sockets). The key-file and timestamp tests run on both
implementations: the ground's (gcs.link.signing) and the simulator's (vehicle_sim.signing).
"""

from __future__ import annotations

import os
import pickle
import secrets
import threading

import pytest

import vehicle_sim.signing as vsim_signing
from gcs.link import signing as gcs_signing
from gcs.link.codec import Codec, M, decode_datagram
from gcs.link.signing import (
    LinkSigner,
    SigningKey,
    TimestampStore,
    Verdict,
    strip_signature,
    unix_to_ticks,
)

IMPLS = pytest.mark.parametrize("mod", [gcs_signing, vsim_signing], ids=["gcs", "vehicle_sim"])
NOW = 1_765_000_000.0  # a Unix time in December 2025


class Wall:
    """A settable wall clock (Unix seconds) for the timestamp stores."""

    def __init__(self, t: float = NOW) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def key_file(tmp_path, text: str | bytes | None = None, name: str = "fleet.key"):
    p = tmp_path / name
    data = secrets.token_hex(32) + "\n" if text is None else text
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p


# ----- key files --------------------------------------------------------------------------
@IMPLS
@pytest.mark.parametrize("fmt, upper", [("{}", False), ("{}\n", False), ("  {}\r\n", False),
                                        ("{}\n", True)])
def test_a_key_file_is_64_hex_characters_with_whitespace_around_ignored(mod, tmp_path, fmt,
                                                                        upper):
    secret = secrets.token_bytes(32)
    text = fmt.format(secret.hex().upper() if upper else secret.hex())
    assert mod.load_key(key_file(tmp_path, text)).secret == secret


@IMPLS
@pytest.mark.parametrize("content, expected", [
    (secrets.token_hex(31), "expected 64 hex characters"),        # 62 characters
    (secrets.token_hex(33), "expected 64 hex characters"),        # 66
    (secrets.token_bytes(32), "expected 64 hex characters"),      # raw bytes are refused
    ("z" + secrets.token_hex(32)[1:], "0-9, a-f"),                # 64 chars, one not hex
    ("0" * 64, "all zeros"),                                      # the 'signing off' key
    ("", "got 0 characters"),
])
def test_a_bad_key_file_is_one_line_that_never_quotes_the_file(mod, tmp_path, content, expected):
    p = key_file(tmp_path, content)
    with pytest.raises(mod.SigningKeyError) as info:
        mod.load_key(p)
    text = str(info.value)
    assert expected in text and "\n" not in text
    raw = content.encode() if isinstance(content, str) else content
    if len(raw.strip()) > 8:  # no part of the file's content is echoed
        assert raw.strip()[:16].decode("latin-1") not in text
        assert raw.strip().hex()[:16] not in text


@IMPLS
def test_a_missing_key_file_or_a_directory_is_an_error(mod, tmp_path):
    with pytest.raises(mod.SigningKeyError, match="key file not found"):
        mod.load_key(tmp_path / "nope.key")
    with pytest.raises(mod.SigningKeyError, match="directory"):
        mod.load_key(tmp_path)


@IMPLS
def test_a_key_never_shows_its_secret(mod):
    secret = secrets.token_bytes(32)
    key = mod.SigningKey(secret)
    for text in (repr(key), str(key), f"{key}", f"{key!r}", repr([key])):
        assert secret.hex() not in text.lower() and key.key_id in text
    assert len(key.key_id) == 8 and key.key_id not in secret.hex()


def test_the_two_implementations_give_one_key_the_same_id():
    secret = secrets.token_bytes(32)
    assert gcs_signing.SigningKey(secret).key_id == vsim_signing.SigningKey(secret).key_id


def test_a_ground_key_cannot_be_pickled_into_a_file_or_another_process():
    with pytest.raises(TypeError):
        pickle.dumps(SigningKey(secrets.token_bytes(32)))


# ----- timestamps -------------------------------------------------------------------------
@IMPLS
def test_timestamps_grow_by_one_per_frame_and_follow_the_wall_clock(mod, tmp_path):
    wall = Wall()
    store = mod.TimestampStore.beside(key_file(tmp_path), unix_now=wall)
    first = store.next()
    assert first == unix_to_ticks(NOW) + 1  # the spec's start: max(saved, now) + 1
    burst = [store.next() for _ in range(1000)]  # faster than the clock: +1 each
    assert burst == list(range(first + 1, first + 1001))
    wall.t += 60.0
    assert store.next() == unix_to_ticks(NOW + 60.0)


@IMPLS
def test_timestamps_never_repeat_across_a_restart_with_the_clock_set_back(mod, tmp_path):
    """A crash (no clean shutdown) after several lease periods, then a restart whose wall
    clock is an hour behind: every new timestamp is above every old one."""
    kf, wall = key_file(tmp_path), Wall()
    store = mod.TimestampStore.beside(kf, unix_now=wall)
    used = []
    for _ in range(200):
        used.append(store.next())
        wall.t += 0.37  # 74 s in all: the state file was rewritten along the way
    assert store.writes >= 5
    del store  # gone without any shutdown (perhaps with a write still under way)
    wall.t -= 3600.0
    again = mod.TimestampStore.beside(kf, unix_now=wall)
    fresh = [again.next() for _ in range(10)]
    assert min(fresh) > max(used)
    assert fresh == sorted(set(fresh))


@IMPLS
def test_the_state_file_is_saved_ahead_rarely_and_atomically(mod, tmp_path):
    kf, wall = key_file(tmp_path), Wall()
    store = mod.TimestampStore.beside(kf, unix_now=wall)
    for _ in range(10_000):  # 10 s of frames at 1 kHz: about one save per 10 s lease
        store.next()
        wall.t += 0.001
    store.join()
    assert 2 <= store.writes <= 4
    state = mod.state_path_for(kf)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fleet.key", "fleet.key.timestamp"]
    saved = int(state.read_text())
    assert state.read_text() == f"{saved}\n" and saved >= store.current


@IMPLS
def test_a_slow_disk_never_holds_up_signing(mod, tmp_path, monkeypatch):
    """Half-way through the lease the state is rewritten on a background thread: with
    the disk stuck in fsync, timestamps keep coming, and the write lands afterwards."""
    wall, kf = Wall(), key_file(tmp_path)
    store = mod.TimestampStore.beside(kf, unix_now=wall)
    gate, fsync = threading.Event(), os.fsync
    monkeypatch.setattr(mod.os, "fsync", lambda fd: (gate.wait(10.0), fsync(fd)))
    wall.t += 0.6 * mod.LEASE_TICKS / mod.TICKS_PER_S
    before = store.writes
    stamps = [store.next() for _ in range(100)]
    assert store.writes == before and stamps == sorted(set(stamps))
    gate.set()
    store.join()
    assert store.writes == before + 1
    assert int(mod.state_path_for(kf).read_text()) >= stamps[-1] + mod.LEASE_TICKS // 2


@IMPLS
def test_processes_sharing_a_state_file_keep_the_largest_timestamp(mod, tmp_path):
    kf, slow = key_file(tmp_path), Wall(NOW)
    behind = mod.TimestampStore.beside(kf, unix_now=slow)
    ahead = mod.TimestampStore.beside(kf, unix_now=Wall(NOW + 600.0))
    top = int(mod.state_path_for(kf).read_text())
    assert top > ahead.current
    slow.t += 30.0  # past its lease: it saves again, with a value below the file's
    writes = behind.writes
    behind.next()
    behind.join()
    assert behind.writes == writes + 1
    assert int(mod.state_path_for(kf).read_text()) == top  # the later writer did not lower it


@IMPLS
def test_a_received_timestamp_ahead_of_ours_moves_ours_on(mod, tmp_path):
    store = mod.TimestampStore.beside(key_file(tmp_path), unix_now=Wall())
    seen = store.current + 5_000_000
    store.observe(seen)
    store.observe(seen - 10)  # an older one changes nothing
    assert store.next() == seen + 1


@IMPLS
def test_a_corrupt_or_unwritable_state_is_an_error_at_start(mod, tmp_path):
    kf = key_file(tmp_path)
    mod.state_path_for(kf).write_text("twelve\n")
    with pytest.raises(mod.SigningKeyError, match="fleet.key.timestamp"):
        mod.TimestampStore.beside(kf, unix_now=Wall())
    with pytest.raises(mod.SigningKeyError, match="cannot write"):
        mod.TimestampStore(tmp_path / "no" / "dir", lock_path=kf, unix_now=Wall())


# ----- frames, against pymavlink's signing ---------------------------------------------------
def signer(tmp_path, key: bytes | None = None, link_id: int = 7) -> LinkSigner:
    kf = key_file(tmp_path, (key or secrets.token_bytes(32)).hex())
    return LinkSigner(SigningKey(bytes.fromhex(kf.read_text())),
                      TimestampStore.beside(kf, unix_now=Wall()), link_id=link_id)


def pymavlink_sender(key: bytes | None, *, sysid: int = 1, compid: int = 1,
                     t: int | None = None, link_id: int = 3):
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = unix_to_ticks(NOW) if t is None else t
    return mav


def received(mav, msg):
    (out,), bad = decode_datagram(msg.pack(mav))
    assert not bad
    return out


ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
HEARTBEAT = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)


def test_our_signed_frames_pass_pymavlinks_check(tmp_path):
    s = signer(tmp_path)
    frame = s.sign(Codec().encode(ARM))
    parser = M.MAVLink(None)
    parser.signing.secret_key = s.key.secret
    (msg,) = parser.parse_buffer(frame)
    assert msg.get_signed() and msg.get_link_id() == 7 and parser.signing.goodsig_count == 1
    wrong = M.MAVLink(None)
    wrong.signing.secret_key = secrets.token_bytes(32)
    wrong.robust_parsing = True
    assert wrong.parse_buffer(frame)[0].get_type() == "BAD_DATA"


def test_pymavlinks_signed_frames_pass_ours_once(tmp_path):
    s = signer(tmp_path)
    mav = pymavlink_sender(s.key.secret)
    msg = received(mav, ARM)
    assert s.check(msg) is Verdict.TRUSTED
    assert s.check(msg) is Verdict.REJECTED  # the same frame again: a replay
    assert s.check(received(mav, ARM)) is Verdict.TRUSTED
    c = s.counters(1)
    assert (c.signed, c.replayed, c.rejected) == (2, 1, 1)


def test_unsigned_and_wrongly_signed_frames_are_refused_but_heartbeats_are_presence(tmp_path):
    s = signer(tmp_path)
    assert s.check(received(pymavlink_sender(None), ARM)) is Verdict.REJECTED
    wrong = pymavlink_sender(secrets.token_bytes(32))
    assert s.check(received(wrong, ARM)) is Verdict.REJECTED
    assert s.check(received(pymavlink_sender(None), HEARTBEAT)) is Verdict.UNTRUSTED
    assert s.check(received(wrong, HEARTBEAT)) is Verdict.UNTRUSTED  # by message id alone
    radio = M.MAVLink_radio_status_message(200, 180, 90, 20, 10, 0, 0)
    assert s.check(received(pymavlink_sender(None, sysid=51, compid=68), radio)) \
        is Verdict.UNTRUSTED
    c = s.counters(1)
    assert (c.signed, c.unsigned, c.bad_signature, c.untrusted, c.rejected) == (0, 2, 2, 2, 2)
    assert "2 unsigned, 2 wrongly signed" in s.hint(1) and s.key.key_id in s.hint(1)


def test_a_forged_far_future_timestamp_does_not_lock_the_genuine_sender_out(tmp_path):
    """pymavlink records a stream's timestamp before comparing the signature; we check
    the signature first, so a forgery cannot move the stream's replay window."""
    s = signer(tmp_path)
    forged = received(pymavlink_sender(secrets.token_bytes(32), t=(1 << 48) - 2), ARM)
    assert s.check(forged) is Verdict.REJECTED
    assert s.check(received(pymavlink_sender(s.key.secret), ARM)) is Verdict.TRUSTED


def test_a_new_stream_more_than_a_minute_behind_us_is_a_replay(tmp_path):
    s = signer(tmp_path)
    old = unix_to_ticks(NOW - 61.0)
    assert s.check(received(pymavlink_sender(s.key.secret, t=old), ARM)) is Verdict.REJECTED
    ok = unix_to_ticks(NOW - 59.0)
    assert s.check(received(pymavlink_sender(s.key.secret, t=ok, link_id=4), ARM)) \
        is Verdict.TRUSTED


def test_a_stripped_frame_is_the_unsigned_encoding_and_frames_we_cannot_sign_are_held(tmp_path):
    s = signer(tmp_path)
    plain = Codec().encode(ARM)
    signed = s.sign(plain)
    assert len(signed) == len(plain) + 13 and strip_signature(signed) == plain
    assert strip_signature(plain) == plain
    v1 = M.MAVLink(None, srcSystem=255, srcComponent=190)
    assert s.sign(ARM.pack(v1, force_mavlink1=True)) is None
    assert s.sign(plain[:-1] + bytes([plain[-1] ^ 1])) is None  # bad CRC: not laundered
    assert s.unsignable == 2 and s.signed_out == 1
