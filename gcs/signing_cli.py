"""``gcs signing``: make a signing key file, and put a key on a vehicle.

```
gcs signing new-key PATH
gcs signing provision --connect URL --sysid N --key-file PATH [--timeout S]
```

``new-key`` writes 32 random bytes as 64 hex characters and a newline (the key file of
:mod:`gcs.link.signing`), mode 0600, and refuses a file that exists. It prints the key's
id, never the key. ``provision`` opens ``--connect`` (UDP, TCP or a serial device, as
:func:`gcs.link.transport.parse_connection` reads them), waits for vehicle ``--sysid``,
sends it the key with SETUP_SIGNING and checks that the vehicle then signs with it and
answers a signed command (:func:`gcs.link.provision.provision_signing`). The key travels
in clear: provision over USB or a cable, never over the radio.

Exit codes: 0 done; 2 a bad flag or key file (:class:`SigningUsageError`, one line naming
the flag); 1 the vehicle did not take the key or could not be reached
(:class:`SigningFailed`, one line).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import secrets
from pathlib import Path
from typing import Any

DEFAULT_TIMEOUT_S = 10.0
MAX_TIMEOUT_S = 600.0


class SigningUsageError(Exception):
    """A bad flag or file for ``gcs signing`` (exit 2): ``FLAG: what was expected``."""

    def __init__(self, flag: str, message: str) -> None:
        super().__init__(f"{flag}: {message}")


class SigningFailed(Exception):
    """The vehicle did not take the key, or could not be reached (exit 1)."""


def add_parser(subparsers: Any) -> None:
    """Add ``signing`` (with ``new-key`` and ``provision``) to an argparse subparsers object."""
    s = subparsers.add_parser("signing", help="MAVLink 2 signing keys: make one, put one on a "
                              "vehicle")
    sub = s.add_subparsers(dest="signing_command", required=True)
    n = sub.add_parser("new-key", help="write a new random key file (mode 0600)")
    n.add_argument("path", type=Path, metavar="PATH", help="the key file to create")
    n.set_defaults(func=cmd_new_key)
    p = sub.add_parser("provision", help="send a key to a vehicle (SETUP_SIGNING) and check "
                       "that it signs with it")
    p.add_argument("--connect", required=True, metavar="URL",
                   help="udpin:/udpout:HOST:PORT, tcp:HOST:PORT or a serial device such as "
                        "/dev/ttyACM0,115200")
    p.add_argument("--sysid", required=True, metavar="N", help="the vehicle's system id")
    p.add_argument("--key-file", required=True, type=Path, metavar="PATH",
                   help="the key (64 hex characters); timestamps are kept in PATH.timestamp")
    p.add_argument("--timeout", default=str(DEFAULT_TIMEOUT_S), metavar="S",
                   help=f"give up after S seconds (default {DEFAULT_TIMEOUT_S:g})")
    p.set_defaults(func=cmd_provision)


def cmd_new_key(args: argparse.Namespace) -> int:
    from gcs.link.signing import parse_key

    path: Path = args.path
    text = secrets.token_hex(32) + "\n"
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SigningUsageError("PATH", f"{path} exists; expected a new file (a key is never "
                                "overwritten: vehicles or missions may use it)") from None
    except OSError as e:
        raise SigningUsageError("PATH", f"cannot create {path}: {e.strerror or e}") from None
    try:
        os.fchmod(fd, 0o600)  # whatever the umask
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        path.unlink(missing_ok=True)
        raise SigningUsageError("PATH", f"cannot write {path}: {e.strerror or e}") from None
    print(f"wrote {path} (key id {parse_key(text.encode()).key_id}, mode 0600); keep it "
          "private")
    return 0


def _sysid(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 255:
        raise SigningUsageError("--sysid", f"expected an integer 1..255, got {text!r}")
    return int(text)


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0 < value <= MAX_TIMEOUT_S:
        raise SigningUsageError("--timeout", f"expected a number of seconds in (0, "
                                f"{MAX_TIMEOUT_S:g}], got {text!r}")
    return value


def cmd_provision(args: argparse.Namespace) -> int:
    from gcs.clock import unix_time_s
    from gcs.link.signing import SigningKeyError, TimestampStore, load_key
    from gcs.link.transport import ConnectionStringError, parse_connection

    try:
        parse_connection(args.connect)
    except ConnectionStringError as e:
        raise SigningUsageError("--connect", str(e)) from None
    sysid, timeout_s = _sysid(args.sysid), _timeout(args.timeout)
    try:
        key = load_key(args.key_file)
        stamps = TimestampStore.beside(args.key_file, unix_now=unix_time_s)
    except SigningKeyError as e:
        raise SigningUsageError("--key-file", str(e)) from None
    try:
        result = asyncio.run(_provision(args.connect, sysid, key, stamps, timeout_s))
    finally:
        stamps.join()
    print(f"vehicle {sysid}: signing on with key {result.key_id}: {result.signed_in} "
          f"correctly signed frame(s) from it, a signed REQUEST_MESSAGE answered "
          f"{result.ack_name}, {result.took_s:.1f} s")
    return 0


async def _provision(text: str, sysid: int, key, stamps, timeout_s: float):
    from gcs.clock import WallClock
    from gcs.link.connection import MavConnection
    from gcs.link.provision import ProvisionError, provision_signing
    from gcs.link.transport import ConnectionStringError
    from gcs.link.vehicle import VehicleLink

    conn = MavConnection(text)
    try:
        await conn.open()
    except ConnectionStringError as e:
        raise SigningUsageError("--connect", str(e)) from None
    except OSError as e:
        raise SigningFailed(f"--connect {text}: cannot open: {e.strerror or e}") from None
    link = VehicleLink(conn=conn, sysid=sysid, clock=WallClock())
    beat = asyncio.ensure_future(link.heartbeat_loop())
    try:
        return await provision_signing(link, key, stamps, timeout_s=timeout_s)
    except ProvisionError as e:
        raise SigningFailed(str(e)) from None
    finally:
        beat.cancel()
        link.close()
        conn.close()
