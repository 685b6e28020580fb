"""The safety envelope every setpoint passes before it is sent (see ``envelope.py``).

``live_envelope`` is what a ``gcs run`` / ``gcs agent`` vehicle flies with: every rule.
``sim_envelope`` is what ``gcs simulate`` flies with: the rules that describe the team
rather than an autopilot (non-finite values, separation, speed and acceleration, and a
geofence the mission gives); the map's edge is not a fence in fast time, where the
planner's trajectory is the vehicle and no autopilot can breach it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gcs.safety.envelope import (
    KINDS,
    Checked,
    Correction,
    CorrectionLog,
    SafetyEnvelope,
    Setpoint,
)
from gcs.safety.fence import Fence, PolygonError, check_polygon
from gcs.safety.separation import Peer, predict

if TYPE_CHECKING:
    from gcs.mission.safety import SafetySpec
    from gcs.planner.config import SearchSettings
    from gcs.planner.grid import Grid

__all__ = ["KINDS", "Checked", "Correction", "CorrectionLog", "Fence", "Peer", "PolygonError",
           "SafetyEnvelope", "Setpoint", "check_polygon", "live_envelope", "mission_fence",
           "predict", "prior_inside", "sim_envelope"]


def mission_fence(spec: SafetySpec, grid: Grid) -> Fence:
    """The mission's geofence polygon, or the map rectangle, with the fence margin."""
    if spec.geofence is not None:
        return Fence.polygon(spec.geofence, spec.fence_margin_m)
    return Fence.rectangle(grid.width_m, grid.height_m, spec.fence_margin_m)


def prior_inside(prior: np.ndarray, grid: Grid, spec: SafetySpec | None) -> np.ndarray:
    """The prior the planners search: with a mission geofence, cells whose centre lies
    outside the polygon hold nothing (no vehicle may fly there; the camera may still see
    them from inside, and a target seen there still counts). Normalised to sum 1; without a
    geofence (or if it holds no cell centre) the prior, normalised, as it was."""
    p = np.asarray(prior, dtype=np.float64)
    p = p / p.sum()
    if spec is None or spec.geofence is None:
        return p
    fence = Fence.polygon(spec.geofence, 0.0)
    x, y = grid.centres
    inside = fence.contains_many(np.stack([x.ravel(), y.ravel()], axis=1)).reshape(p.shape)
    masked = np.where(inside, p, 0.0)
    total = float(masked.sum())
    return p if total <= 0 else masked / total


def live_envelope(spec: SafetySpec, grid: Grid, search: SearchSettings, vehicle_id: int,
                  tick_s: float) -> SafetyEnvelope:
    return SafetyEnvelope(vehicle_id=vehicle_id, fence=mission_fence(spec, grid),
                          min_alt_m=spec.min_alt_m, max_alt_m=spec.max_alt_m,
                          vmax_mps=search.vmax_mps, amax_mps2=search.amax_mps2,
                          min_separation_m=spec.min_separation_m, tick_s=tick_s)


def sim_envelope(spec: SafetySpec, grid: Grid, search: SearchSettings, vehicle_id: int,
                 dt_s: float) -> SafetyEnvelope:
    fence = None if spec.geofence is None else mission_fence(spec, grid)
    return SafetyEnvelope(vehicle_id=vehicle_id, fence=fence, vmax_mps=search.vmax_mps,
                          amax_mps2=search.amax_mps2, min_separation_m=spec.min_separation_m,
                          tick_s=dt_s)
