"""Planner settings: one frozen object passed in, never module globals.

Every field maps one-to-one to a key of a mission file's ``[search]`` table.
Defaults follow the paper where it states a value (lookahead 5, Vmax 2 m/s,
Amax 2 m/s^2, 5 m square footprint, detection rate 1). The values the paper
leaves open are chosen here; docs/mission-file.md ("Planner settings the paper
leaves open") gives the reasoning for each.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

PLANNERS = (
    "lookahead",
    "lookahead-paper",
    "zigzag",
    "spiral",
    "global-max",
    "local-max",
    "heuristic-local-max",
    "voronoi-global-max",
    "voronoi-hlm",
    "yao",
    "manjanna",
)
ACTION_SELECTIONS = ("peaks", "top")
ENDGAMES = ("coverage", "off")


@dataclass(frozen=True, kw_only=True)
class SearchSettings:
    """Settings of one vehicle's planner. Units are in the names."""

    planner: str = "lookahead"
    #: depth N of the lookahead tree (paper: 5)
    lookahead_steps: int = 5
    vmax_mps: float = 2.0
    amax_mps2: float = 2.0
    #: side S of the square camera footprint on the ground (paper: 5 m)
    sensor_side_m: float = 5.0
    #: detection probability pd of a target inside the footprint (paper: 1)
    detection_probability: float = 1.0
    #: N_s: rays around the circle; 32 puts one ray per footprint width at the
    #: tree's horizon (2*pi*N*T*Vmax / S = 31.4 for the paper's values)
    n_rays: int = 32
    #: N_a: directions expanded at each tree node
    n_actions: int = 3
    #: gamma: discount per lookahead step
    discount: float = 0.9
    #: T: forward-simulation step; S / Vmax makes consecutive footprints abut
    #: at cruise speed, and T >= 2 Vmax / Amax keeps any reversal feasible
    step_s: float = 2.5
    #: "peaks": expand the N_a best local maxima of the ray gain over angle
    #: (then the next best rays); "top": the N_a best rays, as the paper reads
    action_selection: str = "peaks"
    #: a best branch whose discounted gain is at most this share of the belief
    #: left in the map counts as "gains nothing" (fallback)
    min_gain_fraction: float = 1e-6
    #: "coverage": whenever the best lane segment of the region's remaining belief
    #: yields more belief per metre flown (transit included) than the tree's best
    #: branch, sweep that segment (gcs.planner.endgame); "off": the paper's method
    #: alone (tree + global-maximum fallback)
    endgame: str = "coverage"
    #: the switch: sweep when tree rate < endgame_ratio x best segment rate
    endgame_ratio: float = 1.0
    #: cells below this share of the prior's mean cell value count as searched
    endgame_floor: float = 0.05
    #: the next lane segment is chosen by rollout over this many of the best first
    #: moves, each completed greedily (gcs.planner.endgame.rollout_segment); 0: greedy
    endgame_rollout: int = 8

    def __post_init__(self) -> None:
        for f in fields(self):
            check = _CHECKS.get(f.name)
            if check is not None:
                value = getattr(self, f.name)
                ok, expected = check
                if not ok(value):
                    raise ValueError(f"{f.name}: expected {expected}, got {value!r}")

    @property
    def horizon_m(self) -> float:
        """Distance the tree can reach at cruise speed."""
        return self.lookahead_steps * self.step_s * self.vmax_mps


def _pos(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and v > 0 and v < float("inf")


def _pos_at_most(hi: float):
    """Positive and at most ``hi``: absurd magnitudes (1e308 m/s) overflow the planners."""
    return lambda v: _pos(v) and v <= hi


#: upper bounds far beyond any multicopter search, below where the maths overflows
MAX_VMAX_MPS = 100.0
MAX_AMAX_MPS2 = 100.0
MAX_SENSOR_SIDE_M = 1000.0
MAX_STEP_S = 60.0


def _int_in(lo: int, hi: int):
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


_CHECKS: dict[str, tuple[Any, str]] = {
    "planner": (lambda v: v in PLANNERS, f"one of {', '.join(PLANNERS)}"),
    "lookahead_steps": (_int_in(1, 8), "an integer from 1 to 8"),
    "vmax_mps": (_pos_at_most(MAX_VMAX_MPS), f"a positive number of m/s, at most {MAX_VMAX_MPS:g}"),
    "amax_mps2": (_pos_at_most(MAX_AMAX_MPS2),
                  f"a positive number of m/s^2, at most {MAX_AMAX_MPS2:g}"),
    "sensor_side_m": (_pos_at_most(MAX_SENSOR_SIDE_M),
                      f"a positive number of metres, at most {MAX_SENSOR_SIDE_M:g}"),
    "detection_probability": (
        lambda v: isinstance(v, int | float) and 0 < v <= 1,
        "a probability in (0, 1]",
    ),
    "n_rays": (_int_in(4, 360), "an integer from 4 to 360"),
    "n_actions": (_int_in(1, 8), "an integer from 1 to 8"),
    "discount": (lambda v: isinstance(v, int | float) and 0 < v <= 1, "a number in (0, 1]"),
    "step_s": (_pos_at_most(MAX_STEP_S), f"a positive number of seconds, at most {MAX_STEP_S:g}"),
    "action_selection": (
        lambda v: v in ACTION_SELECTIONS,
        f"one of {', '.join(ACTION_SELECTIONS)}",
    ),
    "endgame": (lambda v: v in ENDGAMES, f"one of {', '.join(ENDGAMES)}"),
    "endgame_ratio": (_pos, "a positive number"),
    "endgame_floor": (
        lambda v: isinstance(v, int | float) and not isinstance(v, bool) and 0 < v < 1,
        "a number in (0, 1)",
    ),
    "endgame_rollout": (_int_in(0, 64), "an integer from 0 to 64"),
    "min_gain_fraction": (
        lambda v: isinstance(v, int | float) and 0 <= v < 1,
        "a number in [0, 1)",
    ),
}


def check_field(name: str, value: Any) -> str | None:
    """Return what was expected if ``value`` is not valid for field ``name``, else None."""
    check = _CHECKS.get(name)
    if check is None:
        return None
    ok, expected = check
    return None if ok(value) else expected
