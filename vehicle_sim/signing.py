"""MAVLink 2 message signing for the simulated vehicle, as PX4 does it with signing on.

Our own code, not the ground service's (``vehicle_sim`` never imports ``gcs``), after
https://mavlink.io/en/guide/message_signing.html:

- the key file holds exactly 64 hex characters (whitespace around them ignored);
- every frame the vehicle sends is signed with the link's id and a timestamp (10 µs
  ticks since 2015) that only grows: ``max(last + 1, now)``, raised to every correctly
  signed timestamp received, and saved 10 s ahead of use in ``<key file>.timestamp``
  (atomic rename, the maximum of what is there kept, under an flock on the key file; on
  a background thread once half of that is used), so a restarted simulator starts from
  ``max(saved, now) + 1``;
- a received frame is *trusted* if its signature is right and its timestamp is newer
  than the last of its (link id, system, component) stream (a new stream: at most one
  minute behind ours). The signature is checked before the stream's timestamp moves, so
  a forged frame cannot lock out the ground station. HEARTBEAT and RADIO_STATUS without
  a valid signature are *untrusted*: they make the sender a peer that receives telemetry
  and nothing else (no GCS-contact failsafe reset). Everything else unsigned or wrongly
  signed is *rejected*: counted, never acted on.
"""

from __future__ import annotations

import contextlib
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

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
log = logging.getLogger("vehicle_sim")
KEY_BYTES = 32
TICKS_PER_S = 100_000
EPOCH_2015_S = 1420070400
MAX_TICKS = (1 << 48) - 1
NEW_STREAM_TICKS = 6_000_000
LEASE_TICKS = 10 * TICKS_PER_S
SIGNED = M.MAVLINK_IFLAG_SIGNED
UNSIGNED_OK = (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS)
TRUSTED, UNTRUSTED, REJECTED = "trusted", "untrusted", "rejected"


class SigningKeyError(ValueError):
    """An unusable key file or timestamp state; the text never quotes the file."""


class SigningKey:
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
        """The ground service's key id of the same key (a hash, never the key)."""
        return hashlib.sha256(b"gcs signing key id\0" + self._secret).hexdigest()[:8]

    def __repr__(self) -> str:
        return f"SigningKey(id={self.key_id})"

    __str__ = __repr__


def parse_key(data: bytes) -> SigningKey:
    text = data.strip()
    hint = "make one with: python -c \"import secrets; print(secrets.token_hex(32))\" > fleet.key"
    if len(text) != 2 * KEY_BYTES:
        raise SigningKeyError(f"expected {2 * KEY_BYTES} hex characters (a {KEY_BYTES}-byte "
                              f"key), got {len(text)} characters; {hint}")
    try:
        secret = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise SigningKeyError(f"expected {2 * KEY_BYTES} hex characters (0-9, a-f), got other "
                              f"characters; {hint}") from None
    if secret == bytes(KEY_BYTES):
        raise SigningKeyError("expected a secret key, got all zeros (which turns signing off)")
    return SigningKey(secret)


def load_key(path: Path) -> SigningKey:
    try:
        data = Path(path).read_bytes()[: 4 * KEY_BYTES + 64]
    except FileNotFoundError:
        raise SigningKeyError(f"key file not found: {path}") from None
    except IsADirectoryError:
        raise SigningKeyError(f"expected a key file, got a directory: {path}") from None
    except OSError as e:
        raise SigningKeyError(f"cannot read key file {path}: {e.strerror or e}") from None
    return parse_key(data)


def state_path_for(key_path: Path) -> Path:
    return key_path.with_name(key_path.name + ".timestamp")


def _read_state(path: Path) -> int:
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        return 0
    except (OSError, UnicodeDecodeError) as e:
        raise SigningKeyError(f"cannot read signing timestamps {path}: {e}") from None
    if not text.isdigit() or int(text) > MAX_TICKS:
        raise SigningKeyError(f"signing timestamps {path}: expected one whole number of 10 us "
                              "ticks since 2015")
    return int(text)


