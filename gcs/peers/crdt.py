"""Shared coverage and detections as a state-based CRDT.

A replica's state is a pair:

- ``values``: per grid cell, an upper bound on the remaining belief. Every look only
  lowers a cell, so the join is the cell-wise minimum. Cells start at a common ``base``
  (the mission's normalised prior, the same for every vehicle); only cells below it are
  ever sent.
- ``found``: target key -> its first detection ``(t_s, vehicle)``; the join keeps the
  earlier (ties: the lower vehicle id). Keys are never removed, so no target is counted
  twice, whatever the order, duplication or loss of messages.

Both joins are idempotent, commutative and associative, so replicas that have received
the same set of summaries, in any order and any number of times, are equal.

With ``pd < 1`` the minimum is conservative: two vehicles' independent looks at a cell
count as one (``(1 - pd) v``, not ``(1 - pd)^2 v``); nothing is ever over-cleared.

:class:`CoverageSync` is one vehicle's side: it publishes deltas (the cells it lowered
itself since its last delta, and its new detections) every ``coverage_period_s`` and a
full snapshot every ``snapshot_period_s``, which repairs whatever deltas were lost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planner.belief import Belief


@dataclass(frozen=True, kw_only=True)
class Detected:
    key: int
    vehicle: int
    t_s: float

    def precedes(self, other: Detected) -> bool:
        return (self.t_s, self.vehicle) < (other.t_s, other.vehicle)


@dataclass(frozen=True, kw_only=True)
class CoverageSummary:
    """A delta or a snapshot from ``vehicle``: cells (flat indices, ascending) with
    their remaining belief, and detections."""

    vehicle: int
    seq: int
    t_s: float
    snapshot: bool
    cells: np.ndarray
    values: np.ndarray
    found: tuple[Detected, ...] = ()


class Coverage:
    """One replica of the CRDT state."""

    def __init__(self, base: np.ndarray) -> None:
        self.values = np.asarray(base, dtype=np.float64).ravel().copy()
        #: the base's total belief (the base itself is not kept: a cell is below it exactly
        #: when it was ever lowered, since values only go down; one bool a cell, not 8 bytes)
        self.base_total = float(self.values.sum())
        self.lowered = np.zeros(self.values.size, dtype=bool)
        self.found: dict[int, Detected] = {}

    def lower(self, cells: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Join cell values in; returns the cells that went down."""
        cells = np.asarray(cells, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64)
        down = values < self.values[cells]
        idx = cells[down]
        self.values[idx] = values[down]
        self.lowered[idx] = True
        return idx

    def add_found(self, d: Detected) -> bool:
        """Join one detection in; True when it is a new key or an earlier detection."""
        cur = self.found.get(d.key)
        if cur is None or d.precedes(cur):
            self.found[d.key] = d
            return cur is None
        return False

    def merge(self, s: CoverageSummary) -> np.ndarray:
        """Join a summary in; returns the cells that went down."""
        for d in s.found:
            self.add_found(d)
        return self.lower(s.cells, s.values)

    def known_cells(self) -> np.ndarray:
        """The cells below the base (ascending)."""
        return np.flatnonzero(self.lowered)

    def same_state(self, other: Coverage) -> bool:
        return bool(np.array_equal(self.values, other.values)) and self.found == other.found


class CoverageSync:
    """One vehicle's replica, what it has announced, and when it publishes next."""

    def __init__(self, *, vehicle_id: int, base: np.ndarray, coverage_period_s: float,
                 snapshot_period_s: float) -> None:
        self.vehicle_id = vehicle_id
        self.replica = Coverage(base)
        self._sent = self.replica.values.copy()
        self._new_found: list[Detected] = []
        self.period_s = coverage_period_s
        self.snapshot_period_s = snapshot_period_s
        self._next_s = 0.0
        self._next_snapshot_s = snapshot_period_s
        self.seq = 0
        self.merged = 0
        #: summaries refused by incoming(): cells off the grid, or belief that is not
        #: finite or not in [0, 1] (the codec refuses those too, given the grid's size)
        self.refused = 0

    def record_found(self, key: int, t_s: float) -> bool:
        """This vehicle detected ``key``; False if the team already knew it."""
        d = Detected(key=key, vehicle=self.vehicle_id, t_s=t_s)
        new = self.replica.add_found(d)
        if new:
            self._new_found.append(d)
        return new

    def outgoing(self, now_s: float, belief: Belief) -> CoverageSummary | None:
        """The summary to publish now, if one is due."""
        if now_s < self._next_s - 1e-9:
            return None
        self._next_s = now_s + self.period_s
        own = belief.values.reshape(-1)
        self.replica.lower(np.arange(own.size), own)
        snapshot = now_s >= self._next_snapshot_s - 1e-9
        if snapshot:
            self._next_snapshot_s = now_s + self.snapshot_period_s
            cells = self.replica.known_cells()
            found = tuple(self.replica.found[k] for k in sorted(self.replica.found))
        else:
            cells = np.flatnonzero(self.replica.values < self._sent)
            found = tuple(self._new_found)
            if len(cells) == 0 and not found:
                return None
        self._sent[cells] = self.replica.values[cells]
        self._new_found = []
        self.seq += 1
        return CoverageSummary(vehicle=self.vehicle_id, seq=self.seq, t_s=now_s,
                               snapshot=snapshot, cells=cells,
                               values=self.replica.values[cells].copy(), found=found)

    def incoming(self, s: CoverageSummary, belief: Belief) -> float:
        """Merge a peer's summary into the replica and the belief; the mass removed."""
        if s.vehicle == self.vehicle_id:
            return 0.0
        cells, values = np.asarray(s.cells), np.asarray(s.values, dtype=np.float64)
        n = self.replica.values.size
        ok = (cells.shape == values.shape and cells.ndim == 1
              and (len(cells) == 0 or (cells.min() >= 0 and cells.max() < n))
              and bool(np.isfinite(values).all()) and not (values < 0).any()
              and not (values > 1).any())
        if not ok:
            self.refused += 1
            return 0.0
        self.merged += 1
        self.replica.merge(s)
        # what a peer told us is not ours to repeat in deltas (snapshots relay it)
        np.minimum.at(self._sent, s.cells, s.values)
        return belief.lower(s.cells, self.replica.values[s.cells])
