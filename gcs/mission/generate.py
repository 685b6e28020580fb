"""Synthetic scene generators, deterministic for a seed (bit for bit).

``generate_scene(name, seed, params)`` dispatches on the generator's name. Each generator
checks its parameters first and raises :class:`GeneratorParamError` (a ``ValueError``)
naming the parameter at fault, so a mission file can point at ``scene.<param>``.

Generators:

``blobs``
    A true intensity made of a few random anisotropic Gaussians plus a small floor;
    targets drawn from it; a coarse, imperfect prior derived from it. See :func:`blobs`.
``intertidal``
    A tidal-flat DEM (synthetic, or a real one via ``dem``) and a Poisson occurrence
    quadratic in normalised elevation plus a slope term; coarse, rough or adversarial
    prior. See :mod:`gcs.mission.terrain`.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission._fields import show
from gcs.mission.scene import MAX_CELL_M, Scene

#: total cells a generated map may have: 3000 x 3000, the largest map the planner-step
#: benchmark measures (its belief alone is 72 MB per vehicle)
MAX_CELLS = 9_000_000
#: floor of the true intensity, as a share of its peak
_FLOOR_FRACTION = 0.02
#: sd of the prior's blob-centre jitter, as a share of each blob's smaller sigma
_JITTER_FRACTION = 0.3
#: sigma of the log of the prior's per-block multiplicative noise
_LOG_NOISE_SD = 0.35


class GeneratorParamError(ValueError):
    """A generator parameter (or ``generator`` / ``seed`` itself) that is not valid."""

    def __init__(self, param: str, reason: str) -> None:
        super().__init__(param, reason)
        self.param = param
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.param}: {self.reason}"


@dataclass(frozen=True, kw_only=True)
class _Param:
    is_int: bool
    ok: Callable[[float], bool]
    expected: str


def _check_value(name: str, spec: _Param, value: Any) -> float | int:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if spec.is_int:
        good = number and isinstance(value, int) and spec.ok(value)
    else:
        good = number and math.isfinite(value) and spec.ok(value)
    if not good:
        raise GeneratorParamError(name, f"expected {spec.expected}, got {show(value)}")
    return int(value) if spec.is_int else float(value)


def _check_seed(seed: Any) -> int:
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise GeneratorParamError("seed", f"expected a non-negative integer, got {show(seed)}")
    return seed


def _check_params(
    generator: str, specs: Mapping[str, _Param], params: Mapping[str, Any]
) -> dict[str, float | int]:
    out: dict[str, float | int] = {}
    for name, value in params.items():
        if name not in specs:
            reason = f"unknown parameter of generator {generator!r}; expected one of "
            reason += ", ".join(specs)
            close = difflib.get_close_matches(name, list(specs), n=1)
            if close:
                reason += f" (did you mean {close[0]!r}?)"
            raise GeneratorParamError(name, reason)
        out[name] = _check_value(name, specs[name], value)
    return out


_BLOBS_PARAMS: dict[str, _Param] = {
    "width_m": _Param(is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"),
    "height_m": _Param(is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"),
    "cell_m": _Param(is_int=False, ok=lambda v: 0 < v <= MAX_CELL_M,
                     expected=f"a positive number of metres, at most {MAX_CELL_M:g}"),
    "n_blobs": _Param(is_int=True, ok=lambda v: 1 <= v <= 64, expected="an integer from 1 to 64"),
    "n_targets": _Param(
        is_int=True, ok=lambda v: 0 <= v <= 100_000, expected="an integer from 0 to 100000"
    ),
    "prior_block_m": _Param(
        is_int=False, ok=lambda v: v > 0, expected="a positive number of metres"
    ),
    "n_starts": _Param(is_int=True, ok=lambda v: 1 <= v <= 64, expected="an integer from 1 to 64"),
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


def _check_blobs(seed: Any, params: Mapping[str, Any]) -> tuple[int, dict[str, float | int]]:
    """Checked seed and full parameter set of ``blobs`` (defaults filled in)."""
    seed = _check_seed(seed)
    p = {**_BLOBS_DEFAULTS, **_check_params("blobs", _BLOBS_PARAMS, params)}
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


def _block_mean(a: np.ndarray, block: int) -> np.ndarray:
    """Means over ``block`` x ``block`` cell blocks (partial blocks at the far edges)."""
    rows, cols = np.arange(0, a.shape[0], block), np.arange(0, a.shape[1], block)
    sums = np.add.reduceat(np.add.reduceat(a, rows, axis=0), cols, axis=1)
    heights = np.diff(np.append(rows, a.shape[0]))
    widths = np.diff(np.append(cols, a.shape[1]))
    return sums / np.outer(heights, widths)


def _upsample(blocks: np.ndarray, block: int, shape: tuple[int, int]) -> np.ndarray:
    return np.repeat(np.repeat(blocks, block, axis=0), block, axis=1)[: shape[0], : shape[1]]


def _sample_targets(
    rng: np.random.Generator, intensity: np.ndarray, cell_m: float, n: int
) -> np.ndarray:
    """``n`` points: a cell drawn with probability proportional to intensity, then uniform."""
    rows, cols = intensity.shape
    p = intensity.ravel() / intensity.sum()
    flat = rng.choice(p.size, size=n, p=p)
    i, j = np.divmod(flat, cols)
    u = rng.random((n, 2))
    x = np.minimum((j + u[:, 0]) * cell_m, np.nextafter(cols * cell_m, 0.0))
    y = np.minimum((i + u[:, 1]) * cell_m, np.nextafter(rows * cell_m, 0.0))
    return np.column_stack([x, y]).astype(np.float64).reshape(n, 2)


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
    targets = _sample_targets(rng, truth, c, int(p["n_targets"]))

    jitter_sd_m = _JITTER_FRACTION * b.sigmas.min(axis=1)
    jitter = rng.normal(size=b.centres.shape) * jitter_sd_m[:, None]
    guess = _with_floor(_intensity(x, y, b.centres + jitter, b.inv_covs, b.weights))
    block = max(1, round(float(p["prior_block_m"]) / c))
    coarse = _block_mean(guess, block)
    coarse = coarse * rng.lognormal(0.0, _LOG_NOISE_SD, size=coarse.shape)
    prior = _upsample(coarse, block, (rows, cols))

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
    return _blobs_layers(*_check_blobs(seed, params))[1]


def blobs_truth_density(seed: int, **params: Any) -> np.ndarray:
    """The (H, W) true intensity behind ``blobs(seed, **params)``, normalised to sum 1;
    the targets were drawn from it. For evaluation only: planners must not see it."""
    return _blobs_layers(*_check_blobs(seed, params))[0]


@dataclass(frozen=True, kw_only=True)
class _Generator:
    check: Callable[[Any, Mapping[str, Any]], object]
    make: Callable[..., Scene]


def _check_intertidal(seed: Any, params: Mapping[str, Any]) -> object:
    from gcs.mission.terrain import check_intertidal  # terrain imports this module

    return check_intertidal(seed, params)


def _intertidal(seed: int, **params: Any) -> Scene:
    from gcs.mission.terrain import intertidal

    return intertidal(seed, **params)


_GENERATORS: dict[str, _Generator] = {
    "blobs": _Generator(check=_check_blobs, make=blobs),
    "intertidal": _Generator(check=_check_intertidal, make=_intertidal),
}
#: names of the known generators
GENERATOR_NAMES: tuple[str, ...] = tuple(_GENERATORS)


def _lookup(generator: Any) -> _Generator:
    if isinstance(generator, str) and generator in _GENERATORS:
        return _GENERATORS[generator]
    reason = f"expected one of {', '.join(GENERATOR_NAMES)}, got {show(generator)}"
    if isinstance(generator, str):
        close = difflib.get_close_matches(generator, GENERATOR_NAMES, n=1)
        if close:
            reason += f" (did you mean {close[0]!r}?)"
    raise GeneratorParamError("generator", f"unknown scene generator: {reason}")


def check_generator_params(generator: str, seed: int, params: Mapping[str, Any]) -> None:
    """Raise GeneratorParamError if ``generate_scene`` would refuse these arguments."""
    _lookup(generator).check(seed, params)


def generate_scene(generator: str, seed: int, params: Mapping[str, Any]) -> Scene:
    """Run generator ``generator`` (one of GENERATOR_NAMES) with ``seed`` and ``params``.

    Raises GeneratorParamError (a ValueError) naming ``generator``, ``seed`` or the
    parameter at fault.
    """
    gen = _lookup(generator)
    gen.check(seed, params)
    return gen.make(seed, **params)
