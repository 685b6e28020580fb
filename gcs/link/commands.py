"""The MAVLink command protocol: COMMAND_LONG with retries, COMMAND_ACK as a future.

Rules (MAVLink command protocol):

- a command is sent, and re-sent after ``timeout_s`` without an ACK, up to
  ``attempts`` times; each re-send increments ``confirmation`` (0, 1, 2, ...) so the
  vehicle can tell a retry from a new command;
- the ACK that answers it has the same ``command``, comes from the target component,
  and is addressed to us (``target_system`` our sysid, or 0 from autopilots that do
  not fill it in);
- ``MAV_RESULT_IN_PROGRESS`` extends the wait (without re-sending) by ``timeout_s``;
- ``ACCEPTED`` returns; any other result raises :class:`CommandRejected`; no answer
  after every attempt raises :class:`CommandTimeout`;
- one command per (component, command id) is in flight at a time; others queue.

Timeouts run on the injected clock.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence

from gcs.clock import Clock, with_deadline
from gcs.link.codec import M

RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                4: "FAILED", 5: "IN_PROGRESS", 6: "CANCELLED"}


def command_name(command: int) -> str:
    enum = M.enums["MAV_CMD"].get(command)
    return enum.name if enum is not None else str(command)


class CommandError(Exception):
    """A command that did not succeed."""


class CommandRejected(CommandError):
    """The vehicle answered with a result other than ACCEPTED."""

    def __init__(self, command: int, result: int) -> None:
        super().__init__(command, result)
        self.command = command
        self.result = result

    def __str__(self) -> str:
        return (f"{command_name(self.command)} rejected: "
                f"{RESULT_NAMES.get(self.result, str(self.result))}")


class CommandTimeout(CommandError):
    """No COMMAND_ACK after every attempt."""

    def __init__(self, command: int, attempts: int) -> None:
        super().__init__(command, attempts)
        self.command = command
        self.attempts = attempts

    def __str__(self) -> str:
        return f"{command_name(self.command)}: no answer after {self.attempts} attempt(s)"


class CommandSender:
    def __init__(self, *, target_system: int, own_system: int, clock: Clock,
                 send: Callable[[M.MAVLink_message], None]) -> None:
        self.target_system = target_system
        self.own_system = own_system
        self.clock = clock
        self._send = send
        self._pending: dict[tuple[int, int], asyncio.Future] = {}
        self._locks: dict[tuple[int, int], asyncio.Lock] = {}
        self.sent = 0
        self.retries = 0
        self.acks_unmatched = 0
        #: called once per command sent (not per retry) with (command, params, component)
        self.on_send: Callable[[int, list[float], int], None] | None = None

    def on_ack(self, msg: M.MAVLink_message) -> bool:
        """Resolve the pending command this ACK answers; False if it answers none."""
        if msg.target_system not in (0, self.own_system):
            self.acks_unmatched += 1
            return False
        fut = self._pending.get((msg.get_srcComponent(), msg.command))
        if fut is None or fut.done():
            self.acks_unmatched += 1
            return False
        fut.set_result(msg.result)
        return True

    async def send(self, command: int, params: Sequence[float] = (), *, component: int = 1,
                   timeout_s: float = 1.0, attempts: int = 3) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if len(p) != 7 or attempts < 1:
            raise ValueError("a command has at most 7 params and needs at least one attempt")
        if self.on_send is not None:
            self.on_send(command, p, component)
        key = (component, command)
        lock = self._locks.setdefault(key, asyncio.Lock())
        async with lock:
            fut = asyncio.get_running_loop().create_future()
            self._pending[key] = fut
            try:
                result = await self._attempts(command, p, component, timeout_s, attempts, fut)
            finally:
                self._pending.pop(key, None)
        if result != M.MAV_RESULT_ACCEPTED:
            raise CommandRejected(command, result)

    async def _attempts(self, command: int, p: list[float], component: int, timeout_s: float,
                        attempts: int, fut: asyncio.Future) -> int:
        for confirmation in range(attempts):
            if confirmation:
                self.retries += 1
            self.sent += 1
            self._send(M.MAVLink_command_long_message(
                self.target_system, component, command, min(confirmation, 255), *p))
            deadline = self.clock.now() + timeout_s
            while True:
                try:
                    result = await with_deadline(self.clock, asyncio.shield(fut), deadline)
                except TimeoutError:
                    break
                if result != M.MAV_RESULT_IN_PROGRESS:
                    return result
                fut = self._renew(component, command)
                deadline = self.clock.now() + timeout_s
        raise CommandTimeout(command, attempts)

    def _renew(self, component: int, command: int) -> asyncio.Future:
        fut = asyncio.get_running_loop().create_future()
        self._pending[(component, command)] = fut
        return fut


NAN = math.nan
