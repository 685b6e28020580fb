import asyncio

import pytest

from vehicle_sim.clock import ManualClock, ScaledClock, wall_seconds


def test_manual_clock_wakes_sleepers_in_order():
    async def main():
        clock = ManualClock()
        woke = []

        async def sleeper(t):
            await clock.sleep_until(t)
            woke.append((t, clock.now()))

        tasks = [asyncio.create_task(sleeper(t)) for t in (2.0, 1.0, 3.0)]
        await clock.run_to(2.5, 0.5)
        assert sorted(t for t, _ in woke) == [1.0, 2.0]
        await clock.run_to(3.0, 0.5)
        await asyncio.gather(*tasks)
        assert all(now >= t for t, now in woke)

    asyncio.run(main())


def test_manual_clock_never_runs_backwards():
    c = ManualClock(5.0)
    with pytest.raises(ValueError):
        c.set(4.0)


def test_scaled_clock_runs_k_times_faster():
    async def main():
        clock = ScaledClock(20.0)
        w0 = wall_seconds()
        await clock.sleep_until(2.0)  # 2 s simulated = 0.1 s of wall time
        return wall_seconds() - w0, clock.now()

    wall, sim = asyncio.run(main())
    assert sim >= 2.0
    assert 0.09 <= wall < 0.5


def test_scaled_clock_rejects_non_positive_speedup():
    with pytest.raises(ValueError):
        ScaledClock(0.0)
