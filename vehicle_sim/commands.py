"""The command protocol's duplicate rule.

A COMMAND_LONG/COMMAND_INT is a *repeat* of the last command with the same id from the
same sender (system, component) when its parameters are bit-for-bit the same, it comes
within ``window_s`` of simulated time, and its ``confirmation`` is not lower (a
duplicated datagram has the same confirmation, a retry after a lost ACK a higher one).
A repeat of an *accepted* command is not executed again: the original result is
acknowledged again. A repeat of a refused command is simply tried again (the vehicle's
state may have changed, and trying is harmless). Anything else (other parameters,
another command in between with the same id, a confirmation that went back down, or a
late arrival) is a new command and is executed. Queries (REQUEST_MESSAGE,
GET_MESSAGE_INTERVAL, REQUEST_AUTOPILOT_CAPABILITIES) are always answered again.

Neither autopilot has such a rule (PX4 and ArduPilot execute every COMMAND_LONG they
receive); it is vehicle_sim's, so that a duplicated datagram never runs an action twice.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class _Entry:
    params: bytes
    confirmation: int
    result: int
    t_s: float


class CommandCache:
    def __init__(self, window_s: float = 3.0, max_entries: int = 256) -> None:
        self.window_s = window_s
        self.max_entries = max_entries
        self._last: dict[tuple[int, int, int], _Entry] = {}

    @staticmethod
    def key_params(values: tuple[float, ...]) -> bytes:
        return struct.pack(f"<{len(values)}d", *values)

    def repeat_result(self, sender: tuple[int, int], command: int, params: bytes,
                      confirmation: int, t_s: float) -> int | None:
        """The earlier result if this is a repeat, else None."""
        e = self._last.get((sender[0], sender[1], command))
        if e is None or e.params != params or confirmation < e.confirmation or e.result != 0:
            return None
        if t_s - e.t_s > self.window_s:
            return None
        self._last[(sender[0], sender[1], command)] = _Entry(
            params=params, confirmation=confirmation, result=e.result, t_s=t_s)
        return e.result

    def store(self, sender: tuple[int, int], command: int, params: bytes, confirmation: int,
              result: int, t_s: float) -> None:
        if len(self._last) >= self.max_entries:
            self._last.pop(next(iter(self._last)))
        self._last[(sender[0], sender[1], command)] = _Entry(
            params=params, confirmation=confirmation, result=result, t_s=t_s)
