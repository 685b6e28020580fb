"""One vehicle's decision core, shared by the fast-time simulator and the live agent.

A :class:`Searcher` owns the vehicle's belief, its planner and its current
trajectory. It sees only its own state, the prior, its own observations and
the peer states delivered to it. It is pure computation: time is an argument.

Replanning rule: a new plan is made when the previous one was made
``replan_period_s`` ago (default: the lookahead step T, so the vehicle flies
one tree step of each plan), or when the current trajectory has ended.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.planner.base import Plan, Planner, VehicleState
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid


@dataclass(frozen=True, kw_only=True)
class PeerState:
    """What a vehicle tells its peers: where it is, how it moves, where it goes."""

    id: int
    t_s: float
    seq: int
    p_xy_m: np.ndarray
    v_xy_mps: np.ndarray
    goal_xy_m: np.ndarray | None = None


class Searcher:
    """Belief + planner + trajectory of one vehicle."""

    def __init__(
        self,
        *,
        vehicle_id: int,
        grid: Grid,
        prior: np.ndarray,
        planner: Planner,
        sensor_side_m: float,
        replan_period_s: float,
        detection_probability: float = 1.0,
        timer: Callable[[], float] | None = None,
        peer_timeout_s: float | None = None,
        extrapolate_max_s: float = 0.0,
    ):
        self.vehicle_id = vehicle_id
        self.belief = Belief(grid, prior, detection_probability=detection_probability)
        self.planner = planner
        self.sensor_side_m = sensor_side_m
        self.replan_period_s = replan_period_s
        self.peers: dict[int, PeerState] = {}
        self.plan: Plan | None = None
        self.plan_t_s = -np.inf
        self.step_s: list[float] = []
        self._timer = timer
        #: peers not heard for this long are left out of the partition (None: never)
        self.peer_timeout_s = peer_timeout_s
        #: peer positions are extrapolated along their velocity by their age, up to this
        self.extrapolate_max_s = extrapolate_max_s
        self._heard_s: dict[int, float] = {}

    def observe(self, p_xy_m: np.ndarray) -> float:
        """Apply this vehicle's own look at its actual position."""
        return self.belief.observe(float(p_xy_m[0]), float(p_xy_m[1]), self.sensor_side_m)

    def hear(self, peer: PeerState, now_s: float | None = None) -> bool:
        """Take a peer's state; stale or duplicate messages (by seq) are ignored.

        As in the paper's map update, the peer's footprint at the reported
        position is applied to this vehicle's own belief. ``now_s`` is when it
        arrived (default: its own time stamp), for the peer timeout.
        """
        if peer.id == self.vehicle_id:
            return False
        last = self.peers.get(peer.id)
        if last is not None and peer.seq <= last.seq:
            return False
        self.peers[peer.id] = peer
        self._heard_s[peer.id] = peer.t_s if now_s is None else now_s
        self.belief.observe(float(peer.p_xy_m[0]), float(peer.p_xy_m[1]), self.sensor_side_m)
        return True

    def forget(self, peer_id: int) -> None:
        """Drop a peer (its liveliness ended): the partition absorbs its region."""
        self.peers.pop(peer_id, None)
        self._heard_s.pop(peer_id, None)

    def peer_positions(self, now_s: float | None = None) -> dict[int, np.ndarray]:
        """Where the peers are believed to be at ``now_s``: peers silent for longer than
        ``peer_timeout_s`` are left out, the others extrapolated (``extrapolate_max_s``)."""
        if now_s is None:
            return {pid: s.p_xy_m for pid, s in self.peers.items()}
        out = {}
        for pid, s in self.peers.items():
            if (self.peer_timeout_s is not None
                    and now_s - self._heard_s.get(pid, s.t_s) > self.peer_timeout_s):
                continue
            age = min(max(now_s - s.t_s, 0.0), self.extrapolate_max_s)
            out[pid] = s.p_xy_m + age * s.v_xy_mps if age > 0 else s.p_xy_m
        return out

    def heard_peers(self) -> list[tuple[PeerState, float]]:
        """The latest state of every peer and when it arrived (``hear``'s ``now_s``), in id
        order (the safety envelope's separation rule)."""
        return [(s, self._heard_s.get(pid, s.t_s)) for pid, s in sorted(self.peers.items())]

    def replan_soon(self) -> None:
        """Make a plan due now (the envelope moved the vehicle off its trajectory)."""
        self.plan_t_s = -np.inf

    def due(self, now_s: float) -> bool:
        if self.plan is None:
            return True
        return (
            now_s - self.plan_t_s >= self.replan_period_s - 1e-9
            or now_s >= self.plan.trajectory.t_end_s
        )

    def replan(self, now_s: float, state: VehicleState) -> Plan:
        return self.take_plan(now_s, *self.compute(now_s, state))

    def compute(self, now_s: float, state: VehicleState) -> tuple[Plan, float | None]:
        """A plan from the state at ``now_s`` and its compute time, not yet flown."""
        t0 = self._timer() if self._timer else 0.0
        plan = self.planner.step(now_s, state, self.peer_positions(now_s), self.belief)
        return plan, (self._timer() - t0) if self._timer else None

    def take_plan(self, now_s: float, plan: Plan, step_s: float | None = None) -> Plan:
        """Fly ``plan``, made elsewhere (gcs.planning) from this searcher's state at
        ``now_s``, as :meth:`replan` would have; ``step_s``: its compute time."""
        self.plan = plan
        if self._timer and step_s is not None:
            self.step_s.append(step_s)
        self.plan_t_s = now_s
        return plan

    def setpoint(self, now_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration to fly now."""
        assert self.plan is not None, "setpoint() before the first plan"
        return self.plan.trajectory.sample(now_s)
