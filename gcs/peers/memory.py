"""The in-memory peer bus (one process, several agents)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from gcs.searcher import PeerState


@dataclass(frozen=True, kw_only=True)
class TargetReport:
    """A vehicle found a target: the team's found list is the union of these."""

    vehicle: int
    key: int
    t_s: float
    x_m: float
    y_m: float


Message = PeerState | TargetReport


class PeerBusError(Exception):
    """A bus that cannot open (a router not reachable, credentials refused); one line
    for the operator."""


class PeerBus(Protocol):
    def publish(self, msg: Message) -> None: ...

    def drain(self, vehicle_id: int) -> list[Message]: ...

    def vanished(self) -> list[int]: ...


class MemoryPeerBus:
    """Every published message is queued for every other subscribed vehicle."""

    def __init__(self, vehicle_ids: list[int] | tuple[int, ...] = ()) -> None:
        self._queues: dict[int, list[Message]] = {v: [] for v in vehicle_ids}

    def subscribe(self, vehicle_id: int) -> None:
        self._queues.setdefault(vehicle_id, [])

    def publish(self, msg: Message) -> None:
        sender = msg.id if isinstance(msg, PeerState) else msg.vehicle
        for vid, q in self._queues.items():
            if vid != sender:
                q.append(msg)

    def vanished(self) -> list[int]:
        """Nobody vanishes from one process's memory."""
        return []

    def drain(self, vehicle_id: int) -> list[Message]:
        q = self._queues.get(vehicle_id)
        if not q:
            return []
        out = list(q)
        q.clear()
        return out
