"""Value objects shared by every planner, and the planner interface."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcs.planner.belief import Belief
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.trajectory import Trajectory


@dataclass(frozen=True, kw_only=True)
class VehicleState:
    """A vehicle's kinematic state in the scene's ENU frame (metres, m/s, m/s^2)."""

    id: int
    t_s: float
    p_xy_m: np.ndarray
    v_xy_mps: np.ndarray
    a_xy_mps2: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Plan:
    """A planner's decision: where to go, how, and why."""

    goal_xy_m: np.ndarray
    trajectory: Trajectory
    #: "lookahead", "fallback", "sweep" (baselines), "hold" (nothing left to search),
    #: "wait" (work is left, but a peer is nearer every piece of it: brake and stay)
    mode: str
    gain: float = 0.0


@dataclass(frozen=True, kw_only=True)
class PlannerContext:
    """What every vehicle knows before take-off: the mission, not the truth.

    ``prior`` is the coarse prior map (normalised to sum 1), ``fleet`` the
    sorted ids of all vehicles and ``starts_xy_m`` their start points; planners
    that divide the map up front (zig-zag strips, Yao's subregions) use them.
    """

    grid: Grid
    settings: SearchSettings
    vehicle_id: int
    prior: np.ndarray
    fleet: tuple[int, ...]
    starts_xy_m: Mapping[int, np.ndarray]


def other_peers(peers_xy_m: Mapping[int, np.ndarray], own_id: int) -> dict[int, np.ndarray]:
    """The peers' positions as float arrays, without the vehicle's own entry."""
    return {
        pid: np.asarray(q, dtype=np.float64) for pid, q in peers_xy_m.items() if pid != own_id
    }


class Planner(Protocol):
    """One vehicle's planner. Pure: time, state, peers and belief come in as arguments."""

    def step(
        self,
        now_s: float,
        state: VehicleState,
        peers_xy_m: Mapping[int, np.ndarray],
        belief: Belief,
    ) -> Plan: ...
