import numpy as np
import pytest
from scipy.ndimage import label

from gcs.mission.generators import generate_scene
from gcs.planner.base import PlannerContext, VehicleState
from gcs.planner.baselines.manjanna import MacroGrid
from gcs.planner.baselines.yao import (
    BALANCE_SHARE,
    YaoPlanner,
    negotiate_partition,
    spiral_route,
)
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.registry import make_planner, planner_names
from gcs.sim import SimVehicle, simulate

SMALL = {"width_m": 60.0, "height_m": 45.0, "n_targets": 6}


def _starts(scene, n):
    w = scene.grid.width_m
    return {k + 1: np.array([(k + 0.5) * w / n, 0.5]) for k in range(n)}


def _ctx(scene, vid=1, n=3, settings=None):
    return PlannerContext(grid=scene.grid, settings=settings or SearchSettings(planner="yao"),
                          vehicle_id=vid, prior=scene.prior / scene.prior.sum(),
                          fleet=tuple(range(1, n + 1)), starts_xy_m=_starts(scene, n))


def _state(p, v=(0.0, 0.0)):
    return VehicleState(id=1, t_s=0.0, p_xy_m=np.array(p, float), v_xy_mps=np.array(v, float),
                        a_xy_mps2=np.zeros(2))


def test_registered():
    assert "yao" in planner_names()
    scene = generate_scene("blobs", 0, SMALL)
    assert isinstance(make_planner("yao", _ctx(scene)), YaoPlanner)


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("seed", [0, 1, 4])
@pytest.mark.parametrize("params", [SMALL, {}], ids=["60x45", "120x90"])
def test_subregions_are_exact_connected_and_balanced(seed, n, params):
    scene = generate_scene("blobs", seed, params)
    fleet = tuple(range(1, n + 1))
    part = negotiate_partition(scene.grid, scene.prior, fleet, _starts(scene, n), 5.0)
    labels = part.labels
    # one owner per cell (a single label array), every cell owned, only fleet ids
    assert labels.shape == scene.grid.shape
    assert set(np.unique(labels).tolist()) == set(fleet)
    assert sum(int((labels == v).sum()) for v in fleet) == labels.size
    for v in fleet:
        assert label(labels == v)[1] == 1, f"region {v} is not 4-connected"
    masses = np.array([part.masses[v] for v in fleet])
    prior = scene.prior / scene.prior.sum()
    assert masses == pytest.approx([prior[labels == v].sum() for v in fleet])
    assert masses.sum() == pytest.approx(1.0)
    # The negotiation stops a pair once its gap is within BALANCE_SHARE of a fair
    # share (1/n); across the fleet that is at most n - 1 pair gaps. Footprint-sized
    # blocks of these priors are lighter than that, so granularity never binds here.
    tol = BALANCE_SHARE / n
    assert masses.max() - masses.min() <= (n - 1) * tol + 1e-12
    assert np.abs(masses - 1.0 / n).max() <= (n - 1) * tol + 1e-12


def test_negotiation_balances_what_region_growing_alone_does_not():
    """A heavy corner: nearest-start regions would be far apart in mass."""
    grid = Grid(40, 60, 1.0)
    prior = np.full(grid.shape, 0.01)
    prior[25:40, 0:20] = 1.0
    starts = {1: np.array([5.0, 35.0]), 2: np.array([55.0, 5.0])}
    part = negotiate_partition(grid, prior, (1, 2), starts, 5.0)
    assert abs(part.masses[1] - part.masses[2]) <= BALANCE_SHARE / 2 + 1e-12
    assert (part.labels == 2).sum() > 1.5 * (part.labels == 1).sum()  # area is not balanced
    for v in (1, 2):
        assert label(part.labels == v)[1] == 1


def test_single_agent_gets_the_whole_map():
    scene = generate_scene("blobs", 2, SMALL)
    part = negotiate_partition(scene.grid, scene.prior, (7,), {7: np.array([3.0, 3.0])}, 5.0)
    assert (part.labels == 7).all()
    assert part.masses[7] == pytest.approx(1.0)


def test_every_vehicle_computes_the_same_partition():
    scene = generate_scene("blobs", 3, SMALL)
    parts = [YaoPlanner(_ctx(scene, vid)).partition for vid in (1, 2, 3)]
    for p in parts[1:]:
        assert np.array_equal(p.labels, parts[0].labels)
    assert YaoPlanner(_ctx(scene, 2)).region.sum() == (parts[0].block_labels == 2).sum()


