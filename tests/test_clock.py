"""Periodic deadlines (gcs.clock.next_deadline): a loop that fell behind skips what it
missed, in phase, and never runs missed ticks back to back."""

from __future__ import annotations

import asyncio

import pytest

from gcs.clock import ManualClock, next_deadline


def test_on_time_the_next_deadline_is_one_period_on():
    assert next_deadline(10.0, 0.1, 10.05) == pytest.approx(10.1)


def test_less_than_a_period_late_the_schedule_is_kept():
    # the tick due at 10.1 ran at 10.13: the next is 10.2, not 10.23 (the rate holds)
    assert next_deadline(10.1, 0.1, 10.13) == pytest.approx(10.2)
    # the tick due at 10.0 ran at 10.15: 10.1 is due now, and is run (after a yield)
    assert next_deadline(10.0, 0.1, 10.15) == pytest.approx(10.1)


def test_a_period_or_more_late_the_missed_ticks_are_skipped_and_the_phase_kept():
    # the tick due at 10.0 ran at 10.37: the next is 10.4, not 10.1 (which would run
    # 10.1, 10.2, 10.3 back to back)
    assert next_deadline(10.0, 0.1, 10.37) == pytest.approx(10.4)
    assert next_deadline(10.0, 0.1, 10.25) == pytest.approx(10.3)


def test_the_deadline_is_never_a_period_behind_now():
    for now in (0.0, 0.099, 0.1, 0.55, 7.0, 123.456):
        assert next_deadline(0.0, 0.1, now) > now - 0.1


def test_a_loop_whose_clock_jumps_ticks_once_per_wait_not_once_per_missed_period():
    """Three periodic loops on one event loop; the clock jumps 1 s (ten periods) at once:
    each loop runs one tick for it, and all three get their turn before any ticks again."""
    async def main():
        clock = ManualClock(0.0)
        order: list[int] = []

        async def loop(k: int) -> None:
            next_t = clock.now()
            for _ in range(3):
                order.append(k)
                next_t = next_deadline(next_t, 0.1, clock.now())
                await clock.sleep_until(next_t)

        tasks = [asyncio.ensure_future(loop(k)) for k in range(3)]
        await asyncio.sleep(0)
        for _ in range(2):
            clock.advance(1.0)
            for _ in range(10):
                await asyncio.sleep(0)
        await asyncio.gather(*tasks)
        return order

    assert asyncio.run(main()) == [0, 1, 2] * 3
