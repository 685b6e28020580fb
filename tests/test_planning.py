"""gcs.planning: plans made in pool worker processes are the plans a thread would make,
from a belief replica kept exact by patches; gcs.deadlines: the stream's accounting."""

from __future__ import annotations

import asyncio
import os
import signal

import numpy as np
import pytest

from gcs.deadlines import StreamStats, verdict
from gcs.mission import load_mission, load_mission_scene
from gcs.planner.base import VehicleState
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid
from gcs.planning import PlannerPool, PlannerWorkerDied, ThreadPlanning
from gcs.run import make_searcher
from gcs.searcher import PeerState

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_patched_replica_equals_the_belief_after_looks_lowers_and_restores():
    rng = np.random.default_rng(5)
    grid = Grid(rows=30, cols=40, cell_m=1.0)
    prior = rng.random(grid.shape)
    main = Belief(grid, prior, detection_probability=0.8)
    replica = Belief(grid, prior, detection_probability=0.8)
    main.take_dirty()
    for step in range(60):
        for _ in range(rng.integers(0, 6)):
            main.observe(*rng.uniform(0, 40, 2), 5.0)
        if step % 7 == 3:
            cells = rng.choice(grid.shape[0] * grid.shape[1], 30, replace=False)
            main.lower(cells, rng.random(30) * 1e-4)
        if step == 40:
            main.restore(rng.random(grid.shape) * 1e-3, rng.random(grid.shape) > 0.5)
        replica.apply_patch(main.take_patch())
        assert np.array_equal(replica.values, main.values)
        assert np.array_equal(replica.observed, main.observed)
        assert replica.remaining == main.remaining
    assert replica.take_dirty()  # the replica's own caches see what changed


def _fly(planning, n_plans: int = 6) -> list[np.ndarray]:
    """A vehicle of the demo flying its plans (looks along them, a peer heard), planned
    through ``planning``; every plan's trajectory coefficients."""
    m = load_mission(os.path.join(ROOT, "missions", "demo.toml"))
    scene = load_mission_scene(m)
    sr = make_searcher(m, scene, 1)
    out = []

    async def run() -> None:
        p, v = np.array([20.0, 2.5]), np.zeros(2)
        for k in range(n_plans):
            t = 2.5 * k
            sr.hear(PeerState(id=2, t_s=t, seq=k + 1, p_xy_m=np.array([60.0, 2.5 + t]),
                              v_xy_mps=np.array([0.0, 1.0])), t)
            state = VehicleState(id=1, t_s=t, p_xy_m=p, v_xy_mps=v, a_xy_mps2=np.zeros(2))
            plan = sr.take_plan(t, *await planning.plan(sr, t, state))
            out.append(plan.trajectory.coeffs.copy())
            for tau in np.arange(t, t + 2.5, 0.5):  # fly one step, looking as it goes
                p, v, _ = plan.trajectory.sample(tau)
                sr.observe(p)

    asyncio.run(run())
    return out


def test_plans_from_a_pool_worker_are_the_plans_of_a_thread_bit_for_bit():
    pool = PlannerPool(1)
    try:
        remote = _fly(pool.planning_for(1))
    finally:
        pool.close()
    local = _fly(ThreadPlanning())
    assert len(remote) == len(local) == 6
    for a, b in zip(remote, local, strict=True):
        assert np.array_equal(a, b)


def test_a_worker_that_dies_is_reported_by_name_not_waited_for():
    m = load_mission(os.path.join(ROOT, "missions", "demo.toml"))
    sr = make_searcher(m, load_mission_scene(m), 1)
    pool = PlannerPool(1)

    async def run() -> None:
        pid = (await pool.started())[0]
        os.kill(pid, signal.SIGKILL)
        state = VehicleState(id=1, t_s=0.0, p_xy_m=np.array([20.0, 2.5]),
                             v_xy_mps=np.zeros(2), a_xy_mps2=np.zeros(2))
        with pytest.raises(PlannerWorkerDied, match=f"planner worker \\(pid {pid}\\) ended"):
            await pool.planning_for(1).plan(sr, 0.0, state)

    try:
        asyncio.run(run())
    finally:
        pool.close()


def test_stream_stats_count_gaps_and_a_pause_closes_an_overdue_one():
    s = StreamStats(0.1)
    for t in [0.0, 0.1, 0.2, 0.3, 1.0, 1.1]:
        s.sent(t)
    assert s.behind_s(1.15) == pytest.approx(0.7)  # the 0.7 s gap is recent
    s.pause(1.15)  # on time: nothing added
    s.sent(5.0)  # a new run after the pause: no 3.85 s gap
    s.sent(5.1)
    s.pause(6.0)  # the stream stalled 0.9 s before it was stopped
    out = s.summary()
    assert out["n"] == 7 and out["gaps_over_0_5_s"] == 2
    assert out["max_s"] == pytest.approx(0.9)
    assert out["p50_s"] == pytest.approx(0.1)
    assert StreamStats(0.1).summary()["max_s"] is None


def test_the_verdict_names_the_worst_vehicle_and_the_speedup_that_would_have_held():
    px4 = {"tolerance_param": "COM_OF_LOSS_T", "tolerance_s": 1.0}
    ok = {"max_s": 0.4, "p99_s": 0.12, **px4}
    late = {"max_s": 2.5, "p99_s": 0.3}
    assert verdict(20, {1: ok}) is None
    line = verdict(20, {1: ok, 2: {**late, **px4},
                        3: {**late, "tolerance_param": "GUID_TIMEOUT", "tolerance_s": 3.0}})
    assert "\n" not in line
    assert "vehicle 2's gaps reached 2.50 s" in line and "p99 0.30 s" in line
    assert "COM_OF_LOSS_T" in line and "up to speed-up 8" in line  # 20 x 1.0 / 2.5
