import numpy as np
import pytest

from gcs.planner.base import VehicleState
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.paper import WAIT_MAX_S, LookaheadPlanner
from gcs.planner.rays import RayCaster, RayPyramid
from gcs.planner.trajectory import max_speed_and_accel


def _state(p, v=(0.0, 0.0), t=0.0):
    return VehicleState(id=1, t_s=t, p_xy_m=np.array(p, float), v_xy_mps=np.array(v, float),
                        a_xy_mps2=np.zeros(2))


def test_incremental_pyramid_equals_a_full_rebuild():
    grid = Grid(57, 83, 1.0)
    rng = np.random.default_rng(0)
    rays = RayCaster(grid, 16)
    b = Belief(grid, rng.random(grid.shape) + 0.1)
    pyr = RayPyramid(rays, b.values)
    b.take_dirty()
    for k in range(60):
        b.observe(*(rng.random(2) * [83, 57]), 5.0)
        if k % 9 == 0:
            pyr.refresh(b.values, b.take_dirty())
    pyr.refresh(b.values, b.take_dirty())
    assert np.array_equal(pyr.flat, rays.pyramid(b.values))


def test_planner_follows_the_tree_and_respects_the_limits():
    grid = Grid(60, 60, 1.0)
    prior = np.zeros(grid.shape)
    prior[30:60, 28:33] = 1.0
    planner = LookaheadPlanner(grid, SearchSettings(), vehicle_id=1)
    plan = planner.step(0.0, _state((30.5, 25.0)), {}, Belief(grid, prior))
    assert plan.mode == "lookahead" and plan.gain > 0
    assert plan.goal_xy_m[1] > 40.0
    vmax, amax = max_speed_and_accel(plan.trajectory)
    assert vmax <= 2.0 + 1e-9 and amax <= 2.0 + 1e-9


PAPER = SearchSettings(endgame="off")  # the paper's method alone


def test_fallback_goes_to_the_far_maximum_and_keeps_it():
    """Belief far beyond the tree's reach: Algorithm 1's global-maximum fallback."""
    grid = Grid(100, 100, 1.0)
    prior = np.zeros(grid.shape)
    prior[90:95, 90:95] = 1.0
    prior[5:7, 90:92] = 0.5  # a weaker patch, also out of reach
    belief = Belief(grid, prior)
    planner = LookaheadPlanner(grid, PAPER, vehicle_id=1)
    plan = planner.step(0.0, _state((10.0, 10.0)), {}, belief)
    assert plan.mode == "fallback"
    assert np.linalg.norm(plan.goal_xy_m - [92.5, 92.5]) <= 2.0
    # the weak patch ties with nothing; the strong one stays the goal on the next step
    p, v, a = plan.trajectory.sample(2.5)
    again = planner.step(2.5, _state(p, v, 2.5), {}, belief)
    assert again.mode == "fallback"
    assert np.allclose(again.goal_xy_m, plan.goal_xy_m)


def test_fallback_stays_in_the_own_voronoi_region():
    grid = Grid(100, 100, 1.0)
    prior = np.zeros(grid.shape)
    prior[90:95, 90:95] = 1.0  # nearer to the peer
    prior[90:95, 5:10] = 0.2  # in our region
    planner = LookaheadPlanner(grid, PAPER, vehicle_id=1)
    plan = planner.step(0.0, _state((10.0, 10.0)), {2: np.array([90.0, 60.0])},
                        Belief(grid, prior))
    assert plan.mode == "fallback"
    assert plan.goal_xy_m[0] < 20.0


def test_exhausted_region_helps_elsewhere_and_empty_map_holds():
    grid = Grid(60, 60, 1.0)
    prior = np.zeros(grid.shape)
    prior[50:55, 50:55] = 1.0  # all in the peer's region
    belief = Belief(grid, prior)
    planner = LookaheadPlanner(grid, PAPER, vehicle_id=1)
    plan = planner.step(0.0, _state((5.0, 5.0)), {2: np.array([45.0, 45.0])}, belief)
    assert plan.mode in ("fallback", "lookahead") and plan.goal_xy_m[0] > 30
    belief.observe(52.5, 52.5, 5.0)
    assert belief.remaining == pytest.approx(0.0, abs=1e-12)
    assert planner.step(1.0, _state((5.0, 5.0)), {}, belief).mode == "hold"


