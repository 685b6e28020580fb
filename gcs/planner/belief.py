"""The belief map and the found-once record.

The belief is the intensity of the (unknown) target process, normalised so the
prior sums to 1. A look with detection probability ``pd`` that does not detect
a target thins that intensity to ``(1 - pd)`` of its value: this is the exact
Bayesian update for a Poisson target process, and with the paper's ``pd = 1``
an observed cell simply drops to zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcs.planner.grid import Grid


class Belief:
    """Remaining belief over a grid; mutated only through :meth:`observe`."""

    def __init__(self, grid: Grid, prior: np.ndarray, *, detection_probability: float = 1.0):
        prior = np.asarray(prior, dtype=np.float64)
        if prior.shape != grid.shape:
            raise ValueError(f"prior shape {prior.shape} does not match grid {grid.shape}")
        total = float(prior.sum())
        if not (np.isfinite(total) and total > 0) or (prior < 0).any():
            raise ValueError("prior must be finite, non-negative and not all zero")
        if not 0.0 < detection_probability <= 1.0:
            raise ValueError(
                f"detection_probability must be in (0, 1], got {detection_probability}"
            )
        self.grid = grid
        self.pd = float(detection_probability)
        self.values = prior / total
        self.observed = np.zeros(grid.shape, dtype=bool)
        #: cell rectangles (i0, i1, j0, j1) changed since the last take_dirty()
        self._dirty: list[tuple[int, int, int, int]] = []
        self._removed = 0.0

    def footprint(self, x_m: float, y_m: float, side_m: float) -> tuple[slice, slice]:
        """Cells whose centres lie in the square footprint of side ``side_m`` at (x, y)."""
        return self.grid.square_slices(x_m, y_m, side_m)

    def observe(self, x_m: float, y_m: float, side_m: float) -> float:
        """Apply one look of the square sensor centred on (x, y). Returns the mass removed."""
        rows, cols = self.footprint(x_m, y_m, side_m)
        block = self.values[rows, cols]
        before = float(block.sum())
        if self.pd >= 1.0:
            block[...] = 0.0
        else:
            block *= 1.0 - self.pd
        self.observed[rows, cols] = True
        removed = before - float(block.sum())
        if removed > 0.0:
            self._removed += removed
            self._dirty.append((rows.start, rows.stop, cols.start, cols.stop))
        return removed

    def lower(self, cells: np.ndarray, values: np.ndarray) -> float:
        """Lower the belief to ``values`` at the flat cell indices ``cells`` wherever it is
        higher (a peer's coverage heard second-hand); returns the mass removed. Keeps the
        running total and the dirty rectangles (read by the ray caches) right."""
        flat = self.values.reshape(-1)
        cells = np.asarray(cells, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64)
        down = values < flat[cells]
        if not down.any():
            return 0.0
        idx = cells[down]
        removed = float((flat[idx] - values[down]).sum())
        flat[idx] = values[down]
        self.observed.reshape(-1)[idx] = True
        rows, cols = np.divmod(idx, self.values.shape[1])
        self._removed += removed
        self._dirty.append((int(rows.min()), int(rows.max()) + 1,
                            int(cols.min()), int(cols.max()) + 1))
        return removed

    def restore(self, values: np.ndarray, observed: np.ndarray | None = None) -> None:
        """Set the belief to ``values`` (a snapshot of :attr:`values`, from a journal):
        exactly those values, the running total recomputed, the whole map dirty."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != self.values.shape:
            raise ValueError(f"snapshot shape {values.shape} does not match the belief "
                             f"{self.values.shape}")
        self.values[...] = values  # in place: whoever holds the array sees the snapshot
        if observed is not None:
            self.observed[...] = np.asarray(observed, dtype=bool).reshape(self.values.shape)
        self._removed = 1.0 - float(self.values.sum())
        self._dirty = [(0, self.values.shape[0], 0, self.values.shape[1])]

    def mass(self, mask: np.ndarray | None = None) -> float:
        """Belief left, in the whole map or within ``mask`` (a full sum)."""
        return float(self.values.sum() if mask is None else self.values[mask].sum())

    @property
    def remaining(self) -> float:
        """Belief left in the whole map, kept up to date in O(1) per look."""
        return max(0.0, 1.0 - self._removed)

    def take_dirty(self) -> list[tuple[int, int, int, int]]:
        """The rectangles changed since the last call (for caches such as ray pyramids)."""
        out, self._dirty = self._dirty, []
        return out

    def take_patch(self) -> BeliefPatch:
        """What changed since the last :meth:`take_dirty` or :meth:`take_patch`, with the
        current values and observed flags of each changed rectangle (the rectangles'
        bounding box when that is smaller than their sum), for a replica elsewhere."""
        rects = self.take_dirty()
        if rects:
            i0, i1 = min(r[0] for r in rects), max(r[1] for r in rects)
            j0, j1 = min(r[2] for r in rects), max(r[3] for r in rects)
            if (i1 - i0) * (j1 - j0) <= sum((r[1] - r[0]) * (r[3] - r[2]) for r in rects):
                rects = [(i0, i1, j0, j1)]
        blocks = [(r, self.values[r[0]:r[1], r[2]:r[3]].copy(),
                   self.observed[r[0]:r[1], r[2]:r[3]].copy()) for r in rects]
        return BeliefPatch(blocks=blocks, removed=self._removed)

    def apply_patch(self, patch: BeliefPatch) -> None:
        """Make this replica equal to the belief :meth:`take_patch` was taken from (the
        rectangles become dirty here, for this replica's caches)."""
        for (i0, i1, j0, j1), values, observed in patch.blocks:
            self.values[i0:i1, j0:j1] = values
            self.observed[i0:i1, j0:j1] = observed
            self._dirty.append((i0, i1, j0, j1))
        self._removed = patch.removed


@dataclass(frozen=True, kw_only=True)
class BeliefPatch:
    """Changed rectangles (i0, i1, j0, j1) with their values and observed flags, and the
    belief's running total of mass removed (see :meth:`Belief.take_patch`)."""

    blocks: list[tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]]
    removed: float


