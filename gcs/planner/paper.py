"""The paper's planner: ray gain + lookahead tree + global-max fallback (Algorithm 1).

Per call of :meth:`LookaheadPlanner.step`:

1. The vehicle's Voronoi region comes from its own position and the peer
   positions it holds (nothing else).
2. The lookahead tree runs over the belief masked to that region.
3. If the best branch gains more than ``min_gain_fraction`` of the belief left
   in the region, its end point is the goal P_L. Otherwise the goal is the
   region's global maximum P_G (Algorithm 1, lines 8-11).
4. A minimum-energy quintic trajectory to the goal (OSQP) is returned.

The fallback, taken literally, sends a vehicle to the single highest cell of
its region every time the tree sees nothing; when the belief is flat and
fragmented that target jumps across the map from one replan to the next (the
back-and-forth the paper criticises). Two rules prevent it here:

* the "maximum" is taken over the belief summed over a footprint-sized box,
  so a lone noisy cell does not win over a patch, and among the boxes within
  ``FALLBACK_NEAR_SHARE`` of the best one the nearest is chosen;
* the fallback goal is kept (committed to) until the vehicle gets there, or
  the belief around it drops below ``FALLBACK_KEEP_SHARE`` of what it was when
  chosen, or it leaves the vehicle's region; the tree takes over again as soon
  as it sees gain.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from scipy.ndimage import maximum_filter, uniform_filter

from gcs.planner.base import Plan, VehicleState, other_peers
from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.endgame import (
    ActiveCells,
    Slab,
    barred_entries,
    best_segment,
    lane_segments,
    peer_nearer,
    rollout_segment,
    work_slab,
)
from gcs.planner.grid import Grid
from gcs.planner.lookahead import TreeParams, TreeResult, expand_tree
from gcs.planner.rays import HalfPlanes, RayCaster, RayPyramid
from gcs.planner.route import RouteFollower, hold_plan
from gcs.planner.trajectory import Limits, plan_trajectory
from gcs.planner.voronoi import own_region, region_at

FALLBACK_NEAR_SHARE = 0.5
FALLBACK_KEEP_SHARE = 0.25
#: belief left below this (of the prior's 1) is rounding error: nothing to search
REMAINING_EPS = 1e-12
#: a vehicle waiting for peers nearer every entry left (``LookaheadPlanner._wait``)
#: takes the best one anyway after this long (s): far longer than a peer takes to
#: sweep a lane's end and move off it, and the way out if the peer stays, as one that
#: holds, its belief saying all is searched when this vehicle's does not
WAIT_MAX_S = 30.0


def box_mass(grid: Grid, field: np.ndarray, side_m: float) -> np.ndarray:
    """Belief summed over a footprint-sized box around every cell; exactly 0 on boxes
    with no belief (the running filter's rounding leaves ~1e-21 there, which must not
    count as a maximum: a vehicle sent there would wait on it for ever)."""
    k = max(1, int(round(side_m / grid.cell_m)))
    mass = uniform_filter(field, size=k, mode="constant") * (k * k)
    any_belief = maximum_filter(field > 0.0, size=k, mode="constant")
    return np.where(any_belief, np.maximum(mass, 0.0), 0.0)


def fallback_goal(
    grid: Grid, field: np.ndarray, p_xy_m: np.ndarray, side_m: float
) -> tuple[np.ndarray, float] | None:
    """The nearest footprint box whose belief is near the region's best; None if no belief."""
    mass = box_mass(grid, field, side_m)
    best = float(mass.max())
    if best <= 0.0:
        return None
    x, y = grid.centres
    cand = mass >= FALLBACK_NEAR_SHARE * best
    d2 = np.where(cand, (x - p_xy_m[0]) ** 2 + (y - p_xy_m[1]) ** 2, np.inf)
    i, j = np.unravel_index(int(np.argmin(d2)), d2.shape)
    goal = grid.centre_of(int(i), int(j))
    return goal, footprint_mass(grid, field, goal, side_m)


