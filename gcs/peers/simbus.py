"""The fast-time simulator's peer bus on emulated links (simulated time).

What is published on one tick arrives on a later tick: the first tick at or after its
emulated arrival time, and never the tick it was sent on (as with ``gcs.sim.MemoryBus``).
Each message is sized by its real payload encoding (gcs.peers.codec), so the bandwidth
cap counts the bytes a Zenoh bus would send.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from gcs.peers.codec import Message, encode, sender
from gcs.peers.linkmodel import DelayLine, LinkEmulator, NetworkModel

Positions = Callable[[], Mapping[int, np.ndarray]]


class LossyBus:
    """Every message goes through the emulator once per receiver."""

    def __init__(self, model: NetworkModel, vehicle_ids: list[int], positions: Positions) -> None:
        self.emulator = LinkEmulator(model)
        self._lines: dict[int, DelayLine[Message]] = {v: DelayLine() for v in vehicle_ids}
        self._ready: dict[int, list[Message]] = {v: [] for v in vehicle_ids}
        self._positions = positions
        self._now_s = 0.0

    def publish(self, msg: Message, t_s: float) -> None:
        src = sender(msg)
        size = len(encode(msg))
        where = self._positions()
        for dst, line in self._lines.items():
            if dst == src:
                continue
            a, b = where.get(src), where.get(dst)
            dist = None if a is None or b is None else float(np.hypot(*(a - b)))
            arrival = self.emulator.transmit(src=src, dst=dst, t_s=t_s, size_bytes=size,
                                             distance_m=dist)
            if arrival is not None:
                line.push(max(arrival, t_s + 1e-9), msg)

    def flip(self, now_s: float) -> None:
        """Release what has arrived by ``now_s`` (call at the start of a tick)."""
        self._now_s = now_s
        for vid, line in self._lines.items():
            self._ready[vid] = line.pop_due(now_s + 1e-9)

    def deliver(self, vehicle_id: int) -> list[Message]:
        return self._ready.get(vehicle_id, [])
