"""MAVLink 2 message signing on our link (https://mavlink.io/en/guide/message_signing.html).

- **Key file**: exactly 64 hexadecimal characters (the 32-byte secret), optionally
  surrounded by whitespace such as a trailing newline; anything else is refused with a
  :class:`SigningKeyError` whose text says what was expected and never quotes the file.
  :class:`SigningKey` never shows its secret (``repr`` gives only a key id, a 32-bit
  hash that cannot be turned back into the key).
- **Timestamps** (:class:`TimestampStore`): 10 µs ticks since 2015-01-01 UTC, strictly
  increasing for every frame we sign, kept near the wall clock (``max(last + 1, now)``)
  and raised to any correctly signed timestamp we receive. They are persisted *ahead*:
  before a timestamp beyond the saved one is used, ``timestamp + LEASE_TICKS`` (10 s) is
  written to the state file, atomically (temporary file, fsync, rename) and merged with
  what is there (the maximum wins, under an flock on the key file), so several
  processes may share one state file. The write happens on a background thread when
  half the lease is used, so the link never waits for the disk in normal operation.
  After a restart, even a crash or a wall clock set back, signing starts from
  ``max(saved, now) + 1``: never a timestamp used before.
- **Frames** (:class:`LinkSigner`): :meth:`~LinkSigner.sign` appends the 13-byte
  signature (link id, timestamp, SHA-256/48) to an encoded frame; :meth:`~LinkSigner.check`
  sorts a received frame into TRUSTED (correctly signed, timestamp newer than the last
  of its (link id, system, component) stream and at most a minute older than ours for a
  new stream), UNTRUSTED (HEARTBEAT or RADIO_STATUS without a valid signature: presence
  only, decided by message id alone) or REJECTED. The signature is checked *before* the
  stream's timestamp is updated: pymavlink's own check updates it first, so one forged
  frame with a far-future timestamp would lock out the genuine sender.
"""

from __future__ import annotations

import contextlib
import enum
import fcntl
import hashlib
import hmac
import logging
import os
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gcs.link.codec import M

log = logging.getLogger("gcs.link")
KEY_BYTES = 32
TICKS_PER_S = 100_000
EPOCH_2015_S = 1420070400
#: timestamps are 48 bits
MAX_TICKS = (1 << 48) - 1
#: a new stream may start at most one minute behind our own timestamp
NEW_STREAM_TICKS = 6_000_000
#: how far ahead of the timestamps in use the state file is kept
LEASE_TICKS = 10 * TICKS_PER_S
SIGNED_FLAG = M.MAVLINK_IFLAG_SIGNED
SIGNATURE_LEN = 13
#: accepted without a valid signature, as presence only
UNSIGNED_IDS = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS})
KEY_HINT = "make one with: python -c \"import secrets; print(secrets.token_hex(32))\" > fleet.key"


class SigningKeyError(ValueError):
    """A key file (or its timestamp state) that cannot be used; the text says why and
    never contains the file's content."""


class SigningKey:
    """A 32-byte signing secret that never prints itself."""

    __slots__ = ("_secret",)

    def __init__(self, secret: bytes) -> None:
        if len(secret) != KEY_BYTES:
            raise SigningKeyError(f"expected a {KEY_BYTES}-byte key, got {len(secret)} bytes")
        self._secret = bytes(secret)

    @property
    def secret(self) -> bytes:
        return self._secret

    @property
    def key_id(self) -> str:
        """8 hex characters that tell keys apart (a hash; the key cannot be recovered)."""
        return hashlib.sha256(b"gcs signing key id\0" + self._secret).hexdigest()[:8]

    def __repr__(self) -> str:
        return f"SigningKey(id={self.key_id})"

    __str__ = __repr__

    def __reduce__(self):  # never pickled into another process or a file
        raise TypeError("a SigningKey is not serialisable")


def parse_key(data: bytes) -> SigningKey:
    """A key file's content: 64 hex characters, whitespace around them ignored."""
    text = data.strip()
    if len(text) != 2 * KEY_BYTES:
        raise SigningKeyError(f"expected {2 * KEY_BYTES} hex characters (a {KEY_BYTES}-byte "
                              f"key), got {len(text)} characters; {KEY_HINT}")
    try:
        secret = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise SigningKeyError(f"expected {2 * KEY_BYTES} hex characters (0-9, a-f), got other "
                              f"characters; {KEY_HINT}") from None
    if not any(secret):
        raise SigningKeyError("expected a secret key, got all zeros (which turns signing off)")
    return SigningKey(secret)


def load_key(path: Path) -> SigningKey:
    try:
        with open(path, "rb") as f:
            data = f.read(4 * KEY_BYTES + 64)
    except FileNotFoundError:
        raise SigningKeyError(f"key file not found: {path}") from None
    except IsADirectoryError:
        raise SigningKeyError(f"expected a key file, got a directory: {path}") from None
    except OSError as e:
        raise SigningKeyError(f"cannot read key file {path}: {e.strerror or e}") from None
    return parse_key(data)