def footprint_mass(grid: Grid, field: np.ndarray, p_xy_m: np.ndarray, side_m: float) -> float:
    """Belief inside the footprint square centred on ``p_xy_m``."""
    rows, cols = grid.square_slices(float(p_xy_m[0]), float(p_xy_m[1]), side_m)
    return float(field[rows, cols].sum())


class LookaheadPlanner:
    """One vehicle's planner after the paper; holds only its fallback commitment."""

    def __init__(self, grid: Grid, settings: SearchSettings, *, vehicle_id: int,
                 starts_xy_m: Mapping[int, np.ndarray] | None = None):
        self.grid = grid
        self.starts_xy_m = {} if starts_xy_m is None else dict(starts_xy_m)
        self.settings = settings
        self.vehicle_id = vehicle_id
        self.rays = RayCaster(grid, settings.n_rays)
        self.limits = Limits(vmax_mps=settings.vmax_mps, amax_mps2=settings.amax_mps2)
        self.tree = TreeParams(
            depth=settings.lookahead_steps,
            n_actions=settings.n_actions,
            step_s=settings.step_s,
            vmax_mps=settings.vmax_mps,
            sensor_side_m=settings.sensor_side_m,
            discount=settings.discount,
            action_selection=settings.action_selection,
        )
        self._fallback: tuple[np.ndarray, float] | None = None
        self._route: RouteFollower | None = None
        self._route_in_band = False  # the route's segment was laid in a work band
        self._waiting_since: float | None = None  # waiting for peers (see _wait) since
        self._sweeping = False
        # a branch's length at cruise, each step weighted like its reward
        self._discounted_reach_m = sum(
            settings.discount**d * settings.step_s * settings.vmax_mps
            for d in range(settings.lookahead_steps)
        )
        self._pyr: RayPyramid | None = None
        self._pyr_of: Belief | None = None
        self._active: dict[float, ActiveCells] = {}  # per floor, for the endgame

    def step(
        self,
        now_s: float,
        state: VehicleState,
        peers_xy_m: Mapping[int, np.ndarray],
        belief: Belief,
    ) -> Plan:
        p = np.asarray(state.p_xy_m, dtype=np.float64)
        peers = other_peers(peers_xy_m, self.vehicle_id)
        pyramid = self._pyramid(belief)
        threshold = self.settings.min_gain_fraction * belief.remaining
        if belief.remaining <= REMAINING_EPS:
            return self._hold(now_s, state)
        planes = HalfPlanes.voronoi(p, [peers[k] for k in sorted(peers)])

        def in_region(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            return region_at(x, y, self.vehicle_id, p, peers)

        coverage = self.settings.endgame == "coverage"
        if coverage and self._sweeping:  # the switch is one way: no tree needed
            plan = self._endgame(now_s, state, peers, belief, None)
            if plan is not None:
                return plan
        best = expand_tree(self.grid, belief.values, self.rays, pyramid, p,
                           state.v_xy_mps, self.tree, planes, in_region)
        if coverage and not self._sweeping:
            plan = self._endgame(now_s, state, peers, belief, best)
            if plan is not None:
                return plan
        if best is not None and best.gain > threshold:
            self._fallback = None
            return self._plan(now_s, state, best.goal_xy_m, "lookahead", best.gain)
        field = np.where(own_region(self.grid, self.vehicle_id, p, peers), belief.values, 0.0)
        if float(field.sum()) <= 0.0:
            # Own region is exhausted: search what is left anywhere, which shifts
            # the partition toward the vehicles that still have work.
            field = belief.values
            best = expand_tree(self.grid, field, self.rays, pyramid, p, state.v_xy_mps,
                               self.tree)
            if best is not None and best.gain > threshold:
                self._fallback = None
                return self._plan(now_s, state, best.goal_xy_m, "lookahead", best.gain)
        goal = self._fallback_goal(field, p)
        if goal is None:
            return self._hold(now_s, state)
        return self._plan(now_s, state, goal, "fallback", 0.0)

    def _endgame(self, now_s: float, state: VehicleState, peers, belief: Belief,
                 best: TreeResult | None) -> Plan | None:
        """Sweep this vehicle's share of the remnants lane by lane while that yields more
        belief per metre than the tree's best branch (module gcs.planner.endgame);
        None: the tree leads."""
        p = np.asarray(state.p_xy_m, dtype=np.float64)
        side = self.settings.sensor_side_m
        work = self._work(p, peers, belief)
        if work is None:
            return None
        floor, slab = work
        route = self._route
        if route is not None and not route.done and self._still_mine(p, peers, belief, floor,
                                                                      slab):
            plan = route.plan(now_s, state, mode="sweep")
            if plan is not None:
                return plan
        field = belief.values if slab is None else np.where(slab.mask, belief.values, 0.0)
        along = None if slab is None else slab.along_x
        segments = lane_segments(self.grid, field, side, floor, along_x=along)
        barred = barred_entries(segments, p, list(peers.values()), side)
        if not self._sweeping:  # the switch compares the tree with the best rate
            first = best_segment(segments, p, side, barred)
            rate = 0.0 if first is None else first[2]
            tree_rate = 0.0 if best is None else best.gain / self._discounted_reach_m
            if tree_rate >= self.settings.endgame_ratio * rate:
                return None
            self._sweeping = True  # one way: mixing the two fragments the remnants
        # (rollout 0 or 1, or a single segment: best_segment's greedy choice)
        choice = rollout_segment(segments, p, side, self.settings.endgame_rollout, barred)
        if choice is None:  # a peer is nearer every entry: wait for it to sweep on
            if self._waiting_since is None:
                self._waiting_since = now_s
            if now_s - self._waiting_since < WAIT_MAX_S:
                self._route = None
                return self._wait(now_s, state, peers)
            choice = rollout_segment(segments, p, side, self.settings.endgame_rollout)
        self._waiting_since = None
        entry, exit_, _ = choice
        self._fallback = None
        self._route = RouteFollower(self.grid, self.settings, np.array([entry, exit_]))
        self._route_in_band = slab is not None
        return self._route.plan(now_s, state, mode="sweep")

    def _work(self, p: np.ndarray, peers, belief: Belief) -> tuple[float, Slab | None] | None:
        """(floor, band) of what to sweep next, or None if nothing is left: the vehicle's
        own band, else (its band done, or alone: band None) anywhere; first the cells
        above ``endgame_floor``, and once those are all swept, every cell still holding
        belief (a target can hide in ground the prior rates near zero). The active cells
        are kept incrementally (``ActiveCells``) and the band's field is built only when
        lane segments must be laid, so a step that flies on reads no full-map array."""
        for floor in (self.settings.endgame_floor / belief.values.size, 0.0):
            cells = self._active.get(floor)
            if cells is None:
                cells = self._active[floor] = ActiveCells(belief.values, floor)
            if cells.count == 0:
                continue
            if peers:  # this vehicle's band of the work; lanes along the band's long side
                known = {self.vehicle_id: p, **peers}
                anchors = {k: self.starts_xy_m.get(k, q) for k, q in known.items()}
                split_x = self.grid.width_m >= self.grid.height_m
                slab = work_slab(self.grid, cells.active, self.vehicle_id, anchors,
                                 self.settings.sensor_side_m,
                                 per_line=cells.per_col if split_x else cells.per_row)
                if slab.has_work:
                    return floor, slab
            return floor, None
        return None

    def _still_mine(self, p: np.ndarray, peers, belief: Belief, floor: float,
                    slab: Slab | None) -> bool:
        """Whether the segment being swept still ends on work of this vehicle's share
        (its band ``slab``, None: the whole map). Only peers change that: the share moves
        when they are first heard, join or vanish, and one may sweep the lane's end.
        Alone, a vehicle flies every segment it chose to its end.

        Once the vehicle has reached the entry of a segment it laid in its band, only the
        work at the segment's end counts, not the band: the bands follow the work, so the
        boundary between two of them moves back and forth as the two vehicles' paces
        differ, and a lane abandoned half-swept when it changed hands was left as a
        remnant that one of them later flew back for (the three-UAV tail, docs/algorithm.md "How the
        search works", step 5). A segment laid over the whole map (alone, or its band
        done) is dropped too: it may cross every band.

        Nor is a segment still to be entered whose entry a peer has got nearer to
        (:func:`gcs.planner.endgame.peer_nearer`): two vehicles held on one point by
        the separation rule would circle it for ever."""
        if not peers:
            return True
        route = self._route
        if route.index == 0 and peer_nearer(route.waypoints[0], p, list(peers.values()),
                                            self.settings.sensor_side_m):
            return False
        end = route.waypoints[-1]
        rows, cols = self.grid.square_slices(float(end[0]), float(end[1]),
                                             self.settings.sensor_side_m)
        here = belief.values[rows, cols] > floor
        entered = self._route_in_band and route.index >= 1
        if slab is not None and not entered:
            here &= (slab.lines[cols][None, :] if slab.split_x else slab.lines[rows][:, None])
        return bool(here.any())

    def _pyramid(self, belief: Belief) -> np.ndarray:
        """The ray pyramid of ``belief``, refreshed from its changed rectangles."""
        if self._pyr is None or self._pyr_of is not belief:
            self._pyr, self._pyr_of = RayPyramid(self.rays, belief.values), belief
            belief.take_dirty()
            self._active.clear()
        else:
            rects = belief.take_dirty()
            self._pyr.refresh(belief.values, rects)
            for cells in self._active.values():
                cells.update(belief.values, rects)
        return self._pyr.flat

    def _fallback_goal(self, field: np.ndarray, p: np.ndarray) -> np.ndarray | None:
        side = self.settings.sensor_side_m
        if self._fallback is not None:
            goal, chosen_mass = self._fallback
            here = footprint_mass(self.grid, field, goal, side)
            arrived = float(np.linalg.norm(goal - p)) <= 0.5 * side
            if not arrived and here >= FALLBACK_KEEP_SHARE * chosen_mass and here > 0:
                return goal
        self._fallback = fallback_goal(self.grid, field, p, side)
        return None if self._fallback is None else self._fallback[0]

    def _hold(self, now_s: float, state: VehicleState) -> Plan:
        """Nothing left to search: brake to a stop straight ahead."""
        return hold_plan(now_s, state, self.settings)

    def _wait(self, now_s: float, state: VehicleState, peers) -> Plan:
        """A peer is nearer every entry left: make way and wait, as "wait" (not "hold":
        there is work left, and an idle vehicle ends its search). Within two footprint
        sides of the nearest peer, the vehicle backs off to that distance; else it
        brakes to a stop. Waiting where it was blocked the peer: the separation rule
        held the peer off the entry 4.9 m away, its braking never ended, so it never
        counted as arrived (small rough-prior scene, three UAVs, seed 0)."""
        p = np.asarray(state.p_xy_m, dtype=np.float64)
        clear = 2.0 * self.settings.sensor_side_m
        near = min(peers.values(), key=lambda q: float(np.linalg.norm(p - q)))
        gap = p - np.asarray(near, dtype=np.float64)
        d = float(np.linalg.norm(gap))
        if d >= clear:
            return replace(hold_plan(now_s, state, self.settings), mode="wait")
        away = gap / d if d > 0 else np.array([1.0, 0.0])
        return self._plan(now_s, state, p + away * (clear - d), "wait", 0.0)

    def _plan(self, now_s: float, state: VehicleState, goal, mode: str, gain: float) -> Plan:
        goal = self.grid.clamp(np.asarray(goal, dtype=np.float64))
        traj = plan_trajectory(
            state.p_xy_m, state.v_xy_mps, state.a_xy_mps2, goal, self.limits,
            t0_s=now_s, stop_at_goal=(mode != "lookahead"),
        )
        return Plan(goal_xy_m=goal, trajectory=traj, mode=mode, gain=gain)
