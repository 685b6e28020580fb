import numpy as np
import pytest

from gcs.mission.generators import generate_scene
from gcs.planner.base import PlannerContext, VehicleState
from gcs.planner.baselines.coverage import (
    spiral_region,
    spiral_route,
    zigzag_route,
    zigzag_strips,
)
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.registry import make_planner
from gcs.planner.route import compress
from gcs.sim import SimVehicle, simulate

S = 5.0


def _sweep(grid: Grid, points: np.ndarray, spacing_m: float = 0.2) -> np.ndarray:
    """Cells seen by the footprint swept along a polyline, sampled every ``spacing_m``."""
    belief = Belief(grid, np.ones(grid.shape))
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    belief.observe(*pts[0], S)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing_m)))
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            belief.observe(*(a + s * (b - a)), S)
    return belief.observed


def _lanes(route: np.ndarray, along_x: bool) -> list[np.ndarray]:
    """The route's legs that run along the lanes (transitions between lanes left out)."""
    axis = 0 if along_x else 1
    legs = [route[k:k + 2] for k in range(len(route) - 1)]
    return [leg for leg in legs if abs(leg[1, axis] - leg[0, axis]) > 0]


def _overlap(grid: Grid, legs: list[np.ndarray]) -> np.ndarray:
    """Cells seen by two or more different legs."""
    count = sum(_sweep(grid, leg).astype(int) for leg in legs)
    return count >= 2


@pytest.mark.parametrize("start", [(10.0, 2.0), (58.0, 44.0), (30.0, 20.0), (0.0, 40.0)])
def test_zigzag_covers_every_cell_once_on_a_map_a_multiple_of_s(start):
    grid = Grid(45, 60, 1.0)
    route = zigzag_route(grid, S, (1,), {1: np.array(start)}, 1)
    assert _sweep(grid, route).all()
    lanes = _lanes(route, along_x=True)
    assert len(lanes) == 9  # along the long side (x): 45 / 5 lanes
    assert not _overlap(grid, lanes).any()
    # it starts at the lane end nearest the start
    corners = np.array([[2.5, 2.5], [57.5, 2.5], [2.5, 42.5], [57.5, 42.5]])
    nearest = corners[np.argmin(np.linalg.norm(corners - start, axis=1))]
    assert np.allclose(route[0], nearest)


def test_zigzag_on_a_tall_ragged_map_clamps_only_the_last_lane():
    """43 m wide: 9 lanes, the last clamped to 40.5 m, overlapping lane 8 by 2 m."""
    grid = Grid(62, 43, 1.0)  # 43 m wide (x), 62 m tall (y)
    route = zigzag_route(grid, S, (1,), {1: np.array([1.0, 1.0])}, 1)
    assert _sweep(grid, route).all()
    lanes = _lanes(route, along_x=False)  # the long side is y
    assert len(lanes) == 9
    over = _overlap(grid, lanes)
    # the overlap is the two columns x in [38, 40] (centres 38.5, 39.5), nothing else
    assert over.sum() <= (9 * S - 43.0) * 62
    assert set(np.nonzero(over.any(axis=0))[0]) == {38, 39}


@pytest.mark.parametrize(
    ("rows", "cols", "starts"),
    [
        (45, 60, {1: (10.0, 0.5), 2: (30.0, 0.5), 3: (50.0, 0.5)}),
        (45, 120, {4: (100.0, 40.0), 7: (5.0, 2.0)}),
        (90, 40, {1: (20.0, 0.5), 2: (20.0, 89.0), 3: (0.5, 45.0)}),
    ],
)
def test_zigzag_strips_are_disjoint_and_cover_the_map(rows, cols, starts):
    grid = Grid(rows, cols, 1.0)
    fleet = tuple(sorted(starts))
    starts = {k: np.array(v) for k, v in starts.items()}
    seen = {}
    for vid in fleet:
        route = zigzag_route(grid, S, fleet, starts, vid)
        seen[vid] = _sweep(grid, route)  # lanes and turns, not the flight from the start
    total = sum(s.astype(int) for s in seen.values())
    assert (total >= 1).all()
    assert (total == 1).all()  # every cut is on a multiple of S: no cell swept twice
    strips = zigzag_strips(grid, S, len(fleet))
    areas = [(r.x1_m - r.x0_m) * (r.y1_m - r.y0_m) for r in strips]
    assert max(areas) - min(areas) <= S * min(rows, cols)  # one S-wide unit at most


def test_a_vehicle_without_a_strip_holds():
    grid = Grid(10, 8, 1.0)  # 10 m long: two S-wide units for three vehicles
    starts = {1: np.array([1.0, 1.0]), 2: np.array([7.0, 9.0]), 3: np.array([4.0, 5.0])}
    routes = {vid: zigzag_route(grid, S, (1, 2, 3), starts, vid) for vid in starts}
    assert sorted(len(r) for r in routes.values()) == [0, 2, 2]  # one 8 m lane per strip
    idle = next(vid for vid, r in routes.items() if len(r) == 0)
    ctx = PlannerContext(grid=grid, settings=SearchSettings(planner="zigzag"), vehicle_id=idle,
                         prior=np.ones(grid.shape) / 80.0, fleet=(1, 2, 3), starts_xy_m=starts)
    plan = make_planner("zigzag", ctx).step(0.0, VehicleState(
        id=idle, t_s=0.0, p_xy_m=starts[idle], v_xy_mps=np.zeros(2), a_xy_mps2=np.zeros(2)),
        {}, Belief(grid, np.ones(grid.shape)))
    assert plan.mode == "hold"


