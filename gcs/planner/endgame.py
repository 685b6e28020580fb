"""The endgame: cover what is left of the belief when it has turned diffuse.

The paper's tree is myopic by design (25 m of reach) and its global-maximum
fallback jumps across the map; once the dense areas are cleared, the remnants
are thin and scattered and the pair of them flies back and forth (the
behaviour the paper criticises, and what a literal reading does on rough
priors). Then a coverage pattern is better: this module lays lanes about S wide
over the cells of the vehicle's share of the map (its work band, see
:func:`work_slab`) that still hold belief, keeps only the lane segments that hold
some, and sweeps them one at a time end to end, the next chosen by belief per metre
flown with a rollout over the whole remaining tour (:func:`rollout_segment`), so
that the rest is covered with little overlap and little transit.

Lanes are global: lane k is cell rows ``[k n, (k + 1) n)`` across the map's
long axis for every vehicle (n = :func:`lane_cells`; 5 rows of 1 m for a 5 m
sensor), so neighbouring vehicles' lanes line up. A cell counts
as still holding belief when its value is above ``floor`` times the prior's
mean cell value (with pd = 1 searched cells are exactly 0; with pd < 1 the
floor decides when a cell has been looked at enough).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gcs.planner.grid import Grid


@dataclass(frozen=True, kw_only=True)
class Segment:
    """A stretch of one lane to sweep: its two ends (m) and the belief it holds."""

    a_xy_m: np.ndarray
    b_xy_m: np.ndarray
    mass: float


#: how far the vehicle may stray from a lane's middle and still look at all its cells
LANE_MARGIN_M = 0.5


def lane_cells(grid: Grid, side_m: float) -> int:
    """A lane's width in whole cells, flown along its middle: the most cell rows whose
    centres all lie in the footprint with ``LANE_MARGIN_M`` to spare (as on 1 m cells with
    a 5 m sensor: 5 rows, the outer centres 0.5 m inside), and never fewer than fit in the
    footprint whole (at least one). A 5 m sensor: 5 rows of 1 m, 3 of 2 m (6 m lanes:
    the footprint covers every centre within 2.5 m of its own), 2 of 3 m or 4 m.

    The lanes must be laid on these rows. Lanes placed every S metres over rows of
    another width (``round(S / c)`` rows: 4 m of 2 m cells centred every 5 m) left cells
    that were never looked at, so the lane stayed active and was flown again and again."""
    c = grid.cell_m
    spread = int(np.floor((side_m - 2.0 * LANE_MARGIN_M) / c + 1e-9)) + 1
    return max(1, int(np.floor(side_m / c + 1e-9)), spread)


def lane_segments(
    grid: Grid, field: np.ndarray, side_m: float, floor: float, *, along_x: bool | None = None
) -> list[Segment]:
    """Lane segments over the cells of ``field`` above ``floor`` (an absolute value); lanes
    run along x if ``along_x`` (default: along the map's long axis)."""
    if along_x is None:
        along_x = grid.width_m >= grid.height_m
    f = field if along_x else field.T
    c = grid.cell_m
    length_m = grid.width_m if along_x else grid.height_m
    across_m = grid.height_m if along_x else grid.width_m
    n = lane_cells(grid, side_m)
    active = f > floor
    out: list[Segment] = []
    for k in range(int(np.ceil(f.shape[0] / n))):
        rows = slice(k * n, (k + 1) * n)
        cols = np.flatnonzero(active[rows].any(axis=0))
        if len(cols) == 0:
            continue
        # the middle of the lane's rows (with 1 m cells and a 5 m sensor, (k + 0.5) S)
        centre = min((k + 0.5) * n * c, across_m - 0.5 * min(side_m, across_m))
        mass_by_col = np.where(active[rows], f[rows], 0.0).sum(axis=0)
        for j0, j1 in _runs(cols, gap=n):
            u0, u1 = _sweep_span(j0, j1, c, side_m, length_m)
            mass = float(mass_by_col[j0 : j1 + 1].sum())
            a, b = (np.array([u0, centre]), np.array([u1, centre]))
            if not along_x:
                a, b = a[::-1].copy(), b[::-1].copy()
            out.append(Segment(a_xy_m=a, b_xy_m=b, mass=mass))
    return out


def _runs(cols: np.ndarray, gap: int) -> list[tuple[int, int]]:
    """Runs of column indices, merging gaps of fewer than ``gap`` empty columns."""
    breaks = np.flatnonzero(np.diff(cols) > gap)
    starts = np.r_[cols[0], cols[breaks + 1]]
    ends = np.r_[cols[breaks], cols[-1]]
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _sweep_span(j0: int, j1: int, c: float, side_m: float, length_m: float):
    """Where along the lane the vehicle must fly so its footprint covers cells j0..j1."""
    half = 0.5 * side_m
    u0 = (j0 + 0.5) * c + half - 0.5 * c  # the first cell's centre just inside the square
    u1 = (j1 + 0.5) * c - half + 0.5 * c
    if u1 < u0:
        u0 = u1 = 0.5 * ((j0 + 0.5) * c + (j1 + 0.5) * c)
    lo, hi = 0.5 * min(side_m, length_m), length_m - 0.5 * min(side_m, length_m)
    return float(np.clip(u0, lo, hi)), float(np.clip(u1, lo, hi))


@dataclass(frozen=True, kw_only=True)
class Slab:
    """One vehicle's share of the remaining work: a band of whole lanes."""

    lines: np.ndarray  # bool per map column (split_x) or per row: the band's lines
    split_x: bool  # the band is a range of columns (else of rows)
    along_x: bool  # direction of the lanes inside it (the band's long side)
    has_work: bool  # whether any of the band's cells is active

    @property
    def mask(self) -> np.ndarray:
        """(rows, cols) cells of the band (built on demand: a full-map array)."""
        if self.split_x:
            return np.broadcast_to(self.lines[None, :], (self.shape[0], self.lines.size)).copy()
        return np.broadcast_to(self.lines[:, None], (self.lines.size, self.shape[1])).copy()

    shape: tuple[int, int] = (0, 0)  # the grid's


def work_slab(
    grid: Grid,
    active: np.ndarray,
    own_id: int,
    anchors_xy_m: Mapping[int, np.ndarray],
    side_m: float,
    *,
    per_line: np.ndarray | None = None,
) -> Slab:
    """Split the map across its long axis into one band per vehicle in ``anchors_xy_m``
    (own id included), each holding the same number of ``active`` cells, and return
    ``own_id``'s band.

    Bands are made of whole lane widths and handed out in the order of the vehicles'
    anchors along the split axis (ties: lowest id first). Anchors are the mission's start
    points, known to every vehicle before take-off, so every vehicle ranks the fleet the
    same way and the ranking does not flicker as vehicles move. Every vehicle computes
    the split from the belief it holds; the bands follow the work as it is done, so a
    vehicle that finishes early takes lanes from its neighbours' edges.

    ``per_line``: the number of active cells per column (if the map is split across
    x) or per row, when the caller keeps it; ``active`` is then not read.
    """
    split_x = grid.width_m >= grid.height_m
    axis = 0 if split_x else 1
    order = sorted(anchors_xy_m, key=lambda k: (float(anchors_xy_m[k][axis]), k))
    rank, n = order.index(own_id), len(order)
    width = lane_cells(grid, side_m)
    if per_line is None:
        per_line = active.sum(axis=0 if split_x else 1)
    per_line = np.asarray(per_line).astype(np.float64)
    n_units = int(np.ceil(per_line.size / width))
    work = np.add.reduceat(per_line, np.arange(0, per_line.size, width))
    total = float(work.sum())
    if total <= 0.0:
        owner = np.minimum((np.arange(n_units) + 0.5) * n // n_units, n - 1)
    else:
        mid = np.cumsum(work) - 0.5 * work
        owner = np.minimum(np.floor(mid / total * n), n - 1).astype(int)
    mine = np.repeat(owner == rank, width)[: per_line.size]
    band_m = mine.sum() * grid.cell_m
    other_m = grid.height_m if split_x else grid.width_m
    return Slab(lines=mine, split_x=split_x, along_x=(band_m >= other_m) == split_x,
                has_work=bool((per_line[mine] > 0).any()), shape=grid.shape)


def best_segment(
    segments: list[Segment], p_xy_m: np.ndarray, side_m: float,
    barred: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The segment to sweep next from ``p_xy_m``: (entry, exit, belief per metre flown),
    the rate being its mass / (transit to its nearer end + its length + S).

    ``barred`` (n, 2) bool: the ends that may not be entered by (see
    :func:`barred_entries`). Returns None if every end is barred."""
    ends = np.array([[s.a_xy_m, s.b_xy_m] for s in segments])  # (n, 2, 2)
    transit = np.linalg.norm(ends - np.asarray(p_xy_m, dtype=np.float64), axis=2)
    length = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1)[:, None]
    mass = np.array([s.mass for s in segments])[:, None]
    rate = _unbarred(mass / (transit + length + side_m), barred)
    k = int(np.argmax(rate))
    if not np.isfinite(rate.flat[k]):
        return None
    i, first = k // 2, k % 2
    return ends[i, first], ends[i, 1 - first], float(rate.flat[k])


def _unbarred(rate: np.ndarray, barred: np.ndarray | None) -> np.ndarray:
    return rate if barred is None else np.where(barred, -np.inf, rate)


def barred_entries(segments: list[Segment], p_xy_m: np.ndarray,
                   peers_xy_m: list[np.ndarray], side_m: float) -> np.ndarray | None:
    """(n, 2) bool: the segment ends (a, b) that :func:`peer_nearer` bars from
    ``p_xy_m``; None without peers (or segments)."""
    if not peers_xy_m or not segments:
        return None
    ends = np.array([[s.a_xy_m, s.b_xy_m] for s in segments])  # (n, 2, 2)
    return peer_nearer(ends, p_xy_m, peers_xy_m, side_m)


def peer_nearer(points_xy_m: np.ndarray, p_xy_m: np.ndarray,
                peers_xy_m: list[np.ndarray], side_m: float) -> np.ndarray:
    """Which ``points_xy_m`` (..., 2) a peer is nearer to than ``p_xy_m``, within one
    footprint side ``side_m`` (its footprint is on them or about to be).

    A vehicle must not be sent to such a point. Two vehicles sent to one point hold
    each other off for ever: the separation rule makes them circle it, neither gets
    within the route's arrival radius, and neither sweeps on (three UAVs circled one
    lane's entry for 5800 s of a 6000 s flight, seen with a variant of the lane
    direction rule). The nearest vehicle keeps the point, so one of them always may
    go."""
    pts = np.asarray(points_xy_m, dtype=np.float64)
    own = np.linalg.norm(pts - np.asarray(p_xy_m, dtype=np.float64), axis=-1)
    out = np.zeros(own.shape, dtype=bool)
    for q in peers_xy_m:
        d = np.linalg.norm(pts - np.asarray(q, dtype=np.float64), axis=-1)
        out |= (d < side_m) & (d < own)
    return out


def rollout_segment(
    segments: list[Segment], p_xy_m: np.ndarray, side_m: float, candidates: int,
    barred: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The segment to sweep next, like :func:`best_segment`, but chosen by rollout.

    Each of the ``candidates`` best first moves by rate (a segment and the end to enter
    it by) is followed by :func:`best_segment`'s greedy choice over the rest, to the
    last segment, and the first move whose tour has the least belief-weighted
    completion, the sum over segments of mass x metres flown until it is swept, wins.
    That sum is the expected distance to detection under the belief, which the rate
    (mass / metres) orders optimally when transits do not depend on the order (Smith's
    rule); with transits that do, the greedy rule is myopic: it takes a dense segment
    that leaves fragments to be fetched later from far away. The rollout's tour is
    never worse than the greedy one on this cost (the greedy first move is a
    candidate). Returns (entry, exit, rate of the chosen move); ``candidates`` < 2 is
    the greedy choice. ``barred`` as for :func:`best_segment` (first moves only: the
    completions are where this vehicle goes later, when the peers have moved on)."""
    if candidates < 2 or len(segments) < 2:
        return best_segment(segments, p_xy_m, side_m, barred)
    ends = np.array([[s.a_xy_m, s.b_xy_m] for s in segments])  # (n, 2, 2)
    mass = np.array([s.mass for s in segments])
    cost = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1) + side_m  # length + S
    transit = np.linalg.norm(ends - np.asarray(p_xy_m, dtype=np.float64), axis=2)
    rate = _unbarred(mass[:, None] / (transit + cost[:, None]), barred)
    moves = [m for m in np.argsort(-rate, axis=None, kind="stable")[:candidates].tolist()
             if np.isfinite(rate.flat[m])]
    if not moves:
        return None
    # the candidates' greedy completions run side by side, one segment per round: each
    # row does the sequence of operations a lone completion would, so the totals are
    # the same numbers (and the first least total wins, as one by one). Each round
    # measures from the k rows' ends to every end (k x n x 2): a table of every end to
    # every end would be n^2 (96 MB of temporaries for 1000 segments, a 1000x1000 map)
    k, n = len(moves), len(segments)
    ex, ey = ends[..., 0], ends[..., 1]  # (n, 2) each
    first_seg, first_end = np.divmod(np.asarray(moves), 2)
    rows = np.arange(k)
    left = np.ones((k, n), dtype=bool)
    left[rows, first_seg] = False
    at_seg, at_end = first_seg, 1 - first_end
    flown = transit[first_seg, first_end] + cost[first_seg]
    total = mass[first_seg] * flown
    for _ in range(n - 1):
        # metres to each end plus that segment's cost (k, n, 2), as np.linalg.norm sums
        dx = ex[None] - ex[at_seg, at_end][:, None, None]
        dy = ey[None] - ey[at_seg, at_end][:, None, None]
        c = np.sqrt(dx * dx + dy * dy) + cost[None, :, None]
        score = np.where(left[:, :, None], mass[None, :, None] / c, -np.inf)
        j = np.argmax(score.reshape(k, -1), axis=1)
        seg, end = np.divmod(j, 2)
        flown = flown + c[rows, seg, end]
        total = total + mass[seg] * flown
        left[rows, seg] = False
        at_seg, at_end = seg, 1 - end
    best_move = moves[int(np.argmin(total))]
    i, first = divmod(best_move, 2)
    return ends[i, first], ends[i, 1 - first], float(rate.flat[best_move])


def order_segments(
    segments: list[Segment], start_xy_m: np.ndarray, side_m: float = 0.0
) -> np.ndarray:
    """Corner points (k, 2) visiting every segment, each end to end, greedily by belief
    per metre flown: the next segment maximises mass / (transit + its length + S), so
    dense remnants come first and far thin ones last (``side_m`` = 0: nearest first)."""
    left = list(range(len(segments)))
    p = np.asarray(start_xy_m, dtype=np.float64)
    route: list[np.ndarray] = []
    while left:
        ends = np.array([[segments[i].a_xy_m, segments[i].b_xy_m] for i in left])
        d = np.linalg.norm(ends - p, axis=2)  # (n, 2)
        if side_m > 0:
            mass = np.array([segments[i].mass for i in left])[:, None]
            length = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1)[:, None]
            d = -mass / (d + length + side_m)
        k = int(np.argmin(d))
        i, first = left.pop(k // 2), k % 2
        seg = segments[i]
        a, b = (seg.a_xy_m, seg.b_xy_m) if first == 0 else (seg.b_xy_m, seg.a_xy_m)
        route += [a, b]
        p = b
    return np.asarray(route).reshape(-1, 2)



class ActiveCells:
    """The cells of a belief above ``floor`` and their counts per column and per row,
    kept in step with the belief from its changed rectangles (integer counts: exact),
    so that a step need not threshold the whole map."""

    def __init__(self, values: np.ndarray, floor: float):
        self.floor = floor
        self.active = values > floor
        self.per_col = self.active.sum(axis=0)
        self.per_row = self.active.sum(axis=1)

    @property
    def count(self) -> int:
        return int(self.per_col.sum())

    def update(self, values: np.ndarray, rects: list[tuple[int, int, int, int]]) -> None:
        for i0, i1, j0, j1 in rects:
            new = values[i0:i1, j0:j1] > self.floor
            old = self.active[i0:i1, j0:j1]
            self.per_col[j0:j1] += new.sum(axis=0) - old.sum(axis=0)
            self.per_row[i0:i1] += new.sum(axis=1) - old.sum(axis=1)
            old[...] = new
