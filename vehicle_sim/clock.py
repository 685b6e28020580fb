"""The one module of ``vehicle_sim`` that reads or waits on time.

Everything else takes a :class:`Clock` (``now()`` and ``sleep_until(t)``):

- :class:`WallClock`: real time, for flying against real ground stations;
- :class:`ScaledClock`: simulated time running ``speedup`` times faster than the wall
  clock (``--speedup K``); every rate and ``time_boot_ms`` follow it;
- :class:`ManualClock`: time that moves only when told to (tests).

Times are seconds on the clock's own time line, starting near 0.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on this clock's time line."""
        ...

    async def sleep_until(self, t_s: float) -> None:
        """Return once ``now() >= t_s``."""
        ...


class ScaledClock:
    """Monotonic wall time, ``speedup`` times faster, in seconds since this clock was made."""

    def __init__(self, speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = float(speedup)
        self._t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.speedup

    async def sleep_until(self, t_s: float) -> None:
        delay_s = (t_s - self.now()) / self.speedup
        if delay_s > 0:
            await asyncio.sleep(delay_s)


class WallClock(ScaledClock):
    """Real time (a scaled clock with speedup 1)."""

    def __init__(self) -> None:
        super().__init__(1.0)


class ManualClock:
    """Time that moves only through :meth:`set` / :meth:`advance`; sleepers wake as it passes."""

    def __init__(self, t_s: float = 0.0) -> None:
        self._t = float(t_s)
        self._changed: asyncio.Event | None = None

    def now(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> None:
        self.set(self._t + dt_s)

    def set(self, t_s: float) -> None:
        if t_s < self._t:
            raise ValueError("a clock never runs backwards")
        self._t = float(t_s)
        if self._changed is not None:
            self._changed.set()
            self._changed = None

    async def sleep_until(self, t_s: float) -> None:
        while self._t < t_s:
            if self._changed is None:
                self._changed = asyncio.Event()
            await self._changed.wait()

    async def run_to(self, t_s: float, step_s: float) -> None:
        """Advance in steps of ``step_s`` up to ``t_s``, letting sleepers run after each step."""
        while self._t < t_s:
            self.set(min(t_s, self._t + step_s))
            await yield_to_loop()


async def yield_to_loop(times: int = 4) -> None:
    """Give other ready tasks a few turns of the event loop (no time passes)."""
    for _ in range(times):
        await asyncio.sleep(0)


def unix_time_s() -> float:
    """Seconds since the Unix epoch: only for MAVLink signing timestamps and the start of
    the simulated GPS clock (SYSTEM_TIME), never for pacing."""
    return time.time()


def wall_seconds() -> float:
    """Monotonic wall seconds, for reporting elapsed real time only (never for behaviour)."""
    return time.monotonic()