def test_zigzag_strips_go_to_the_nearest_vehicles():
    """Starts along the bottom edge: each vehicle sweeps the strip above it."""
    grid = Grid(45, 60, 1.0)
    starts = {1: np.array([50.0, 0.5]), 2: np.array([10.0, 0.5]), 3: np.array([30.0, 0.5])}
    for vid, x in ((1, 50.0), (2, 10.0), (3, 30.0)):
        route = zigzag_route(grid, S, (1, 2, 3), starts, vid)
        assert abs(route[:, 0].mean() - x) < 5.0
        assert np.linalg.norm(route[0] - starts[vid]) <= 10.0
        assert (route[:, 1] > 40).any()  # lanes run the 45 m way, the strip's long side


@pytest.mark.parametrize("start", [(30.0, 22.0), (10.0, 2.0), (0.0, 0.0), (59.0, 10.0)])
def test_spiral_covers_the_map(start):
    grid = Grid(45, 60, 1.0)
    route = spiral_route(grid, S, np.array(start))
    assert _sweep(grid, route).all()
    lo, hi = np.array([2.5, 2.5]), np.array([57.5, 42.5])
    assert ((route >= lo - 1e-9) & (route <= hi + 1e-9)).all()  # clipped to the map
    assert np.linalg.norm(route[0] - np.clip(start, lo, hi)) < 1e-9


def test_spiral_starts_as_a_square_spiral_with_spacing_s():
    grid = Grid(100, 100, 1.0)
    route = compress(spiral_route(grid, S, np.array([50.0, 50.0])))
    expected = [[50, 50], [55, 50], [55, 55], [45, 55], [45, 45], [60, 45], [60, 60]]
    assert np.allclose(route[:7], expected, atol=1e-5)


def test_multi_vehicle_spirals_cover_their_voronoi_cells_and_the_map():
    grid = Grid(45, 60, 1.0)
    starts = {1: np.array([10.0, 0.5]), 2: np.array([30.0, 0.5]), 3: np.array([50.0, 40.0])}
    union = np.zeros(grid.shape, dtype=bool)
    for vid in starts:
        ctx = PlannerContext(grid=grid, settings=SearchSettings(planner="spiral"),
                             vehicle_id=vid, prior=np.ones(grid.shape) / grid.rows / grid.cols,
                             fleet=(1, 2, 3), starts_xy_m=starts)
        region = spiral_region(ctx, starts[vid])
        seen = _sweep(grid, spiral_route(grid, S, starts[vid], region))
        assert seen[region].all()
        union |= seen
    assert union.all()


def test_coverage_planners_sweep_then_hold():
    grid = Grid(10, 10, 1.0)
    prior = np.ones(grid.shape)
    ctx = PlannerContext(grid=grid, settings=SearchSettings(planner="zigzag"), vehicle_id=1,
                         prior=prior / prior.sum(), fleet=(1,),
                         starts_xy_m={1: np.array([2.5, 2.5])})
    planner = make_planner("zigzag", ctx)
    belief = Belief(grid, prior)
    t, p, v, a = 0.0, np.array([2.5, 2.5]), np.zeros(2), np.zeros(2)
    modes = []
    for _ in range(40):
        plan = planner.step(t, VehicleState(id=1, t_s=t, p_xy_m=p, v_xy_mps=v, a_xy_mps2=a),
                            {}, belief)
        modes.append(plan.mode)
        if plan.mode == "hold":
            break
        t = plan.trajectory.t_end_s
        p, v, a = plan.trajectory.sample(t)
    assert modes[0] == "sweep" and modes[-1] == "hold"
    assert np.allclose(p, [2.5, 7.5], atol=0.3)  # the end of the second (last) lane


@pytest.mark.parametrize("n", [1, 2])
def test_zigzag_finds_every_target_in_a_short_run(n):
    scene = generate_scene(
        "blobs", 4, {"width_m": 40.0, "height_m": 30.0, "n_blobs": 2, "n_targets": 5}
    )
    vehicles = [SimVehicle(id=k + 1, start_xy_m=((k + 0.5) * 40.0 / n, 0.5)) for k in range(n)]
    res = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                   settings=SearchSettings(planner="zigzag"), vehicles=vehicles,
                   time_budget_s=400.0)
    m = res.metrics
    assert m["targets_found"] == m["targets_total"] == 5
    # the sweep takes at most about one pass of the map: 30/5 lanes of 35 m, turns, stops
    assert m["total_path_length_m"] <= 6 * 35 + 5 * 5 + 20 * n + 1
