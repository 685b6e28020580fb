import numpy as np
import pytest

from gcs.mission.generators import generate_scene
from gcs.planner.base import PlannerContext, VehicleState
from gcs.planner.baselines.maxima import (
    GlobalMaxPlanner,
    HeuristicLocalMaxPlanner,
    LocalMaxPlanner,
)
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.paper import box_mass
from gcs.planner.registry import make_planner
from gcs.planner.trajectory import max_speed_and_accel
from gcs.planner.voronoi import own_region
from gcs.sim import SimVehicle, simulate

SET = SearchSettings()


def _state(p, v=(0.0, 0.0), t=0.0, vid=1):
    return VehicleState(id=vid, t_s=t, p_xy_m=np.array(p, float), v_xy_mps=np.array(v, float),
                        a_xy_mps2=np.zeros(2))


def _ctx(grid, name, vid=1):
    prior = np.ones(grid.shape) / (grid.rows * grid.cols)
    return PlannerContext(grid=grid, settings=SearchSettings(planner=name), vehicle_id=vid,
                          prior=prior, fleet=(1, 2), starts_xy_m={1: np.zeros(2), 2: np.ones(2)})


def _far_patch_belief(grid):
    """Belief left only in one 5 x 5 patch around (80, 80); none near (10, 10)."""
    prior = np.zeros(grid.shape)
    prior[78:83, 78:83] = 1.0
    return Belief(grid, prior)


def test_global_max_goes_to_the_argmax_of_the_footprint_summed_belief():
    grid = Grid(40, 50, 1.0)
    rng = np.random.default_rng(1)
    belief = Belief(grid, rng.random(grid.shape) ** 4)
    planner = GlobalMaxPlanner(grid, SET, vehicle_id=1)
    plan = planner.step(0.0, _state((3.0, 3.0)), {}, belief)
    mass = box_mass(grid, belief.values, SET.sensor_side_m)
    i, j = np.unravel_index(np.argmax(mass), mass.shape)
    assert plan.mode == "goal"
    assert np.allclose(plan.goal_xy_m, grid.centre_of(int(i), int(j)))
    assert plan.gain == pytest.approx(float(mass.max()))
    assert np.allclose(plan.trajectory.sample(plan.trajectory.t_end_s)[0], plan.goal_xy_m)
    vmax, amax = max_speed_and_accel(plan.trajectory)
    assert vmax <= SET.vmax_mps + 1e-9 and amax <= SET.amax_mps2 + 1e-9


def test_global_max_breaks_ties_by_distance_and_holds_when_nothing_is_left():
    grid = Grid(30, 60, 1.0)
    prior = np.zeros(grid.shape)
    prior[10:15, 5:10] = 1.0
    prior[10:15, 50:55] = 1.0
    belief = Belief(grid, prior)
    planner = GlobalMaxPlanner(grid, SET, vehicle_id=1)
    assert np.allclose(planner.step(0.0, _state((45.0, 5.0)), {}, belief).goal_xy_m, [52.5, 12.5])
    assert np.allclose(planner.step(0.0, _state((15.0, 5.0)), {}, belief).goal_xy_m, [7.5, 12.5])
    belief.observe(7.5, 12.5, 5.0)
    belief.observe(52.5, 12.5, 5.0)
    assert planner.step(0.0, _state((15.0, 5.0)), {}, belief).mode == "hold"


def test_empty_boxes_are_exactly_zero():
    grid = Grid(40, 40, 1.0)
    field = np.random.default_rng(0).random(grid.shape)
    field[5:30, 5:30] = 0.0
    value = box_mass(grid, field, 5.0)
    assert (value[8:27, 8:27] == 0.0).all()
    assert np.allclose(value, box_mass(grid, field, 5.0), atol=1e-12)


def test_local_max_stalls_where_heuristic_local_max_widens_its_window():
    grid = Grid(100, 100, 1.0)
    belief = _far_patch_belief(grid)
    lm = LocalMaxPlanner(grid, SET, vehicle_id=1)
    assert lm.step(0.0, _state((10.0, 10.0)), {}, belief).mode == "hold"
    hlm = HeuristicLocalMaxPlanner(grid, SET, vehicle_id=1)
    plan = hlm.step(0.0, _state((10.0, 10.0)), {}, belief)
    assert plan.mode == "goal"
    assert np.allclose(plan.goal_xy_m, [80.5, 80.5])
    assert hlm.radius_m == 80.0  # 10 m doubled three times: the first window reaching it
    # the widened window is kept on the way, and reset once the goal is reached
    p, v, _ = plan.trajectory.sample(10.0)
    again = hlm.step(10.0, _state(p, v, 10.0), {}, belief)
    assert np.allclose(again.goal_xy_m, [80.5, 80.5]) and hlm.radius_m == 80.0
    belief.observe(80.5, 80.5, 5.0)
    assert hlm.step(60.0, _state((80.5, 80.5), t=60.0), {}, belief).mode == "hold"
    assert hlm.radius_m >= 100.0  # nothing left anywhere: it widened to the whole map


