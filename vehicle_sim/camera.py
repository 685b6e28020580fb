"""The simulated camera: which true targets the footprint covers, and the detection log.

The footprint rule is vehicle_sim's own (a nadir camera over flat ground), shared with
the ground service's belief update; no autopilot firmware is involved.

Footprint: a square of side ``2 * alt * tan(FOV / 2)`` (FOV 90 degrees by default),
axis-aligned in the scene frame and centred on the vehicle's true position (no GPS
noise). ``alt`` is the height above home.

Edge rule (the same as the ground service's belief update, so that a cell the ground
marks as searched can never hide a target): a target at (x, y) lies in the cell
(i, j) = (floor(y / c), floor(x / c)), cells being half-open [j c, (j + 1) c); it is
seen when that cell's centre lies in the closed square, ``|cx - x_v| <= side / 2`` and
``|cy - y_v| <= side / 2``. Without a cell size (c = 0) the target point itself is
tested against the closed square.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_sim.detection import Target


@dataclass(frozen=True, kw_only=True)
class Detection:
    """One detected target: its sequence number, which target, when, and where (scene ENU)."""

    index: int
    target: int
    t_s: float
    x_m: float
    y_m: float
    z_m: float


def footprint_side_m(alt_m: float, fov_deg: float) -> float:
    return 2.0 * max(alt_m, 0.0) * math.tan(math.radians(fov_deg) / 2.0)


def targets_in_footprint(targets_xy_m: np.ndarray, cell_m: float, x_m: float, y_m: float,
                         side_m: float) -> np.ndarray:
    """Indices of the targets the square footprint at (x, y) sees (edge rule above)."""
    if len(targets_xy_m) == 0 or side_m <= 0:
        return np.zeros(0, dtype=np.int64)
    pts = (np.floor(targets_xy_m / cell_m) + 0.5) * cell_m if cell_m > 0 else targets_xy_m
    h = 0.5 * side_m
    inside = (np.abs(pts[:, 0] - x_m) <= h) & (np.abs(pts[:, 1] - y_m) <= h)
    return np.flatnonzero(inside)


class Camera:
    """Looks at the true targets and keeps the log of first detections (one per target)."""

    def __init__(self, *, targets_xy_m: np.ndarray, cell_m: float, fov_deg: float = 90.0,
                 ground_m=None) -> None:
        self.targets_xy_m = np.asarray(targets_xy_m, dtype=np.float64).reshape(-1, 2)
        self.cell_m = cell_m
        self.fov_deg = fov_deg
        self._ground_m = ground_m
        self.detections: list[Detection] = []
        #: the targets in the footprint in the last frame
        self.in_view: list[Target] = []
        self._seen: set[int] = set()

    def target(self, k: int) -> Target:
        tx, ty = (float(v) for v in self.targets_xy_m[k])
        tz = float(self._ground_m(tx, ty)) if self._ground_m else 0.0
        return Target(index=k, x_m=tx, y_m=ty, z_m=tz)

    def look(self, t_s: float, x_m: float, y_m: float, alt_m: float) -> list[Detection]:
        """One frame at scene position (x, y), ``alt_m`` above home; returns new detections
        (``in_view`` has every target in the footprint)."""
        side = footprint_side_m(alt_m, self.fov_deg)
        new: list[Detection] = []
        self.in_view = []
        for k in targets_in_footprint(self.targets_xy_m, self.cell_m, x_m, y_m, side):
            tg = self.target(int(k))
            self.in_view.append(tg)
            if tg.index in self._seen:
                continue
            self._seen.add(tg.index)
            d = Detection(index=len(self.detections), target=tg.index, t_s=t_s, x_m=tg.x_m,
                          y_m=tg.y_m, z_m=tg.z_m)
            self.detections.append(d)
            new.append(d)
        return new
