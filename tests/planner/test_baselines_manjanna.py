import math

import numpy as np
import pytest

from gcs.mission.generators import generate_scene
from gcs.planner.base import PlannerContext, VehicleState
from gcs.planner.baselines.manjanna import (
    MAX_SWEEPS,
    MOVES,
    VI_TOL,
    MacroGrid,
    ManjannaPlanner,
    greedy_move,
    move_discounts,
    pursuit_point,
    value_iteration,
)
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.registry import make_planner, planner_names
from gcs.planner.trajectory import max_speed_and_accel
from gcs.sim import SimVehicle, simulate

SMALL = {"width_m": 60.0, "height_m": 45.0, "n_targets": 6}


def _ctx(grid, prior, vid=1, fleet=(1, 2)):
    starts = {k: np.array([0.5, 0.5]) for k in fleet}
    return PlannerContext(grid=grid, settings=SearchSettings(planner="manjanna"),
                          vehicle_id=vid, prior=prior / prior.sum(), fleet=fleet,
                          starts_xy_m=starts)


def _state(p, vid=1):
    return VehicleState(id=vid, t_s=0.0, p_xy_m=np.array(p, float), v_xy_mps=np.zeros(2),
                        a_xy_mps2=np.zeros(2))


def _bellman(reward, values, discount):
    """One backup with -inf off the map (an independent implementation)."""
    h, w = reward.shape
    pad = np.full((h + 2, w + 2), -np.inf)
    pad[1:-1, 1:-1] = values
    shifted = [g * pad[1 + di : 1 + di + h, 1 + dj : 1 + dj + w]
               for g, (di, dj) in zip(move_discounts(discount), MOVES, strict=True)]
    return reward + np.max(shifted, axis=0)


def test_registered():
    assert "manjanna" in planner_names()
    grid = Grid(20, 20, 1.0)
    assert isinstance(make_planner("manjanna", _ctx(grid, np.ones(grid.shape))), ManjannaPlanner)


@pytest.mark.parametrize("shape", [(9, 12), (40, 40), (1, 4)])
def test_value_iteration_converges_to_the_bellman_fixed_point(shape):
    reward = np.random.default_rng(1).random(shape)
    res = value_iteration(reward, 0.9)
    assert res.residual <= VI_TOL * reward.max()
    assert res.sweeps < MAX_SWEEPS
    # |T V - V| <= gamma * residual after a contraction step
    assert np.abs(_bellman(reward, res.values, 0.9) - res.values).max() <= VI_TOL * reward.max()
    assert (res.values >= reward).all()


def test_value_of_a_lone_reward_is_a_discounted_loop():
    """One rewarding block on a line: V = r / (1 - gamma^2) there, gamma^k of it k away."""
    reward = np.zeros((1, 6))
    reward[0, 0] = 1.0
    v = value_iteration(reward, 0.9, tol=1e-12, max_sweeps=2000).values[0]
    assert v[0] == pytest.approx(1.0 / (1.0 - 0.81))
    assert v[3] == pytest.approx(0.9**3 * v[0])


def test_diagonal_moves_cost_their_length():
    assert move_discounts(0.9)[1] == pytest.approx(0.9 ** math.sqrt(2.0))
    values = np.zeros((3, 3))
    values[2, 2] = 1.0  # NE diagonal
    values[1, 2] = 0.98  # E: 0.9 * 0.98 = 0.882 > NE: 0.9 ** 1.414 * 1.0 = 0.862
    assert greedy_move((1, 1), values, move_discounts(0.9)) == (1, 2)


def _two_areas(near_mass, far_mass):
    """A 100 m x 20 m strip: an area 15 m west and one 35 m east of x = 40 m."""
    grid = Grid(20, 100, 1.0)
    prior = np.full(grid.shape, 1e-6)
    prior[5:15, 20:30] = near_mass / 100.0
    prior[5:15, 70:80] = far_mass / 100.0
    return grid, prior