@dataclass(frozen=True, kw_only=True)
class Detection:
    """One target found: which, by whom, when, and how far that vehicle had flown
    (``None`` for a peer's detection heard over the bus: its path is not known here)."""

    target: int
    vehicle: int
    t_s: float
    path_length_m: float | None


@dataclass
class FoundTargets:
    """Targets found so far; each is recorded once, at its first detection."""

    detections: list[Detection] = field(default_factory=list)
    _seen: set[int] = field(default_factory=set)

    def record(self, target: int, vehicle: int, t_s: float,
               path_length_m: float | None) -> bool:
        """Record a detection; returns False (and records nothing) if already found."""
        if target in self._seen:
            return False
        self._seen.add(target)
        self.detections.append(
            Detection(target=target, vehicle=vehicle, t_s=t_s, path_length_m=path_length_m)
        )
        return True

    def __len__(self) -> int:
        return len(self._seen)

    def __contains__(self, target: object) -> bool:
        return target in self._seen


def targets_in_footprint(
    grid: Grid, targets_xy_m: np.ndarray, x_m: float, y_m: float, side_m: float
) -> np.ndarray:
    """Indices of the targets the square sensor at (x, y) sees.

    The sensor sees exactly the cells the belief update clears (cell centre in
    the square), so a cleared cell can never hide a target: with pd = 1 the
    belief and the detections agree. The cost is that the footprint's edge is
    resolved to one cell (half a cell of error at each side).
    """
    if len(targets_xy_m) == 0:
        return np.zeros(0, dtype=np.int64)
    rows, cols = grid.square_slices(x_m, y_m, side_m)
    c = grid.cell_m
    j = np.floor(targets_xy_m[:, 0] / c)
    i = np.floor(targets_xy_m[:, 1] / c)
    inside = (j >= cols.start) & (j < cols.stop) & (i >= rows.start) & (i < rows.stop)
    return np.flatnonzero(inside)
