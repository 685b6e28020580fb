"""A flown path held compactly: rows of float64 in one array that grows by doubling.

An agent records a (t, x, y) sample on every telemetry update, about 9 a second, for the
whole mission. As a list of tuples of Python floats that costs ~150 bytes a sample, so a
3-vehicle mission grew the ground's memory by ~15 MB per mission hour (the soak,
``benchmarks/soak.py``); here it costs 8 bytes a number, 24 a sample (~0.8 MB per vehicle
per mission hour), and the report, the journal and the metrics read the same values.

A :class:`Track` reads like the list it replaces (``len``, ``[-1]``, slices, iteration
give tuples of floats) and ``np.asarray(track)`` gives the rows without a copy per row.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np


class Track:
    __slots__ = ("_rows", "_n")

    def __init__(self, rows: Iterable[Iterable[float]] = (), cols: int = 3) -> None:
        self._rows = np.empty((16, cols), dtype=np.float64)
        self._n = 0
        for r in rows:
            self.append(tuple(r))

    def append(self, row: tuple[float, ...]) -> None:
        if self._n == len(self._rows):
            grown = np.empty((2 * len(self._rows), self._rows.shape[1]), dtype=np.float64)
            grown[: self._n] = self._rows
            self._rows = grown
        self._rows[self._n] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __bool__(self) -> bool:
        return self._n > 0

    def __getitem__(self, key: int | slice):
        if isinstance(key, slice):
            return [tuple(r) for r in self._rows[: self._n][key].tolist()]
        if not -self._n <= key < self._n:
            raise IndexError("track index out of range")
        return tuple(self._rows[key % self._n].tolist())

    def __iter__(self) -> Iterator[tuple[float, ...]]:
        return (tuple(r) for r in self._rows[: self._n].tolist())

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        a = self._rows[: self._n]
        return a.astype(dtype) if dtype is not None and dtype != a.dtype else a.copy()

    def __eq__(self, other: object) -> bool:
        try:
            return list(self) == [tuple(r) for r in other]  # type: ignore[union-attr]
        except TypeError:
            return NotImplemented

    def __repr__(self) -> str:
        return f"Track({self._n} rows)"