def test_local_max_picks_the_best_box_within_its_window():
    grid = Grid(100, 100, 1.0)
    prior = np.zeros(grid.shape)
    prior[78:83, 78:83] = 10.0  # far and strong: out of the window
    prior[15:18, 20:22] = 1.0  # near and weak
    belief = Belief(grid, prior)
    for cls in (LocalMaxPlanner, HeuristicLocalMaxPlanner):
        plan = cls(grid, SET, vehicle_id=1).step(0.0, _state((12.0, 12.0)), {}, belief)
        assert plan.mode == "goal"
        assert np.abs(plan.goal_xy_m - [12.0, 12.0]).max() <= 10.0
        assert plan.gain == pytest.approx(6.0 / 256.0)
    gm = GlobalMaxPlanner(grid, SET, vehicle_id=1).step(0.0, _state((12.0, 12.0)), {}, belief)
    assert np.allclose(gm.goal_xy_m, [80.5, 80.5])


@pytest.mark.parametrize("name", ["voronoi-global-max", "voronoi-hlm"])
def test_voronoi_variants_stay_in_their_region_until_it_is_exhausted(name):
    grid = Grid(60, 60, 1.0)
    prior = np.zeros(grid.shape)
    prior[50:55, 50:55] = 10.0  # strong, in the peer's region
    prior[8:13, 15:20] = 1.0  # weak, in ours
    belief = Belief(grid, prior)
    me, peer = np.array([10.0, 10.0]), {2: np.array([50.0, 50.0])}
    planner = make_planner(name, _ctx(grid, name))
    plan = planner.step(0.0, _state(me), peer, belief)
    region = own_region(grid, 1, me, peer)
    assert region[grid.cell_of(*plan.goal_xy_m)]
    assert np.allclose(plan.goal_xy_m, [17.5, 10.5])
    plain = make_planner("global-max", _ctx(grid, "global-max"))
    assert np.allclose(plain.step(0.0, _state(me), peer, belief).goal_xy_m, [52.5, 52.5])
    belief.observe(17.5, 10.5, 5.0)  # our region is now empty: use the whole map
    later = planner.step(5.0, _state((17.5, 10.5), t=5.0), peer, belief)
    assert later.mode == "goal" and not region[grid.cell_of(*later.goal_xy_m)]
    # GM: the patch's centre; HLM: the best box its widened (40 m) window reaches
    assert np.abs(later.goal_xy_m - [52.5, 52.5]).max() <= 2.0


def _small_run(name, scene, starts, budget_s=600.0):
    vehicles = [SimVehicle(id=k + 1, start_xy_m=s) for k, s in enumerate(starts)]
    return simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                    settings=SearchSettings(planner=name), vehicles=vehicles,
                    time_budget_s=budget_s).metrics


_SMALL = {"width_m": 40.0, "height_m": 30.0, "n_blobs": 2, "n_targets": 5}


@pytest.mark.parametrize("name", ["global-max", "heuristic-local-max"])
def test_hlm_and_gm_find_every_target_on_a_small_scene(name):
    m = _small_run(name, generate_scene("blobs", 3, _SMALL), [(20.0, 0.5)])
    assert m["targets_found"] == m["targets_total"] == 5


@pytest.mark.parametrize("name", ["voronoi-global-max", "voronoi-hlm"])
def test_voronoi_variants_find_every_target_with_two_vehicles(name):
    m = _small_run(name, generate_scene("blobs", 3, _SMALL), [(10.0, 0.5), (30.0, 0.5)])
    assert m["targets_found"] == m["targets_total"] == 5
    assert {f["vehicle"] for f in m["found"]} == {1, 2}


def test_local_max_keeps_moving_while_belief_is_near():
    """A compact map that LM's window always reaches: it sweeps it and finds every target."""
    scene = generate_scene("blobs", 5, {"width_m": 20.0, "height_m": 20.0, "n_blobs": 1,
                                        "n_targets": 4})
    m = _small_run("local-max", scene, [(10.0, 0.5)], budget_s=400.0)
    assert m["targets_found"] == m["targets_total"] == 4
    assert m["vehicles"][0]["path_length_m"] > 20.0


def test_in_flight_local_max_stalls_between_two_patches_and_hlm_does_not():
    """Two patches 30 m apart: LM clears the near one and is stuck; HLM reaches both."""
    grid = Grid(20, 60, 1.0)
    prior = np.zeros(grid.shape)
    prior[5:15, 5:15] = 1.0
    prior[5:15, 45:55] = 1.0
    targets = np.array([[10.2, 9.7], [50.3, 10.4]])
    runs = {}
    for name in ("local-max", "heuristic-local-max"):
        runs[name] = simulate(grid=grid, prior=prior, targets_xy_m=targets,
                              settings=SearchSettings(planner=name),
                              vehicles=[SimVehicle(id=1, start_xy_m=(10.0, 1.0))],
                              time_budget_s=300.0).metrics
    lm, hlm = runs["local-max"], runs["heuristic-local-max"]
    assert lm["targets_found"] == 1
    assert lm["vehicles"][0]["finish_time_s"] < 300.0  # it held: nothing in its window
    assert hlm["targets_found"] == 2
