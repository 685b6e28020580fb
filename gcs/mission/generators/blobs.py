"""The ``blobs`` generator: a true intensity made of a few random anisotropic Gaussians
plus a small floor; targets drawn from it; a coarse, imperfect prior derived from it.
Deterministic for a seed (bit for bit). See :func:`blobs`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission._fields import show
from gcs.mission.generators.common import (
    MAX_CELLS,
    GeneratorParamError,
    Param,
    block_mean,
    check_params,
    check_seed,
    sample_targets,
    upsample,
)
from gcs.mission.scene import MAX_CELL_M, Scene

#: floor of the true intensity, as a share of its peak
_FLOOR_FRACTION = 0.02
#: sd of the prior's blob-centre jitter, as a share of each blob's smaller sigma
_JITTER_FRACTION = 0.3
#: sigma of the log of the prior's per-block multiplicative noise
_LOG_NOISE_SD = 0.35


_BLOBS_PARAMS: dict[str, Param] = {
    "width_m": Param(is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"),
    "height_m": Param(is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"),
    "cell_m": Param(is_int=False, ok=lambda v: 0 < v <= MAX_CELL_M,
                     expected=f"a positive number of metres, at most {MAX_CELL_M:g}"),
    "n_blobs": Param(is_int=True, ok=lambda v: 1 <= v <= 64, expected="an integer from 1 to 64"),
    "n_targets": Param(
        is_int=True, ok=lambda v: 0 <= v <= 100_000, expected="an integer from 0 to 100000"
    ),
    "prior_block_m": Param(
        is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"
    ),
    "n_starts": Param(is_int=True, ok=lambda v: 1 <= v <= 64, expected="an integer from 1 to 64"),
}

_BLOBS_DEFAULTS: dict[str, float | int] = {
    "width_m": 120.0,
    "height_m": 90.0,
    "cell_m": 1.0,
    "n_blobs": 4,
    "n_targets": 12,
    "prior_block_m": 10.0,
    "n_starts": 3,
}


def check_blobs(seed: Any, params: Mapping[str, Any]) -> tuple[int, dict[str, float | int]]:
    """Checked seed and full parameter set of ``blobs`` (defaults filled in)."""
    seed = check_seed(seed)
    p = {**_BLOBS_DEFAULTS, **check_params("blobs", _BLOBS_PARAMS, params)}
    cell = float(p["cell_m"])
    for side in ("width_m", "height_m"):
        if p[side] < cell:
            raise GeneratorParamError(
                side, f"expected at least cell_m ({cell:g} m), got {show(p[side])}"
            )
    n_cells = round(p["width_m"] / cell) * round(p["height_m"] / cell)
    if n_cells > MAX_CELLS:
        raise GeneratorParamError(
            "cell_m", f"expected a map of at most {MAX_CELLS} cells, got {n_cells} cells"
        )
    return seed, p


def _intensity(
    x: np.ndarray, y: np.ndarray, centres: np.ndarray, inv_covs: np.ndarray, weights: np.ndarray
) -> np.ndarray:
    """Sum of Gaussians ``w * exp(-d^T A d / 2)`` evaluated at points (x, y)."""
    total = np.zeros_like(x)
    for (cx, cy), a, w in zip(centres, inv_covs, weights, strict=True):
        dx, dy = x - cx, y - cy
        q = a[0, 0] * dx * dx + 2.0 * a[0, 1] * dx * dy + a[1, 1] * dy * dy
        total += w * np.exp(-0.5 * q)
    return total


@dataclass(frozen=True, kw_only=True)
class _Blobs:
    """Random Gaussian blobs: centres (k, 2), sigmas (k, 2), inverse covariances (k, 2, 2)."""

    centres: np.ndarray
    sigmas: np.ndarray
    inv_covs: np.ndarray
    weights: np.ndarray


def _random_blobs(rng: np.random.Generator, k: int, w_m: float, h_m: float) -> _Blobs:
    centres = rng.uniform([0.1 * w_m, 0.1 * h_m], [0.9 * w_m, 0.9 * h_m], size=(k, 2))
    sigmas = rng.uniform(0.06, 0.18, size=(k, 2)) * min(w_m, h_m)
    angles = rng.uniform(0.0, np.pi, size=k)
    weights = rng.uniform(0.5, 1.0, size=k)
    cos, sin = np.cos(angles), np.sin(angles)
    rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)
    inv_covs = rot @ (np.eye(2) / sigmas[:, None, :] ** 2) @ rot.transpose(0, 2, 1)
    return _Blobs(centres=centres, sigmas=sigmas, inv_covs=inv_covs, weights=weights)


def _with_floor(a: np.ndarray) -> np.ndarray:
    return a + _FLOOR_FRACTION * a.max()


def _blobs_layers(seed: int, p: Mapping[str, float | int]) -> tuple[np.ndarray, Scene]:
    """The true intensity (normalised to sum 1) and the scene, for checked parameters."""
    c = float(p["cell_m"])
    cols, rows = round(p["width_m"] / c), round(p["height_m"] / c)
    w_m, h_m = cols * c, rows * c
    rng = np.random.default_rng(seed)
    truth_blobs = _random_blobs(rng, int(p["n_blobs"]), w_m, h_m)
    x, y = np.meshgrid((np.arange(cols) + 0.5) * c, (np.arange(rows) + 0.5) * c)
    b = truth_blobs
    truth = _with_floor(_intensity(x, y, b.centres, b.inv_covs, b.weights))
    targets = sample_targets(rng, truth, c, int(p["n_targets"]))

    jitter_sd_m = _JITTER_FRACTION * b.sigmas.min(axis=1)
    jitter = rng.normal(size=b.centres.shape) * jitter_sd_m[:, None]
    guess = _with_floor(_intensity(x, y, b.centres + jitter, b.inv_covs, b.weights))
    block = max(1, round(float(p["prior_block_m"]) / c))
    coarse = block_mean(guess, block)
    coarse = coarse * rng.lognormal(0.0, _LOG_NOISE_SD, size=coarse.shape)
    prior = upsample(coarse, block, (rows, cols))

    n = int(p["n_starts"])
    starts = np.column_stack([(np.arange(n) + 0.5) * (w_m / n), np.full(n, 0.5 * c)])
    scene = Scene(
        prior=prior / prior.sum(),
        cell_m=c,
        targets_xy_m=targets,
        starts_xy_m=starts,
        name=f"blobs seed {seed}",
    )
    return truth / truth.sum(), scene


def blobs(
    seed: int,
    *,
    width_m: float = 120.0,
    height_m: float = 90.0,
    cell_m: float = 1.0,
    n_blobs: int = 4,
    n_targets: int = 12,
    prior_block_m: float = 10.0,
    n_starts: int = 3,
) -> Scene:
    """A scene of ``n_blobs`` random anisotropic Gaussian hot spots on a small floor.

    The map has ``round(width_m / cell_m)`` x ``round(height_m / cell_m)`` cells.
    Truth: each blob has a centre uniform in the middle 80% of the map, sigmas uniform in
    [6%, 18%] of the map's shorter side, a random rotation and a weight in [0.5, 1]; a floor
    of 2% of the peak is added. Exactly ``n_targets`` targets are drawn from the truth (cell
    with probability proportional to intensity, position uniform in the cell).
    Prior: the blobs with centres jittered (sd 30% of the smaller sigma), averaged over
    ``prior_block_m`` blocks (partial blocks at the north and east edges), each block
    multiplied by lognormal noise (log-sd 0.35), upsampled back to the cells and normalised
    to sum 1. ``n_starts`` starts are spread evenly along the bottom edge, half a cell in.
    All randomness comes from ``numpy.random.default_rng(seed)``.
    """
    params = {
        "width_m": width_m,
        "height_m": height_m,
        "cell_m": cell_m,
        "n_blobs": n_blobs,
        "n_targets": n_targets,
        "prior_block_m": prior_block_m,
        "n_starts": n_starts,
    }
    return _blobs_layers(*check_blobs(seed, params))[1]


def blobs_truth_density(seed: int, **params: Any) -> np.ndarray:
    """The (H, W) true intensity behind ``blobs(seed, **params)``, normalised to sum 1;
    the targets were drawn from it. For evaluation only: planners must not see it."""
    return _blobs_layers(*check_blobs(seed, params))[0]
