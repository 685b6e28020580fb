"""Mission keys of the safety envelope (``gcs.safety``), all optional:

```toml
[safety]
geofence = [[0, 0], [120, 0], [120, 90], [0, 90]]  # scene ENU metres; default: the map
fence_margin_m = 1.0       # setpoints are kept this far inside the geofence
min_alt_m = 1.0            # setpoint altitude limits, metres above home
max_alt_m = 120.0
min_separation_m = 3.0     # > 0: no setpoint closer than this to a peer
```

Checked here: the polygon is simple (at least 3 vertices, finite, no crossing edges)
with room ``fence_margin_m`` inside it, the altitudes are ordered and hold the search
altitude, and the starts are ``min_separation_m`` apart (take-off is an autopilot
command, which the envelope cannot separate). With the scene
(:func:`check_safety_scene`): the polygon lies on the map and holds every start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.mission._fields import MissionFileError, check_keys, number_field, show
from gcs.mission.flight import RunSpec
from gcs.safety.fence import Fence, PolygonError, check_polygon

SAFETY_KEYS = ("geofence", "fence_margin_m", "min_alt_m", "max_alt_m", "min_separation_m")


@dataclass(frozen=True, kw_only=True)
class SafetySpec:
    #: vertices [x_m, y_m] in the scene frame; None: the map rectangle
    geofence: tuple[tuple[float, float], ...] | None = None
    fence_margin_m: float = 1.0
    min_alt_m: float = 1.0
    max_alt_m: float = 120.0
    min_separation_m: float = 3.0


def _polygon(path: Path, value: Any) -> tuple[tuple[float, float], ...]:
    field = "safety.geofence"
    ok = isinstance(value, list) and all(
        isinstance(p, list) and len(p) == 2 and all(
            isinstance(c, int | float) and not isinstance(c, bool) for c in p) for p in value)
    if not ok:
        raise MissionFileError(path, field, "expected a list of [x_m, y_m] vertices, got "
                               f"{show(value)}")
    try:
        check_polygon(value)
    except PolygonError as e:
        raise MissionFileError(path, field, str(e)) from None
    pts = [(float(x), float(y)) for x, y in value]
    if len(pts) > 3 and pts[0] == pts[-1]:
        pts = pts[:-1]
    return tuple(pts)


def parse_safety(path: Path, table: dict[str, Any]) -> SafetySpec:
    check_keys(path, "safety", table, SAFETY_KEYS, {})
    kw: dict[str, Any] = {}
    checks = {
        "fence_margin_m": ("a number of metres from 0 to 100", lambda v: 0 <= v <= 100),
        "min_alt_m": ("a number of metres >= 0", lambda v: v >= 0),
        "max_alt_m": ("a positive number of metres", lambda v: v > 0),
        "min_separation_m": ("a positive number of metres, at most 1000",
                             lambda v: 0 < v <= 1000),
    }
    for key, (expected, ok) in checks.items():
        if key in table:
            kw[key] = number_field(path, f"safety.{key}", table[key], expected, ok)
    spec = SafetySpec(**kw)
    if spec.max_alt_m <= spec.min_alt_m:
        raise MissionFileError(path, "safety.max_alt_m", f"expected more than safety.min_alt_m "
                               f"({spec.min_alt_m:g} m), got {spec.max_alt_m:g}")
    if "geofence" in table:
        poly = _polygon(path, table["geofence"])
        try:
            Fence.polygon(poly, spec.fence_margin_m)
        except PolygonError as e:
            raise MissionFileError(path, "safety.geofence", str(e)) from None
        spec = SafetySpec(geofence=poly, **kw)
    return spec


def check_safety_mission(path: Path, spec: SafetySpec, run: RunSpec,
                         starts: list[tuple[float, float]]) -> None:
    """The search and return altitudes within the limits, and the starts far enough
    apart."""
    alt = run.search_alt_m
    if alt < spec.min_alt_m:
        raise MissionFileError(path, "safety.min_alt_m", f"expected at most the search altitude "
                               f"{alt:g} m (run.search_alt_m), got {spec.min_alt_m:g}")
    if alt > spec.max_alt_m:
        raise MissionFileError(path, "safety.max_alt_m", f"expected at least the search altitude "
                               f"{alt:g} m (run.search_alt_m), got {spec.max_alt_m:g}")
    top = run.rtl_alt_for(max(len(starts) - 1, 0))
    if top > spec.max_alt_m:
        raise MissionFileError(path, "run.rtl_alt_m", (
            f"expected the highest return altitude ({top:g} m for {len(starts)} vehicles: "
            f"run.rtl_alt_m + rank x run.rtl_alt_step_m) at most safety.max_alt_m = "
            f"{spec.max_alt_m:g} m; lower run.rtl_alt_m or run.rtl_alt_step_m"))
    for k, (x, y) in enumerate(starts):
        for j in range(k):
            d = math.hypot(x - starts[j][0], y - starts[j][1])
            if d < spec.min_separation_m:
                raise MissionFileError(
                    path, f"vehicles[{k}].start",
                    f"expected at least safety.min_separation_m = {spec.min_separation_m:g} m "
                    f"from vehicles[{j}].start (take-off is not separated), got {d:.2f} m")


def check_safety_scene(path: Path, spec: SafetySpec, width_m: float, height_m: float,
                       starts: list[tuple[float, float]]) -> None:
    """The geofence on the map, and every start inside it."""
    if spec.geofence is None:
        return
    for k, (x, y) in enumerate(spec.geofence):
        if not (0 <= x <= width_m and 0 <= y <= height_m):
            raise MissionFileError(path, "safety.geofence",
                                   f"expected vertices on the scene's map [0, {width_m:g}] x "
                                   f"[0, {height_m:g}] m, got vertex {k} [{x:g}, {y:g}]")
    fence = Fence.polygon(spec.geofence, 0.0)
    for k, (x, y) in enumerate(starts):
        if not fence.allows((x, y)):
            raise MissionFileError(path, f"vehicles[{k}].start",
                                   f"expected a point inside safety.geofence, got [{x:g}, {y:g}]")