class TimestampStore:
    """Signing timestamps that never repeat, even across restarts (module docstring)."""

    def __init__(self, path: Path, *, lock_path: Path, unix_now: Callable[[], float]) -> None:
        self.path, self.lock_path, self._unix_now = path, lock_path, unix_now
        self.writes = 0
        self._mutex = threading.Lock()
        self._writer: threading.Thread | None = None
        self._last = max(_read_state(path), self._now())
        self._saved = self._last
        try:
            self._save(self._last + LEASE_TICKS)
        except OSError as e:
            raise SigningKeyError(f"cannot write signing timestamps {path}: "
                                  f"{e.strerror or e}") from None

    @classmethod
    def beside(cls, key_path: Path, *, unix_now: Callable[[], float]) -> TimestampStore:
        return cls(state_path_for(key_path), lock_path=key_path, unix_now=unix_now)

    def _now(self) -> int:
        return max(0, int((self._unix_now() - EPOCH_2015_S) * TICKS_PER_S))

    @property
    def current(self) -> int:
        return self._last

    def next(self) -> int:
        """The next timestamp; the state is rewritten in the background once half the
        lease is used, and waited for only if the lease ran out first."""
        t = max(self._last + 1, self._now())
        if t > self._saved:
            self._save_logged(t + LEASE_TICKS)
        elif t > self._saved - LEASE_TICKS // 2 and self._writer is None:
            self._writer = threading.Thread(target=self._save_logged, args=(t + LEASE_TICKS,),
                                            daemon=True)
            self._writer.start()
        self._last = t
        return t

    def join(self, timeout_s: float = 5.0) -> None:
        writer = self._writer
        if writer is not None:
            writer.join(timeout_s)

    def _save_logged(self, value: int) -> None:
        try:
            self._save(value)
        except OSError as e:
            self._saved = max(self._saved, value)
            log.warning("cannot save signing timestamps to %s: %s", self.path, e)
        finally:
            if threading.current_thread() is self._writer:
                self._writer = None

    def observe(self, t: int) -> None:
        self._last = max(self._last, t)

    def _save(self, value: int) -> None:
        with self._mutex:
            self._save_locked(value)

    def _save_locked(self, value: int) -> None:
        fd = os.open(self.lock_path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            value = max(value, _read_state(self.path))
            tmp = self.path.parent / f".{self.path.name}.{os.getpid()}"
            with open(tmp, "w", encoding="ascii") as f:
                f.write(f"{value}\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
            with contextlib.suppress(OSError):
                dfd = os.open(self.path.parent, os.O_RDONLY)
                os.fsync(dfd)
                os.close(dfd)
        finally:
            os.close(fd)  # releases the lock
        self._saved = value
        self.writes += 1


@dataclass
class SigningStats:
    signed_in: int = 0
    untrusted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    signed_out: int = 0
    unsignable: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed - self.untrusted


def _crc16(frame: bytes, crc_extra: int) -> bytes:
    crc = M.x25crc(frame[1:])
    crc.accumulate(bytes([crc_extra]))
    return struct.pack("<H", crc.crc)


class LinkSigning:
    """One UDP link's signing: sign what goes out, sort what comes in."""

    def __init__(self, key: SigningKey, stamps: TimestampStore, link_id: int) -> None:
        self.key, self.stamps, self.link_id = key, stamps, link_id
        self.stats = SigningStats()
        self._last: dict[tuple[int, int, int], int] = {}

    def sign(self, frame: bytes) -> bytes | None:
        """A frame as pymavlink encoded it (MAVLink 2, unsigned), signed; None otherwise."""
        if len(frame) < 12 or frame[0] != M.PROTOCOL_MARKER_V2 or frame[2] & SIGNED:
            self.stats.unsignable += 1
            return None
        n = 10 + frame[1]
        cls = M.mavlink_map.get(int.from_bytes(frame[7:10], "little"))
        if cls is None or len(frame) != n + 2:
            self.stats.unsignable += 1
            return None
        head = bytes(frame[:2]) + bytes([frame[2] | SIGNED]) + bytes(frame[3:n])
        out = (head + _crc16(head, cls.crc_extra) + bytes([self.link_id])
               + self.stamps.next().to_bytes(6, "little"))
        self.stats.signed_out += 1
        return out + hashlib.sha256(self.key.secret + out).digest()[:6]

    def check(self, msg) -> str:
        """TRUSTED, UNTRUSTED (HEARTBEAT / RADIO_STATUS, by message id alone) or REJECTED."""
        why = self._why_not(bytes(msg.get_msgbuf()), msg.get_srcSystem(),
                            msg.get_srcComponent())
        if why is None:
            self.stats.signed_in += 1
            return TRUSTED
        setattr(self.stats, why, getattr(self.stats, why) + 1)
        if msg.get_msgId() in UNSIGNED_OK:
            self.stats.untrusted += 1
            return UNTRUSTED
        return REJECTED

    def _why_not(self, buf: bytes, sysid: int, compid: int) -> str | None:
        if len(buf) < 12 or buf[0] != M.PROTOCOL_MARKER_V2 or not buf[2] & SIGNED:
            return "unsigned"
        n = 12 + buf[1]
        if len(buf) != n + 13:
            return "bad_signature"
        want = hashlib.sha256(self.key.secret + buf[: n + 7]).digest()[:6]
        if not hmac.compare_digest(want, buf[n + 7:]):
            return "bad_signature"
        t = int.from_bytes(buf[n + 1: n + 7], "little")
        stream = (buf[n], sysid, compid)
        if stream in self._last:
            if t <= self._last[stream]:
                return "replayed"
        elif t + NEW_STREAM_TICKS < self.stamps.current:
            return "replayed"
        self._last[stream] = t
        self.stamps.observe(t)
        return None
