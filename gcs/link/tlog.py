"""Telemetry logs (``.tlog``): every frame sent and received, each preceded by an
8-byte big-endian timestamp in microseconds since the Unix epoch (the format of
MAVProxy and QGroundControl; pymavlink's ``mavlogdump.py`` reads it).

Timestamps are ``epoch_s + clock.now()``: with a scaled clock they advance in mission
(simulated) time, so message rates read from a tlog are rates in simulated time.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


class TlogWriter:
    def __init__(self, path: Path, *, now: Callable[[], float], epoch_s: float,
                 append: bool = False) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        # append: a resumed mission continues its tlogs
        self._f: BinaryIO | None = open(path, "ab" if append else "wb")  # noqa: SIM115
        self._now = now
        self._epoch_s = epoch_s
        self.frames = 0

    def write(self, frame: bytes) -> None:
        if self._f is None:
            return
        us = int(round((self._epoch_s + self._now()) * 1e6))
        self._f.write(struct.pack(">Q", us) + frame)
        self.frames += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