def state_path_for(key_path: Path) -> Path:
    """Where the timestamps of a key are kept: beside it, ``<key file>.timestamp``."""
    return key_path.with_name(key_path.name + ".timestamp")


def unix_to_ticks(unix_s: float) -> int:
    return max(0, int((unix_s - EPOCH_2015_S) * TICKS_PER_S))


def read_state(path: Path) -> int:
    """The saved timestamp (0 if there is no state file yet)."""
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        return 0
    except (OSError, UnicodeDecodeError) as e:
        raise SigningKeyError(f"cannot read signing timestamps {path}: {e}") from None
    if not text.isdigit() or int(text) > MAX_TICKS:
        raise SigningKeyError(f"signing timestamps {path}: expected one whole number of 10 us "
                              "ticks since 2015 (delete the file only if no timestamp after "
                              "it was ever used)")
    return int(text)


class TimestampStore:
    """Monotonic signing timestamps, persisted ahead of use (see the module docstring).

    ``unix_now`` gives the wall clock in Unix seconds (injected: tests turn it back to
    simulate a restart with a wrong clock). Raises :class:`SigningKeyError` if the state
    cannot be read or written at start.
    """

    def __init__(self, path: Path, *, lock_path: Path, unix_now: Callable[[], float]) -> None:
        self.path, self.lock_path, self._unix_now = path, lock_path, unix_now
        self.writes = 0
        self.write_errors = 0
        self._mutex = threading.Lock()
        self._writer: threading.Thread | None = None
        saved = read_state(path)
        self._last = max(saved, self._now_ticks())
        self._saved = self._last
        try:
            self._save(self._last + LEASE_TICKS)
        except OSError as e:
            raise SigningKeyError(f"cannot write signing timestamps {path}: "
                                  f"{e.strerror or e}") from None

    @classmethod
    def beside(cls, key_path: Path, *, unix_now: Callable[[], float]) -> TimestampStore:
        return cls(state_path_for(key_path), lock_path=key_path, unix_now=unix_now)

    def _now_ticks(self) -> int:
        return unix_to_ticks(self._unix_now())

    @property
    def current(self) -> int:
        """The newest timestamp used or correctly received."""
        return self._last

    def next(self) -> int:
        """A timestamp greater than every one before. The state file is rewritten on a
        background thread once half the lease is used (so a slow disk never stalls the
        link); only if the lease runs out first does this wait for the write."""
        t = max(self._last + 1, self._now_ticks())
        if t > self._saved:
            self._save_or_warn(t + LEASE_TICKS)
        elif t > self._saved - LEASE_TICKS // 2 and self._writer is None:
            self._writer = threading.Thread(target=self._save_or_warn, args=(t + LEASE_TICKS,),
                                            name="signing timestamps", daemon=True)
            self._writer.start()
        self._last = t
        return t

    def join(self, timeout_s: float = 5.0) -> None:
        """Wait for a background write (tests, clean shutdown)."""
        writer = self._writer
        if writer is not None:
            writer.join(timeout_s)

    def _save_or_warn(self, value: int) -> None:
        try:
            self._save(value)
        except OSError as e:  # keep flying; tried again after the next lease
            self.write_errors += 1
            self._saved = max(self._saved, value)
            log.warning("cannot save signing timestamps to %s: %s", self.path, e.strerror or e)
        finally:
            if threading.current_thread() is self._writer:
                self._writer = None

    def observe(self, t: int) -> None:
        """A correctly signed frame's timestamp: ours never falls behind it."""
        if t > self._last:
            self._last = t

    def _save(self, value: int) -> None:
        with self._mutex, open(self.lock_path, "rb") as lock:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
            try:
                value = max(value, read_state(self.path))
                tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
                with open(tmp, "w", encoding="ascii") as f:
                    f.write(f"{value}\n")
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, self.path)
                with contextlib.suppress(OSError):
                    fd = os.open(self.path.parent, os.O_RDONLY)
                    try:
                        os.fsync(fd)
                    finally:
                        os.close(fd)
            finally:
                fcntl.flock(lock.fileno(), fcntl.LOCK_UN)
        self._saved = value
        self.writes += 1


class Verdict(enum.Enum):
    TRUSTED = "trusted"
    UNTRUSTED = "untrusted"
    REJECTED = "rejected"


@dataclass
class SigningCounters:
    """What one source system sent us. ``unsigned``, ``bad_signature`` and ``replayed``
    count every frame without a valid signature, by reason; ``untrusted`` those of them
    kept as presence only (HEARTBEAT, RADIO_STATUS); the rest were dropped."""

    signed: int = 0
    untrusted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed - self.untrusted


