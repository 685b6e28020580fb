"""Vehicle-wide one-shot messages that every MAVLink channel of the vehicle reads once.

A vehicle has one channel per link (the ground link, a companion link). Status texts
and events such as "home was set" happen once per vehicle; each channel reads them and
decides by its profile's rule whether to send them on its link (ArduPilot sends status
texts only to active channels, PX4 to all). Items are kept until every subscribed
channel has read them, and never more than ``MAX_ITEMS``.
"""

from __future__ import annotations

from collections import deque
from typing import Any

MAX_ITEMS = 512


class Outbox:
    def __init__(self) -> None:
        self._items: deque[Any] = deque()
        self._first = 0  # sequence number of _items[0]
        self._cursors: dict[int, int] = {}

    @property
    def _end(self) -> int:
        return self._first + len(self._items)

    def post(self, item: Any) -> None:
        self._items.append(item)
        while len(self._items) > MAX_ITEMS:
            self._items.popleft()
            self._first += 1

    def subscribe(self, key: int) -> None:
        """A new reader: it sees what is posted from now on."""
        self._cursors[key] = self._end

    def read(self, key: int) -> list[Any]:
        """Everything posted since this reader's last read."""
        start = max(self._cursors.get(key, self._end), self._first)
        out = [self._items[k - self._first] for k in range(start, self._end)]
        self._cursors[key] = self._end
        low = min(self._cursors.values())
        while self._items and self._first < low:
            self._items.popleft()
            self._first += 1
        return out
