"""What every scene generator shares: the parameter checks that name the parameter at
fault (:class:`GeneratorParamError`), the map size limit, block means and the target
draw."""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission._fields import show

#: total cells a generated map may have: 3000 x 3000, the largest map the planner-step
#: benchmark measures (its belief alone is 72 MB per vehicle)
MAX_CELLS = 9_000_000


class GeneratorParamError(ValueError):
    """A generator parameter (or ``generator`` / ``seed`` itself) that is not valid."""

    def __init__(self, param: str, reason: str) -> None:
        super().__init__(param, reason)
        self.param = param
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.param}: {self.reason}"


@dataclass(frozen=True, kw_only=True)
class Param:
    is_int: bool
    ok: Callable[[float], bool]
    expected: str


def check_value(name: str, spec: Param, value: Any) -> float | int:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if spec.is_int:
        good = number and isinstance(value, int) and spec.ok(value)
    else:
        good = number and math.isfinite(value) and spec.ok(value)
    if not good:
        raise GeneratorParamError(name, f"expected {spec.expected}, got {show(value)}")
    return int(value) if spec.is_int else float(value)


def check_seed(seed: Any) -> int:
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise GeneratorParamError("seed", f"expected a non-negative integer, got {show(seed)}")
    return seed


def check_params(
    generator: str, specs: Mapping[str, Param], params: Mapping[str, Any]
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
        out[name] = check_value(name, specs[name], value)
    return out


def block_mean(a: np.ndarray, block: int) -> np.ndarray:
    """Means over ``block`` x ``block`` cell blocks (partial blocks at the far edges)."""
    rows, cols = np.arange(0, a.shape[0], block), np.arange(0, a.shape[1], block)
    sums = np.add.reduceat(np.add.reduceat(a, rows, axis=0), cols, axis=1)
    heights = np.diff(np.append(rows, a.shape[0]))
    widths = np.diff(np.append(cols, a.shape[1]))
    return sums / np.outer(heights, widths)


def upsample(blocks: np.ndarray, block: int, shape: tuple[int, int]) -> np.ndarray:
    return np.repeat(np.repeat(blocks, block, axis=0), block, axis=1)[: shape[0], : shape[1]]


def sample_targets(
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