def _crc(frame_without_crc: bytes | bytearray, crc_extra: int) -> bytes:
    crc = M.x25crc(frame_without_crc[1:])
    crc.accumulate(bytes([crc_extra]))
    return struct.pack("<H", crc.crc)


def _crc_extra(frame: bytes) -> int | None:
    cls = M.mavlink_map.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    return None if cls is None else cls.crc_extra


def strip_signature(frame: bytes) -> bytes:
    """``frame`` without its signature block (flag cleared, CRC recomputed), as the spec
    asks of telemetry logs; other frames are returned unchanged."""
    if len(frame) < 12 or frame[0] != M.PROTOCOL_MARKER_V2 or not frame[2] & SIGNED_FLAG:
        return frame
    end = 10 + frame[1]
    extra = _crc_extra(frame)
    if extra is None or len(frame) != end + 2 + SIGNATURE_LEN:
        return frame
    head = bytearray(frame[:end])
    head[2] &= ~SIGNED_FLAG & 0xFF
    return bytes(head) + _crc(head, extra)


class LinkSigner:
    """Signing and checking for one channel (one ``link_id``) with one key."""

    def __init__(self, key: SigningKey, stamps: TimestampStore, *, link_id: int) -> None:
        if not 0 <= link_id <= 255:
            raise ValueError(f"link_id must be 0..255, got {link_id}")
        self.key, self.stamps, self.link_id = key, stamps, link_id
        self._streams: dict[tuple[int, int, int], int] = {}
        self.by_system: dict[int, SigningCounters] = {}
        self.signed_out = 0
        #: frames we could not sign (MAVLink 1, unknown id, bad CRC): never sent
        self.unsignable = 0

    def sign(self, frame: bytes) -> bytes | None:
        """The signed frame, or None if it cannot be signed (then it must not be sent)."""
        frame = strip_signature(frame)
        extra = _crc_extra(frame) if _is_v2(frame) and not frame[2] & SIGNED_FLAG else None
        end = 10 + frame[1] if extra is not None else 0
        if extra is None or len(frame) != end + 2 or frame[end:] != _crc(frame[:end], extra):
            self.unsignable += 1
            return None
        head = bytearray(frame[:end])
        head[2] |= SIGNED_FLAG
        body = (bytes(head) + _crc(head, extra) + bytes([self.link_id])
                + self.stamps.next().to_bytes(6, "little"))
        self.signed_out += 1
        return body + hashlib.sha256(self.key.secret + body).digest()[:6]

    def counters(self, sysid: int) -> SigningCounters:
        return self.by_system.setdefault(sysid, SigningCounters())

    def check(self, msg: M.MAVLink_message) -> Verdict:
        """The verdict on a received message (its raw frame, as pymavlink decoded it)."""
        c = self.counters(msg.get_srcSystem())
        reason = self._verify(bytes(msg.get_msgbuf()), msg.get_srcSystem(),
                              msg.get_srcComponent())
        if reason is None:
            c.signed += 1
            return Verdict.TRUSTED
        setattr(c, reason, getattr(c, reason) + 1)
        if msg.get_msgId() in UNSIGNED_IDS:
            c.untrusted += 1
            return Verdict.UNTRUSTED
        return Verdict.REJECTED

    def _verify(self, buf: bytes, sysid: int, compid: int) -> str | None:
        """None for a valid signature on a new timestamp, else the counter to raise."""
        if not _is_v2(buf) or not buf[2] & SIGNED_FLAG:
            return "unsigned"
        end = 12 + buf[1]
        expected = hashlib.sha256(self.key.secret + buf[:end + 7]).digest()[:6]
        if len(buf) != end + SIGNATURE_LEN or not hmac.compare_digest(expected, buf[end + 7:]):
            return "bad_signature"
        stream = (buf[end], sysid, compid)
        t = int.from_bytes(buf[end + 1:end + 7], "little")
        last = self._streams.get(stream)
        if (t <= last) if last is not None else (t + NEW_STREAM_TICKS < self.stamps.current):
            return "replayed"
        self._streams[stream] = t
        self.stamps.observe(t)
        return None

    def hint(self, sysid: int) -> str | None:
        """Why nothing trusted came from ``sysid``, if frames did arrive."""
        c = self.by_system.get(sysid)
        if c is None or c.signed:
            return None
        parts = [f"{n} {what}" for n, what in ((c.unsigned, "unsigned"),
                                               (c.bad_signature, "wrongly signed"),
                                               (c.replayed, "replayed")) if n]
        if not parts:
            return None
        return (f"signing: no correctly signed frame from it, only {', '.join(parts)}; does "
                f"the vehicle sign with key {self.key.key_id}?")


def _is_v2(frame: bytes) -> bool:
    return len(frame) >= 12 and frame[0] == M.PROTOCOL_MARKER_V2
