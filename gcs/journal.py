"""The mission journal: an append-only, fsync'd record of a mission in ``--out``.

File ``DIR/journal.jsonl``, one record per line::

    <crc32 of the JSON bytes, 8 lowercase hex digits> <compact JSON object>\\n

Every record has ``kind`` and ``clock_s`` (the mission clock when it was written).
Kinds: ``start`` (the mission, the clock origin and speedup, each vehicle's ground
connection with its bound port, the vehicle-sim PIDs), ``search`` (the common search
start), ``detection``, ``snapshot`` (every vehicle's belief and the team's found set),
``state`` (a vehicle's periodic state and its path samples since the last one),
``command`` (a COMMAND_LONG sent), ``resume`` (the ground service came back) and
``end``. :mod:`gcs.resume` writes and reads their fields.

Each record is one ``os.write`` on an ``O_APPEND`` descriptor, so a killed process
leaves whole records behind (the kernel has them); :meth:`JournalWriter.append` with
``sync=True`` also fsyncs, so the record survives a power cut too. Detections,
snapshots and the start, search, resume and end records are synced at once; states
and commands are synced in batches (:meth:`JournalWriter.sync`, once a second of
mission time).

Reading: a last record that is incomplete or fails its check (a crash mid-write) is
skipped with a warning; a bad record with good ones after it is corruption, an error
naming the file and the record number.
"""

from __future__ import annotations

import base64
import json
import os
import threading
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

JOURNAL_NAME = "journal.jsonl"
FORMAT_VERSION = 1


class JournalError(Exception):
    """A journal that cannot be used; the text names the file (and the record)."""


def frame(record: dict[str, Any]) -> bytes:
    """One record as its line: CRC-32 (hex) of the JSON, a space, the JSON, a newline."""
    body = json.dumps(record, separators=(",", ":"), allow_nan=False).encode()
    return b"%08x %s\n" % (zlib.crc32(body), body)


def unframe(line: bytes) -> dict[str, Any] | None:
    """The record in one line (without its newline), or None if it fails its check."""
    if len(line) < 10 or line[8:9] != b" ":
        return None
    try:
        crc = int(line[:8], 16)
    except ValueError:
        return None
    body = line[9:]
    if zlib.crc32(body) != crc:
        return None
    try:
        record = json.loads(body)
    except ValueError:
        return None
    return record if isinstance(record, dict) and isinstance(record.get("kind"), str) else None


@dataclass
class JournalRead:
    """The good records of a journal, and what was wrong with its tail."""

    path: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    #: bytes up to the end of the last good record (a resumed journal is cut here)
    good_bytes: int = 0
    warnings: list[str] = field(default_factory=list)

    def of_kind(self, kind: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["kind"] == kind]


def read_journal(path: Path) -> JournalRead:
    """Every record of the journal at ``path``; JournalError if it is missing or corrupt."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise JournalError(f"{path}: no journal here (was the mission run with this --out?)"
                           ) from None
    except OSError as e:
        raise JournalError(f"{path}: cannot be read: {e.strerror or e}") from None
    out = JournalRead(path=path)
    lines = data.split(b"\n")
    complete, tail = lines[:-1], lines[-1]
    offset = 0
    for n, line in enumerate(complete, start=1):
        record = unframe(line)
        if record is None:
            if n == len(complete) and not tail:
                out.warnings.append(f"{path}: record {n} is torn (a crash mid-write?): "
                                    "skipped")
                return out
            raise JournalError(f"{path}: record {n} is corrupt (its check fails), with good "
                               "records after it: refusing to guess")
        out.records.append(record)
        offset += len(line) + 1
        out.good_bytes = offset
    if tail:
        out.warnings.append(f"{path}: record {len(complete) + 1} is torn (a crash "
                            "mid-write?): skipped")
    return out


class JournalWriter:
    """Appends records to a journal; ``sync=True`` makes the record durable at once."""

    def __init__(self, path: Path, *, truncate_to: int | None = None) -> None:
        """Open ``path`` for appending (created if missing). ``truncate_to`` cuts a torn
        tail first (the good length from :func:`read_journal`)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        new = not path.exists()
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if truncate_to is not None and os.fstat(self._fd).st_size != truncate_to:
            os.ftruncate(self._fd, truncate_to)
            os.fsync(self._fd)
        if new:
            _sync_dir(path.parent)
        self._unsynced = 0
        self.records = 0
        self.syncs = 0
        self._lock = threading.Lock()  # snapshots are written from a worker thread

    def append(self, record: dict[str, Any], *, sync: bool = False) -> None:
        line = frame(record)
        with self._lock:
            if self._fd < 0:
                return
            written = os.write(self._fd, line)
            while written < len(line):  # a regular file takes it all; be exact regardless
                written += os.write(self._fd, line[written:])
            self.records += 1
            self._unsynced += 1
        if sync:
            self.sync()

    def sync(self) -> None:
        """fsync what was appended since the last sync (nothing to do: no call)."""
        with self._lock:
            if self._fd < 0 or not self._unsynced:
                return
            self._unsynced = 0
            fd = self._fd
            self.syncs += 1
        os.fsync(fd)

    def close(self) -> None:
        self.sync()
        with self._lock:
            if self._fd >= 0:
                os.close(self._fd)
                self._fd = -1


def _sync_dir(folder: Path) -> None:
    """fsync a folder, so a new file's name survives a power cut (where supported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def encode_array(a: np.ndarray) -> dict[str, Any]:
    """An array as JSON: dtype, shape and base64 of its zlib-compressed bytes (exact)."""
    a = np.ascontiguousarray(a)
    if a.dtype == np.bool_:
        raw, dtype = np.packbits(a.reshape(-1)).tobytes(), "bool"
    else:
        raw, dtype = a.astype(a.dtype.newbyteorder("<")).tobytes(), a.dtype.str.lstrip("<>=|")
    return {"dtype": dtype, "shape": list(a.shape),
            "zlib_b64": base64.b64encode(zlib.compress(raw, 1)).decode("ascii")}


def decode_array(d: dict[str, Any]) -> np.ndarray:
    raw = zlib.decompress(base64.b64decode(d["zlib_b64"]))
    shape = tuple(int(n) for n in d["shape"])
    if d["dtype"] == "bool":
        n = int(np.prod(shape))
        return np.unpackbits(np.frombuffer(raw, dtype=np.uint8))[:n].astype(bool).reshape(shape)
    return np.frombuffer(raw, dtype=np.dtype("<" + d["dtype"])).astype(
        np.dtype(d["dtype"])).reshape(shape)