def test_endgame_sweeps_a_far_diffuse_remnant_instead_of_jumping_to_it():
    """Far thin belief the tree cannot reach: the endgame flies its lane segment."""
    grid = Grid(100, 100, 1.0)
    prior = np.zeros(grid.shape)
    prior[60:65, 10:90] = 1.0  # one lane-wide remnant strip, 50 m away
    planner = LookaheadPlanner(grid, SearchSettings(), vehicle_id=1)
    plan = planner.step(0.0, _state((50.0, 10.0)), {}, Belief(grid, prior))
    assert plan.mode == "sweep"
    entry, exit_ = planner._route.waypoints
    assert abs(entry[1] - 62.5) < 1e-9 and abs(exit_[1] - 62.5) < 1e-9  # on the lane
    assert {round(entry[0]), round(exit_[0])} == {12, 88}  # end to end, S/2 inside


def test_endgame_off_keeps_the_paper_fallback():
    grid = Grid(100, 100, 1.0)
    prior = np.zeros(grid.shape)
    prior[60:65, 10:90] = 1.0
    planner = LookaheadPlanner(grid, PAPER, vehicle_id=1)
    assert planner.step(0.0, _state((50.0, 10.0)), {}, Belief(grid, prior)).mode == "fallback"


def test_after_the_floor_pass_the_endgame_sweeps_the_low_prior_ground_too():
    """Once every cell above the floor is swept, what belief is left (ground the prior
    rates near zero, where a target can still hide) is swept lane by lane as well,
    never handed back to the tree and its fallback."""
    grid = Grid(100, 100, 1.0)
    prior = np.full(grid.shape, 1e-6)
    prior[60:65, 10:90] = 1.0
    belief = Belief(grid, prior)
    planner = LookaheadPlanner(grid, SearchSettings(), vehicle_id=1)
    assert planner.step(0.0, _state((50.0, 10.0)), {}, belief).mode == "sweep"
    for x in np.arange(10.0, 91.0, 1.0):
        belief.observe(x, 62.5, 5.0)  # the dense lane is done
    assert belief.remaining > 0 and belief.values.max() < 0.05 / belief.values.size
    for t in (10.0, 12.5, 15.0):
        plan = planner.step(t, _state((88.0, 62.5)), {}, belief)
        assert plan.mode == "sweep"


def test_peers_split_the_endgame_into_disjoint_bands():
    """Two vehicles with the same belief sweep lanes in different halves of the map."""
    grid = Grid(60, 120, 1.0)
    prior = np.zeros(grid.shape)
    prior[40:, :] = 1.0  # beyond the tree's reach from the starts
    starts = {1: np.array([10.0, 2.5]), 2: np.array([110.0, 2.5])}
    ends = {}
    for vid, other in ((1, 2), (2, 1)):
        planner = LookaheadPlanner(grid, SearchSettings(), vehicle_id=vid, starts_xy_m=starts)
        state = VehicleState(id=vid, t_s=0.0, p_xy_m=starts[vid], v_xy_mps=np.zeros(2),
                             a_xy_mps2=np.zeros(2))
        plan = planner.step(0.0, state, {other: starts[other]}, Belief(grid, prior))
        assert plan.mode == "sweep"
        ends[vid] = planner._route.waypoints
    assert ends[1][:, 0].max() < 60.0 < ends[2][:, 0].min()


