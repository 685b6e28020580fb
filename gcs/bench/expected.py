"""Expected find-all over the truth's target draws: a low-noise measure of a flown search.

A run's find-all time depends on where its handful of targets happened to fall: one
target in a remnant left for last moves it by a third. With detection rate 1 and no
peer network the flight does not depend on the targets at all (a planner sees the cells
it looked at, not what it found), so one flight gives every target draw's find-all time
at once. For N targets drawn independently from a truth density f, all are found by
time t with probability G(t) = F(t)^N, F(t) being the mass of f in the cells looked at
by t, and

    E[find-all time] = integral of (1 - G(t)) dt,
    E[find-all path] = integral of (1 - G(t)) dP(t),  P(t) the fleet's path by t.

Scenes whose targets come in strata (the adversarial prior: n_s of them from each of
several densities f_s) use G = prod_s F_s^n_s. The run flies on after its real targets
are all found until G >= 1 - :data:`RESIDUAL`, so the integrals are cut where at most
that much probability is left; ``p_unfound`` is 1 - G when the flight ended (budget,
every vehicle idle, or :func:`fly_on_until_s`): above the residual, the expectation is
not defined.

For evaluation only: planners never see the truth.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.planner.grid import Grid

#: the flight stops once all targets of a draw are found with this much probability left
RESIDUAL = 1e-3
#: ... or at this multiple of the longer of the time its real targets were all found
#: and the time the fleet would take to sweep the whole map once at Vmax (a bound on
#: the suite's cost that does not cut short a method that found its real targets
#: early; one that needs more has no expectation, reported as such)
FLY_ON_FACTOR = 2.0


def fly_on_until_s(all_found_s: float, area_m2: float, side_m: float, vmax_mps: float,
                   vehicles: int) -> float:
    """When a flight flying on for the expectation stops at the latest."""
    sweep_s = area_m2 / (side_m * vmax_mps * max(vehicles, 1))
    return FLY_ON_FACTOR * max(all_found_s, sweep_s)


@dataclass(frozen=True, kw_only=True)
class Stratum:
    """``count`` targets drawn independently from ``density`` ((H, W), sum 1)."""

    density: np.ndarray
    count: int


class FirstLook:
    """The time each cell was first looked at, kept as the vehicles fly, and the
    probability that every target of a draw from ``strata`` has been seen."""

    def __init__(self, grid: Grid, strata: Sequence[Stratum], side_m: float):
        self.grid = grid
        self.strata = tuple(s for s in strata if s.count > 0)
        self.side_m = side_m
        self.t_s = np.full(grid.shape, np.inf)
        self._unseen = [1.0 for _ in self.strata]

    def look(self, t_s: float, x_m: float, y_m: float) -> None:
        rows, cols = self.grid.square_slices(x_m, y_m, self.side_m)
        block = self.t_s[rows, cols]
        new = np.isinf(block)
        if not new.any():
            return
        block[new] = t_s
        for k, s in enumerate(self.strata):
            self._unseen[k] -= float(s.density[rows, cols][new].sum())

    def p_all_seen(self) -> float:
        """G now (running sums: for the stopping test; :func:`expected_find_all` is exact)."""
        g = 1.0
        for s, unseen in zip(self.strata, self._unseen, strict=True):
            g *= max(0.0, 1.0 - max(unseen, 0.0)) ** s.count
        return g

    def done(self) -> bool:
        return self.p_all_seen() >= 1.0 - RESIDUAL


def expected_find_all(
    first: FirstLook, tracks: Mapping[int, np.ndarray]
) -> dict[str, float | None]:
    """{"time_s", "path_m", "p_unfound"}: the expectations above (None if more than
    :data:`RESIDUAL` is left unfound) from the first-look map and the flown ``tracks``
    ((k, 3) rows of t, x, y per vehicle)."""
    t = first.t_s.ravel()
    order = np.argsort(t, kind="stable")
    ts = t[order]
    seen = np.isfinite(ts)
    ts = ts[seen]
    if ts.size == 0 or not first.strata:
        return {"time_s": None, "path_m": None, "p_unfound": 1.0 if first.strata else 0.0}
    log_g = np.zeros(ts.size)
    for s in first.strata:
        f = np.cumsum(s.density.ravel()[order][seen])
        with np.errstate(divide="ignore"):
            log_g += s.count * np.log(np.clip(f, 0.0, 1.0))
    # G just after each distinct first-look time (cells looked at in the same tick
    # count together)
    last = np.r_[ts[1:] != ts[:-1], True]
    tau, g = ts[last], np.exp(log_g[last])
    p_unfound = float(max(0.0, 1.0 - g[-1]))
    if p_unfound > RESIDUAL:
        return {"time_s": None, "path_m": None, "p_unfound": p_unfound}
    path = fleet_path_at(tracks, np.r_[0.0, tau])
    time_s = float(tau[0] + np.sum((1.0 - g[:-1]) * np.diff(tau)))
    path_m = float(path[1] - path[0] + np.sum((1.0 - g[:-1]) * np.diff(path[1:])))
    return {"time_s": time_s, "path_m": path_m, "p_unfound": p_unfound}


def fleet_path_at(tracks: Mapping[int, np.ndarray], t_s: np.ndarray) -> np.ndarray:
    """The path flown by the whole fleet by each time of ``t_s``."""
    total = np.zeros(len(t_s))
    for tr in tracks.values():
        tr = np.asarray(tr, dtype=np.float64).reshape(-1, 3)
        cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(tr[:, 1]), np.diff(tr[:, 2])))]
        total += np.interp(t_s, tr[:, 0], cum)
    return total


def scene_strata(generator: str | None, seed: int, params: Mapping, n_targets: int
                 ) -> list[Stratum] | None:
    """How a generated scene's ``n_targets`` targets were drawn, or None (a scene read
    from a file has no known truth)."""
    if generator == "intertidal":
        from gcs.mission.generators.intertidal import intertidal_layers

        layers = intertidal_layers(seed, **params)
        if layers.low_prior is None:
            return [Stratum(density=layers.truth_density, count=n_targets)]
        habitat = layers.habitat_density
        low = habitat * layers.low_prior
        return [Stratum(density=habitat, count=n_targets - layers.n_adversarial),
                Stratum(density=low / float(low.sum()), count=layers.n_adversarial)]
    if generator == "blobs":
        from gcs.mission import blobs_truth_density

        return [Stratum(density=blobs_truth_density(seed, **params), count=n_targets)]
    return None
