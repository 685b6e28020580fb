"""A geofence: an inclusion polygon (local NED x/y), a maximum altitude and a radius."""

from __future__ import annotations

import math
from dataclasses import dataclass


def point_in_polygon(x: float, y: float, poly: tuple[tuple[float, float], ...]) -> bool:
    """Even-odd rule; points on the boundary count as inside (closed fence)."""
    inside = False
    n = len(poly)
    for k in range(n):
        (x1, y1), (x2, y2) = poly[k], poly[(k + 1) % n]
        # on the edge: collinear and within the segment's box
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        if abs(cross) < 1e-9 and min(x1, x2) - 1e-9 <= x <= max(x1, x2) + 1e-9 \
                and min(y1, y2) - 1e-9 <= y <= max(y1, y2) + 1e-9:
            return True
        if (y1 > y) != (y2 > y):
            x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_at:
                inside = not inside
    return inside


@dataclass(frozen=True, kw_only=True)
class Geofence:
    """``polygon_ned_m``: vertices (x north, y east) in the local frame, or None for no polygon.

    ``alt_max_m``: metres above home; ``radius_m``: horizontal distance from home; either
    0 disables that part.
    """

    polygon_ned_m: tuple[tuple[float, float], ...] | None = None
    alt_max_m: float = 0.0
    radius_m: float = 0.0

    def breach(self, x_m: float, y_m: float, alt_m: float) -> str | None:
        """Which part is breached at this position (None if inside)."""
        if self.alt_max_m > 0 and alt_m > self.alt_max_m:
            return "altitude"
        if self.radius_m > 0 and math.hypot(x_m, y_m) > self.radius_m:
            return "radius"
        if self.polygon_ned_m is not None and not point_in_polygon(x_m, y_m, self.polygon_ned_m):
            return "polygon"
        return None
