"""The one place that reads time.

Everything else takes a :class:`Clock` (``now()`` and ``sleep_until(t)``) as an
argument: the wall clock for live flights, a scaled clock for faster-than-real
time against ``vehicle_sim``, and a manual clock for tests and the fast-time
simulator. ``perf_timer`` measures compute time only (benchmarks, planner step
statistics); it never drives behaviour.
"""

from __future__ import annotations

import asyncio
import math
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on this clock's time line."""
        ...

    async def sleep_until(self, t_s: float) -> None:
        """Return once ``now() >= t_s``, yielding to the event loop at least once."""
        ...


class WallClock:
    """Monotonic wall time in seconds since this clock was made, or since the Unix time
    ``origin_unix_s`` (a restarted ground service continues its mission clock)."""

    def __init__(self, origin_unix_s: float | None = None) -> None:
        self._t0 = _monotonic_origin(origin_unix_s)
        self.origin_unix_s = _unix_origin(origin_unix_s)

    def now(self) -> float:
        return time.monotonic() - self._t0

    async def sleep_until(self, t_s: float) -> None:
        await asyncio.sleep(max(0.0, t_s - self.now()))  # a deadline passed: yield once


class ScaledClock:
    """Wall time running ``speedup`` times faster than real time, from now or from the
    Unix time ``origin_unix_s`` (clock 0 was then: a resumed mission's clock continues)."""

    def __init__(self, speedup: float, origin_unix_s: float | None = None) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.speedup = float(speedup)
        self._t0 = _monotonic_origin(origin_unix_s)
        self.origin_unix_s = _unix_origin(origin_unix_s)

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.speedup

    async def sleep_until(self, t_s: float) -> None:
        await asyncio.sleep(max(0.0, (t_s - self.now()) / self.speedup))  # passed: yield once


def _monotonic_origin(origin_unix_s: float | None) -> float:
    """The monotonic time at which a clock started at ``origin_unix_s`` read 0."""
    now = time.monotonic()
    if origin_unix_s is None:
        return now
    return now - (time.time() - origin_unix_s)


def _unix_origin(origin_unix_s: float | None) -> float:
    return time.time() if origin_unix_s is None else float(origin_unix_s)


def clock_origin_unix_s(clock: Clock, speedup: float = 1.0) -> float:
    """The Unix time at which ``clock`` read 0 (for clocks that do not know it: now minus
    the clock's reading, at ``speedup`` clock seconds per wall second)."""
    origin = getattr(clock, "origin_unix_s", None)
    if origin is not None:
        return float(origin)
    return time.time() - clock.now() / speedup


class ManualClock:
    """Time that moves only when told to; sleepers wake when it passes their deadline."""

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
        if self._t >= t_s:
            await asyncio.sleep(0)  # a deadline passed: yield once, as the other clocks do
        while self._t < t_s:
            if self._changed is None:
                self._changed = asyncio.Event()
            await self._changed.wait()


def next_deadline(next_t: float, period_s: float, now_s: float) -> float:
    """The periodic deadline after ``next_t``, for a loop that has just run its tick at
    ``now_s``. Less than a period late, it is the next one in the schedule (due now, or
    soon: the loop keeps its rate). A period or more late, the ticks missed are skipped,
    in phase, rather than run back to back: a burst of stale setpoints would hold the
    event loop from every other stream and tell the vehicle nothing the latest one does
    not."""
    next_t += period_s
    if next_t <= now_s - period_s:
        next_t += (math.floor((now_s - next_t) / period_s) + 1) * period_s
    return next_t


def perf_timer() -> float:
    """High-resolution seconds for measuring compute time (not for behaviour)."""
    return time.perf_counter()


def unix_time_s() -> float:
    """Seconds since the Unix epoch, read once to anchor log timestamps (never for pacing)."""
    return time.time()


async def with_deadline(clock: Clock, awaitable, deadline_s: float):
    """Await ``awaitable`` until ``clock.now()`` reaches ``deadline_s``; then TimeoutError.

    The deadline runs on the injected clock (scaled, manual or wall), never on the
    event loop's own time, so timeouts follow simulated time.
    """
    task = asyncio.ensure_future(awaitable)
    timer = asyncio.ensure_future(clock.sleep_until(deadline_s))
    try:
        done, _ = await asyncio.wait({task, timer}, return_when=asyncio.FIRST_COMPLETED)
    except BaseException:
        task.cancel()
        raise
    finally:
        timer.cancel()
    if task in done:
        return task.result()
    task.cancel()
    raise TimeoutError(f"deadline {deadline_s:.3f} s passed")
