"""Planner names as used in mission files and on the command line."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from gcs.planner.base import Planner, PlannerContext
from gcs.planner.paper import LookaheadPlanner

Factory = Callable[[PlannerContext], Planner]

_FACTORIES: dict[str, Factory] = {
    "lookahead": lambda ctx: LookaheadPlanner(
        ctx.grid, ctx.settings, vehicle_id=ctx.vehicle_id, starts_xy_m=ctx.starts_xy_m
    ),
    # the paper's method alone, as published: no endgame (for side-by-side tables)
    "lookahead-paper": lambda ctx: LookaheadPlanner(
        ctx.grid, replace(ctx.settings, endgame="off"), vehicle_id=ctx.vehicle_id
    ),
}


def register(name: str, factory: Factory) -> None:
    """Add a planner under ``name`` (used by the baselines' modules)."""
    _FACTORIES[name] = factory


def planner_names() -> tuple[str, ...]:
    _load_baselines()
    return tuple(_FACTORIES)


def make_planner(name: str, ctx: PlannerContext) -> Planner:
    _load_baselines()
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(
            f"unknown planner {name!r}; expected one of {', '.join(_FACTORIES)}"
        ) from None
    return factory(ctx)


def _load_baselines() -> None:
    try:
        import gcs.planner.baselines  # noqa: F401  (registers its planners)
    except ModuleNotFoundError as exc:
        if exc.name != "gcs.planner.baselines":
            raise
