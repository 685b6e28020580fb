"""The metrics JSON of one run. Field names are stable: later tools read them.

```
{"planner", "mission", "seed", "targets_total", "targets_found",
 "working_time_s", "total_path_length_m",
 "vehicles": [{"id", "path_length_m", "finish_time_s"}],
 "found": [{"t_s", "vehicle", "target", "path_length_m"}],
 "path_at_found_share_m": {"0.5", "0.8", "1.0"},
 "prior_rank_ideal": {"area_share", "path_m"},
 "planner_step_ms": {"p50", "p95", "p99", "max"}}
```
``working_time_s`` is when the last target was found, or the budget if not all
were. A vehicle's ``path_length_m`` is the distance it flew until then, and its
``finish_time_s`` is then too, or earlier if it ran out of belief to search.
``path_at_found_share_m`` is the distance all vehicles had flown together when
50%, 80% and 100% of the targets were found. In the report of a ``gcs agent``
process, which flies part of the team, ``found`` also holds the targets its peers
reported over the bus (``path_length_m`` is then ``null``: not known here), so
``targets_found`` and ``working_time_s`` are the team's. ``planner_step_ms`` is the only
wall-clock measurement; it is ``null`` when
timing is off, and every other field is reproducible bit for bit.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.planner.belief import FoundTargets


def path_until(samples: Sequence[tuple[float, float, float]], t_s: float) -> float:
    """Length of a (t, x, y) polyline up to time ``t_s``."""
    a = np.asarray(samples, dtype=np.float64)
    a = a[a[:, 0] <= t_s + 1e-9]
    if len(a) < 2:
        return 0.0
    return float(np.hypot(np.diff(a[:, 1]), np.diff(a[:, 2])).sum())


def step_stats(step_s: Sequence[float] | None) -> dict | None:
    if step_s is None:
        return None
    if len(step_s) == 0:
        return {"p50": 0.0, "p95": 0.0, "p99": 0.0, "max": 0.0}
    ms = np.asarray(step_s) * 1e3
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return {"p50": float(p50), "p95": float(p95), "p99": float(p99), "max": float(ms.max())}


def build_metrics(
    *,
    mission: str,
    planner: str,
    seed: int,
    n_targets: int,
    found: FoundTargets,
    end_t_s: float,
    time_budget_s: float,
    vehicles: Sequence[tuple[int, Sequence[tuple[float, float, float]], float | None]],
    step_s: Sequence[float] | None,
    ideal: dict | None = None,
) -> dict:
    all_found = len(found) == n_targets
    working = end_t_s if all_found else time_budget_s
    rows = []
    for vid, samples, idle_since in vehicles:
        finish = working if idle_since is None else min(idle_since, working)
        rows.append(
            {"id": vid, "path_length_m": path_until(samples, finish), "finish_time_s": finish}
        )
    path_at = path_at_shares(found, n_targets, vehicles)
    return {
        "planner": planner,
        "mission": mission,
        "seed": seed,
        "targets_total": n_targets,
        "targets_found": len(found),
        "working_time_s": float(working),
        "total_path_length_m": float(sum(r["path_length_m"] for r in rows)),
        "vehicles": rows,
        "found": [
            {"t_s": d.t_s, "vehicle": d.vehicle, "target": d.target,
             "path_length_m": d.path_length_m}
            for d in found.detections
        ],
        "path_at_found_share_m": path_at,
        "prior_rank_ideal": ideal,
        "planner_step_ms": step_stats(step_s),
    }


SHARES = (0.5, 0.8, 1.0)


def prior_rank_ideal(grid, prior: np.ndarray, targets_xy_m: np.ndarray, side_m: float) -> dict:
    """The prior-rank ideal: the share of the map whose prior is at least the prior
    under the least likely target. Any prior-guided sweep must cover that much to find
    every target, so ``path_m`` = that area / the footprint side is a floor for the
    find-all path (before transit). Uses the truth: a reference, not a method."""
    if len(targets_xy_m) == 0:
        return {"area_share": 0.0, "path_m": 0.0}
    c = grid.cell_m
    j = np.clip((targets_xy_m[:, 0] // c).astype(int), 0, grid.cols - 1)
    i = np.clip((targets_xy_m[:, 1] // c).astype(int), 0, grid.rows - 1)
    floor = float(np.min(prior[i, j]))
    share = float(np.mean(prior >= floor))
    return {"area_share": share, "path_m": share * grid.width_m * grid.height_m / side_m}


def path_at_shares(
    found: FoundTargets,
    n_targets: int,
    vehicles: Sequence[tuple[int, Sequence[tuple[float, float, float]], float | None]],
) -> dict[str, float | None]:
    """Total distance flown by all vehicles when 50%, 80% and 100% of the targets were
    found (``null`` where that share was never reached)."""
    out: dict[str, float | None] = {}
    times = sorted(d.t_s for d in found.detections)
    for share in SHARES:
        need = int(np.ceil(share * n_targets - 1e-9))
        key = f"{share:.1f}"
        if n_targets == 0 or need > len(times):
            out[key] = None
            continue
        t = times[max(need, 1) - 1]
        out[key] = float(sum(path_until(samples, t) for _, samples, _ in vehicles))
    return out


def write_json(metrics: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(metrics, indent=2, sort_keys=False) + "\n")