@pytest.mark.parametrize(("far_mass", "goes_east"), [(1.2, False), (3.0, True)])
def test_distance_matters_near_area_wins_over_a_slightly_larger_far_one(far_mass, goes_east):
    grid, prior = _two_areas(1.0, far_mass)
    planner = ManjannaPlanner(_ctx(grid, prior, fleet=(1,)))
    plan = planner.step(0.0, _state((40.0, 10.0)), {}, Belief(grid, prior))
    assert plan.mode == "sweep"
    assert (plan.goal_xy_m[0] > 40.0) == goes_east
    vmax, amax = max_speed_and_accel(plan.trajectory)
    assert vmax <= 2.0 + 1e-9 and amax <= 2.0 + 1e-9
    assert planner.last_solve is not None and planner.last_solve.residual <= VI_TOL


def test_same_start_different_peers_go_to_different_areas():
    """Decoupling: the area nearer a peer is that peer's share, so each robot takes the other."""
    grid, prior = _two_areas(1.0, 1.0)
    start = (47.0, 10.0)  # the west area is nearer: 4 block moves against 5
    goals = {}
    for vid, peer in ((1, (28.0, 10.0)), (2, (72.0, 10.0)), (3, None)):
        planner = ManjannaPlanner(_ctx(grid, prior, vid=vid, fleet=(1, 2, 3)))
        peers = {} if peer is None else {9: np.array(peer)}
        goals[vid] = planner.step(0.0, _state(start, vid), peers, Belief(grid, prior)).goal_xy_m
    assert goals[1][0] > 47.0  # peer in the west area: robot 1 heads east
    assert goals[2][0] < 47.0  # peer in the east area: robot 2 heads west
    assert goals[3][0] < 47.0  # alone: the nearer area


def test_commits_to_a_block_until_reached():
    grid, prior = _two_areas(1.0, 1.2)
    planner = ManjannaPlanner(_ctx(grid, prior, fleet=(1,)))
    belief = Belief(grid, prior)
    first = planner.step(0.0, _state((40.0, 10.0)), {}, belief)
    target = planner.target
    p, v, a = first.trajectory.sample(1.0)
    state = VehicleState(id=1, t_s=1.0, p_xy_m=p, v_xy_mps=v, a_xy_mps2=a)
    planner.step(1.0, state, {}, belief)
    assert planner.target == target
    assert np.linalg.norm(MacroGrid.of(grid, 5.0).centre(target) - [40.0, 10.0]) <= 7.5


def test_pursuit_point_walks_the_polyline():
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 10.0]])
    goal, stop = pursuit_point(path, 6.0)
    assert np.allclose(goal, [3.0, 3.0]) and not stop
    goal, stop = pursuit_point(path, 20.0)
    assert np.allclose(goal, [3.0, 10.0]) and stop


def test_holds_when_the_belief_is_exhausted():
    grid = Grid(20, 30, 1.0)
    prior = np.ones(grid.shape)
    belief = Belief(grid, prior)
    for x in np.arange(2.5, 30.0, 5.0):
        for y in np.arange(2.5, 20.0, 5.0):
            belief.observe(x, y, 5.0)
    planner = ManjannaPlanner(_ctx(grid, prior, fleet=(1,)))
    assert planner.step(0.0, _state((10.0, 10.0)), {}, belief).mode == "hold"


@pytest.mark.parametrize("seed", [0, 3])
def test_three_vehicles_find_every_target_within_the_limits(seed):
    scene = generate_scene("blobs", seed, SMALL)
    vehicles = [SimVehicle(id=k + 1, start_xy_m=tuple(scene.starts_xy_m[k])) for k in range(3)]
    res = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                   settings=SearchSettings(planner="manjanna"), vehicles=vehicles,
                   time_budget_s=1500.0)
    m = res.metrics
    assert m["targets_found"] == m["targets_total"] == 6
    for tr in res.tracks.values():
        t, xy = tr[:, 0], tr[:, 1:]
        dt = np.diff(t)
        v = np.diff(xy, axis=0) / dt[:, None]
        assert np.linalg.norm(v, axis=1).max() <= 2.0 + 1e-6
        a = np.linalg.norm(np.diff(v, axis=0), axis=1) / dt[1:]
        assert a.max() <= 2.0 + 1e-6  # no trajectory ends at speed between replans
