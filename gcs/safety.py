"""The keep-in rule every search setpoint passes before it is sent.

The planner's map is not a geofence: a quintic turning near an edge, or one that
coasts at its terminal velocity, can aim up to a few metres outside. Real autopilots
(and vehicle_sim) treat the map rectangle as a fence and take their failsafe on a
breach, which ends the search. So every setpoint is kept ``margin_m`` inside the map:
a position outside is moved to the nearest point inside, and on each axis where that
happened the outward velocity and acceleration are dropped, so the vehicle stops at
the edge instead of tracking a feed-forward that carries it out.

(The full safety envelope of the reliability issue — NaN/inf, polygon fences,
altitude and limit checks, separation — will extend this module.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planner.grid import Grid


@dataclass(frozen=True, kw_only=True)
class KeepIn:
    """An axis-aligned box in scene ENU metres that setpoints must stay inside."""

    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float

    @classmethod
    def of_grid(cls, grid: Grid, margin_m: float) -> KeepIn:
        mx = min(margin_m, 0.5 * grid.width_m)
        my = min(margin_m, 0.5 * grid.height_m)
        return cls(x0_m=mx, y0_m=my, x1_m=grid.width_m - mx, y1_m=grid.height_m - my)

    def apply(
        self, p_xy_m: np.ndarray, v_xy_mps: np.ndarray, a_xy_mps2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """(position, velocity, acceleration, corrected?) kept inside the box."""
        p = np.asarray(p_xy_m, dtype=np.float64)
        lo, hi = np.array([self.x0_m, self.y0_m]), np.array([self.x1_m, self.y1_m])
        q = np.clip(p, lo, hi)
        below, above = p < lo, p > hi
        if not (below.any() or above.any()):
            return p, np.asarray(v_xy_mps, float), np.asarray(a_xy_mps2, float), False
        v = np.array(v_xy_mps, dtype=np.float64)
        a = np.array(a_xy_mps2, dtype=np.float64)
        for arr in (v, a):
            arr[below & (arr < 0)] = 0.0
            arr[above & (arr > 0)] = 0.0
        return q, v, a, True