def test_a_lane_entered_is_swept_to_its_end_when_the_band_boundary_moves_past_it():
    """The bands follow the work, so a boundary between two moves as their paces differ.
    A vehicle that has not reached its segment yet drops it when the segment's end leaves
    its band (the neighbour will sweep it); one already sweeping it keeps going to the end,
    since abandoning a lane half-swept leaves a remnant to be fetched later."""
    from gcs.planner.endgame import work_slab
    from gcs.planner.route import RouteFollower

    grid = Grid(60, 120, 1.0)
    belief = Belief(grid, np.ones(grid.shape))
    starts = {1: np.array([10.0, 2.5]), 2: np.array([110.0, 2.5])}
    planner = LookaheadPlanner(grid, SearchSettings(), vehicle_id=1, starts_xy_m=starts)
    floor = 0.0
    # the lane x in [55, 60) run north, in vehicle 1's band while the work is even
    lane = np.array([[57.5, 2.5], [57.5, 57.5]])
    even = work_slab(grid, belief.values > floor, 1, starts, 5.0)
    assert even.lines[55:60].all()
    # vehicle 2 is ahead: its half holds less work left, and the boundary moves into
    # vehicle 1's half, past the lane
    belief.values[:, 70:] = 0.0
    moved = work_slab(grid, belief.values > floor, 1, starts, 5.0)
    assert not moved.lines[55:60].any()
    peers = {2: starts[2]}
    here = np.array([30.0, 2.5])
    planner._route = RouteFollower(grid, planner.settings, lane)
    planner._route_in_band = True
    assert not planner._still_mine(here, peers, belief, floor, moved)  # not reached: dropped
    planner._route.index = 1  # the entry reached: sweeping it
    assert planner._still_mine(here, peers, belief, floor, moved)
    planner._route_in_band = False  # laid over the whole map: it may cross every band
    assert not planner._still_mine(here, peers, belief, floor, moved)
    planner._route_in_band = True
    belief.values[55:60, 55:60] = 0.0  # its end swept (by anyone): done with it
    assert not planner._still_mine(here, peers, belief, floor, moved)


def test_a_vehicle_waits_rather_than_join_a_peer_on_the_only_lane_left():
    """Sent to the point a peer is on, two vehicles hold each other off for ever under
    the separation rule (three were seen circling one lane's entry for 5800 s). A
    vehicle that a peer has got nearer to every entry than waits, braking, as "wait",
    not "hold" (there is work left, and an idle vehicle ends its search); the peer
    takes the lane, and the vehicle goes on once the peer has moved off."""
    grid = Grid(40, 120, 1.0)
    prior = np.zeros(grid.shape)
    prior[35:40, 100:103] = 1.0  # one short remnant, far beyond the tree's reach
    belief = Belief(grid, prior)
    starts = {1: np.array([30.0, 2.5]), 2: np.array([31.0, 2.5])}
    s1 = LookaheadPlanner(grid, SearchSettings(), vehicle_id=1, starts_xy_m=starts)
    here = (30.0, 30.0)
    plan = s1.step(0.0, _state(here), {}, belief)  # not heard vehicle 2 yet
    assert plan.mode == "sweep"
    entry = s1._route.waypoints[0]
    on_it = entry + [1.0, -1.0]  # vehicle 2, now heard, over that entry
    plan = s1.step(2.5, _state(here, t=2.5), {2: on_it}, belief)
    assert plan.mode == "wait"
    assert np.linalg.norm(plan.goal_xy_m - here) < 1e-9  # braking where it is
    # close to the peer it waits for, it makes way: backs off to two footprint sides,
    # since waiting there held the peer off the entry (the separation rule)
    close = on_it + [0.0, -3.0]
    plan = s1.step(2.5, _state(close, t=2.5), {2: on_it}, belief)
    assert plan.mode == "wait"
    assert np.allclose(plan.goal_xy_m, on_it + [0.0, -10.0])
    s2 = LookaheadPlanner(grid, SearchSettings(), vehicle_id=2, starts_xy_m=starts)
    state2 = VehicleState(id=2, t_s=2.5, p_xy_m=on_it, v_xy_mps=np.zeros(2),
                          a_xy_mps2=np.zeros(2))
    assert s2.step(2.5, state2, {1: np.array(here)}, belief).mode != "wait"
    away = np.array([60.0, 5.0])  # vehicle 2 moved off: vehicle 1 takes the remnant
    assert s1.step(5.0, _state(here, t=5.0), {2: away}, belief).mode == "sweep"
    # a peer that stays on it (one that holds, its belief saying all is searched when
    # this vehicle's does not) is waited for WAIT_MAX_S, and then not any more
    assert s1.step(10.0, _state(here, t=10.0), {2: on_it}, belief).mode == "wait"
    late = 10.0 + WAIT_MAX_S
    assert s1.step(late - 0.5, _state(here, t=late - 0.5), {2: on_it}, belief).mode == "wait"
    assert s1.step(late, _state(here, t=late), {2: on_it}, belief).mode == "sweep"