def test_shared_start_blocks_get_distinct_seeds():
    grid = Grid(30, 30, 1.0)
    starts = {1: np.array([2.0, 2.0]), 2: np.array([2.0, 2.0])}
    part = negotiate_partition(grid, np.ones(grid.shape), (1, 2), starts, 5.0)
    assert set(np.unique(part.labels).tolist()) == {1, 2}
    assert part.masses[1] == pytest.approx(0.5, abs=BALANCE_SHARE / 2)


def _chebyshev(a, b):
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def test_spiral_grows_ring_by_ring_from_the_richest_area():
    remaining = np.ones((9, 9))
    remaining[4, 4] = 3.0
    route = spiral_route(np.ones((9, 9), bool), remaining, (0, 0))
    assert route[0] == (4, 4)
    assert len(route) == len(set(route)) == 81
    rings = [_chebyshev(c, (4, 4)) for c in route]
    assert rings == sorted(rings)  # rings one block (= S) apart, inside out
    assert all(_chebyshev(a, b) == 1 for a, b in zip(route, route[1:], strict=False))


@pytest.mark.parametrize("cut", [3, 5])
@pytest.mark.parametrize("peak", [(1, 4), (3, 6)])
def test_spiral_clipped_by_its_region_flies_arcs_and_skips_covered_blocks(cut, peak):
    eligible = np.ones((7, 9), bool)
    eligible[:, :cut] = False  # another agent's region
    eligible[5, 6] = False  # already covered
    remaining = np.ones((7, 9))
    remaining[peak] = 2.0
    route = spiral_route(eligible, remaining, (0, 3))
    assert route[0] == peak or not eligible[peak]
    assert set(route) == {tuple(c) for c in np.argwhere(eligible)}
    assert len(route) == len(set(route))
    # clipped rings are flown as arcs, back and forth: hardly any flight is wasted
    steps = [np.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(route, route[1:], strict=False)]
    assert sum(steps) <= 1.25 * len(steps)


def test_spiral_stops_before_poor_ground_while_a_richer_area_is_left():
    remaining = np.ones((12, 12))
    remaining[1:4, 1:4] = 50.0  # area A
    remaining[8:11, 8:11] = 40.0  # area B
    eligible = np.ones((12, 12), bool)
    first = spiral_route(eligible, remaining, (0, 0))
    assert set(first) == {(i, j) for i in range(1, 4) for j in range(1, 4)}
    eligible[1:4, 1:4] = False
    second = spiral_route(eligible, remaining, first[-1])
    assert second[0] == (9, 9) and set(second[:9]) == {
        (i, j) for i in range(8, 11) for j in range(8, 11)
    }
    eligible[8:11, 8:11] = False
    third = spiral_route(eligible, remaining, second[-1])  # flat floor: one spiral covers it
    assert set(third) == {tuple(c) for c in np.argwhere(eligible)}


def test_planner_starts_at_its_region_peak_and_holds_once_its_region_is_covered():
    scene = generate_scene("blobs", 1, SMALL)
    planner = YaoPlanner(_ctx(scene, vid=2))
    belief = Belief(scene.grid, scene.prior)
    plan = planner.step(0.0, _state((30.0, 0.5)), {}, belief)
    assert plan.mode == "sweep"
    macro = MacroGrid.of(scene.grid, 5.0)
    first = tuple(int(k) for k in planner.route[0])
    assert planner.region[first]
    assert np.allclose(planner.follower.waypoints[0], macro.centre(first))
    for i, j in np.argwhere(planner.region):
        x, y = macro.centre((int(i), int(j)))
        belief.observe(x, y, 5.0)
    assert planner.step(2.5, _state((30.0, 0.5)), {}, belief).mode == "hold"


def _flown(planner_name, seed, **kw):
    scene = generate_scene("blobs", seed, SMALL)
    vehicles = [SimVehicle(id=k + 1, start_xy_m=tuple(scene.starts_xy_m[k])) for k in range(3)]
    return simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                    settings=SearchSettings(planner=planner_name), vehicles=vehicles,
                    time_budget_s=1500.0, **kw)


@pytest.mark.parametrize("seed", [0, 3])
def test_three_vehicles_find_every_target_within_the_limits(seed):
    # the planner's own kinematics: without the safety envelope, whose separation turns
    # are instant (gcs.safety.separation; on seed 0 two vehicles pass 2.6 m apart here)
    res = _flown("yao", seed, safety=None)
    m = res.metrics
    assert m["targets_found"] == m["targets_total"] == 6
    for tr in res.tracks.values():
        t, xy = tr[:, 0], tr[:, 1:]
        dt = np.diff(t)
        v = np.diff(xy, axis=0) / dt[:, None]
        assert np.linalg.norm(v, axis=1).max() <= 2.0 + 1e-6
        a = np.linalg.norm(np.diff(v, axis=0), axis=1) / dt[1:]
        assert a.max() <= 2.0 + 1e-6  # no instant stops
