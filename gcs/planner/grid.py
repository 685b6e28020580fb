"""The map grid: cell (i, j) covers x in [j*c, (j+1)*c), y in [i*c, (i+1)*c).

Rows index y (north), columns index x (east); the origin is the map's
lower-left corner. All positions are ENU metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Grid:
    """A rectangular grid of ``rows`` x ``cols`` square cells of side ``cell_m`` metres."""

    rows: int
    cols: int
    cell_m: float

    def __post_init__(self) -> None:
        if self.rows <= 0 or self.cols <= 0:
            raise ValueError(f"grid shape must be positive, got {self.rows}x{self.cols}")
        if not (self.cell_m > 0 and np.isfinite(self.cell_m)):
            raise ValueError(f"cell_m must be a positive finite number, got {self.cell_m}")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def width_m(self) -> float:
        return self.cols * self.cell_m

    @property
    def height_m(self) -> float:
        return self.rows * self.cell_m

    @cached_property
    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates ``(x, y)``, each of shape ``(rows, cols)``."""
        xs = (np.arange(self.cols) + 0.5) * self.cell_m
        ys = (np.arange(self.rows) + 0.5) * self.cell_m
        x, y = np.meshgrid(xs, ys)
        x.setflags(write=False)
        y.setflags(write=False)
        return x, y

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """The (row, col) of the cell holding point (x, y), clamped to the map."""
        j = int(np.clip(np.floor(x_m / self.cell_m), 0, self.cols - 1))
        i = int(np.clip(np.floor(y_m / self.cell_m), 0, self.rows - 1))
        return i, j

    def centre_of(self, i: int, j: int) -> np.ndarray:
        return np.array([(j + 0.5) * self.cell_m, (i + 0.5) * self.cell_m])

    def contains(self, x_m: float, y_m: float) -> bool:
        return 0.0 <= x_m < self.width_m and 0.0 <= y_m < self.height_m

    def clamp(self, p: np.ndarray) -> np.ndarray:
        """Clamp a point to the inside of the map (half a cell from the edge)."""
        lo = 0.5 * self.cell_m
        return np.array(
            [np.clip(p[0], lo, self.width_m - lo), np.clip(p[1], lo, self.height_m - lo)]
        )

    def square_slices(self, x_m: float, y_m: float, side_m: float) -> tuple[slice, slice]:
        """Row and column slices of the cells whose centres lie in the axis-aligned square
        of side ``side_m`` centred on (x, y): ``|cx - x| <= side/2`` and ``|cy - y| <= side/2``.
        """
        h = 0.5 * side_m
        c = self.cell_m
        # centre (j + 0.5) c in [x - h, x + h]  <=>  j in [(x - h)/c - 0.5, (x + h)/c - 0.5]
        # (math's floor and ceil: the same integers as numpy's, without numpy's per-call
        # cost; the simulator calls this several times per vehicle per tick)
        j0 = max(math.ceil((x_m - h) / c - 0.5), 0)
        j1 = min(math.floor((x_m + h) / c - 0.5) + 1, self.cols)
        i0 = max(math.ceil((y_m - h) / c - 0.5), 0)
        i1 = min(math.floor((y_m + h) / c - 0.5) + 1, self.rows)
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))
