"""Ray-based information gain (paper eq. 1).

From a point, ``n_rays`` rays split the circle uniformly. Each ray sums the
belief it crosses up to the map edge or the vehicle's Voronoi boundary,
whichever comes first; the gains are the ray sums normalised to sum to 1.

The Voronoi region is an intersection of half-planes (one per peer) with the
map rectangle, so where a ray leaves it is computed exactly, per ray, instead
of masking the belief: the belief pyramid below is then the same for every
region and every vehicle that shares the map.

Speed: a ray is sampled finely near its origin and ever more coarsely with
distance (the sample step grows by ``growth`` of the distance travelled, as in
a log-polar grid), and each sample reads a belief pyramid level whose cell
matches that step. A ray then costs O(log L) reads instead of O(L), and the
far, coarse part still carries the global picture the paper uses rays for.
Each sample adds ``belief x step / cell``: the sum is a line integral of the
belief density in cell units, which is what "the sum of the cells the ray
passes" is on a fine grid. Samples are computed in float32.
"""

from __future__ import annotations

import numpy as np

from gcs.planner.grid import Grid


def _block_sum(a: np.ndarray) -> np.ndarray:
    r, c = a.shape
    if r % 2 or c % 2:
        a = np.pad(a, ((0, r % 2), (0, c % 2)))
    return a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]


class HalfPlanes:
    """The region {x : normals @ x <= offsets}; empty arrays mean the whole map."""

    def __init__(self, normals: np.ndarray, offsets: np.ndarray):
        self.normals = np.asarray(normals, dtype=np.float64).reshape(-1, 2)
        self.offsets = np.asarray(offsets, dtype=np.float64).reshape(-1)

    @classmethod
    def voronoi(cls, own_xy_m: np.ndarray, peers_xy_m: list[np.ndarray]) -> HalfPlanes:
        """The Voronoi cell of ``own`` among ``peers``: |x - own| <= |x - peer| for all."""
        own = np.asarray(own_xy_m, dtype=np.float64)
        if not peers_xy_m:
            return cls(np.zeros((0, 2)), np.zeros(0))
        peers = np.asarray(peers_xy_m, dtype=np.float64).reshape(-1, 2)
        normals = peers - own
        offsets = 0.5 * ((peers**2).sum(axis=1) - (own**2).sum())
        return cls(normals, offsets)


class RayCaster:
    """Casts ``n_rays`` rays over one grid; reusable across calls and vehicles."""

    def __init__(self, grid: Grid, n_rays: int, *, fine_cells: float = 8.0, growth: float = 1 / 16):
        self.grid = grid
        self.n_rays = n_rays
        ang = 2.0 * np.pi * np.arange(n_rays) / n_rays
        self.directions = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        c = grid.cell_m
        dist, step = [], []
        s, length = 0.0, float(np.hypot(grid.width_m, grid.height_m))
        while s < length:
            h = max(0.5 * c, growth * s) if s > fine_cells * c else 0.5 * c
            dist.append(s + 0.5 * h)
            step.append(h)
            s += h
        weight = np.asarray(step) / c
        shapes = [grid.shape]
        while min(shapes[-1]) > 1:
            shapes.append(((shapes[-1][0] + 1) // 2, (shapes[-1][1] + 1) // 2))
        counts = [np.ones(grid.shape, dtype=np.float32)]
        while len(counts) < len(shapes):
            counts.append(_block_sum(counts[-1]))
        self._counts = counts
        self._inv_counts = [1.0 / k for k in counts]
        self._shapes = shapes
        level = np.floor(np.log2(np.maximum(weight * 2.0, 1.0))).astype(int)
        level = np.minimum(level, len(shapes) - 1)
        sizes = np.array([r * cc for r, cc in shapes])
        base = np.concatenate([[0], np.cumsum(sizes)[:-1]])[level]
        inv_cell = 1.0 / (c * 2.0**level)
        off = self.directions[:, None, :] * np.asarray(dist)[None, :, None]
        # per-sample constants, in the units of the sample's pyramid level
        self._dist = np.asarray(dist, dtype=np.float32)
        self._weight = weight.astype(np.float32)
        self._inv_cell = inv_cell.astype(np.float32)
        self._ox = (off[..., 0] * inv_cell).astype(np.float32)
        self._oy = (off[..., 1] * inv_cell).astype(np.float32)
        self._cols = np.array([cc for _, cc in shapes], dtype=np.int32)[level]
        self._base = base.astype(np.int32)
        # the map edge each ray runs into, per axis, and 1 / direction; an axis the
        # ray is parallel to gets an edge so far away that it never binds
        d = self.directions
        parallel = np.abs(d) <= 1e-12
        self._edge = np.where(parallel, 1e30, np.where(d > 0, [grid.width_m, grid.height_m], 0.0))
        self._inv_d = np.where(parallel, 1.0, 1.0 / np.where(parallel, 1.0, d))
        self._buffers: dict[int, tuple[np.ndarray, ...]] = {}

    @property
    def n_samples(self) -> int:
        return len(self._dist)

    def pyramid(self, values: np.ndarray) -> np.ndarray:
        """Flattened float32 pyramid of block means over in-map cells (level 0 first)."""
        return RayPyramid(self, values).flat

    def _coarsen(self, level: int, fine: np.ndarray, lo: tuple[int, int]) -> np.ndarray:
        """Block means at ``level`` from the level below's means ``fine`` starting at ``lo``."""
        counts = self._counts[level - 1]
        i, j = lo
        sums = _block_sum(fine * counts[i : i + fine.shape[0], j : j + fine.shape[1]])
        a, b = i // 2, j // 2
        return sums * self._inv_counts[level][a : a + sums.shape[0], b : b + sums.shape[1]]

    def exit_distance(self, points: np.ndarray, region: HalfPlanes | None) -> np.ndarray:
        """Distance (n_points, n_rays) from each point along each ray to the map edge or
        the region's boundary; 0 where the point is outside the region."""
        t = np.minimum(
            (self._edge[:, 0] - points[:, None, 0]) * self._inv_d[:, 0],
            (self._edge[:, 1] - points[:, None, 1]) * self._inv_d[:, 1],
        )
        if region is not None and len(region.offsets):
            slack = region.offsets[None, :] - points @ region.normals.T  # (P, K)
            rate = self.directions @ region.normals.T  # (R, K)
            with np.errstate(divide="ignore"):
                inv_rate = np.where(rate > 0, 1.0 / rate, np.inf)
            with np.errstate(invalid="ignore"):
                # slack < 0 (outside) gives -inf, 0 * inf (on the boundary) NaN: fmin skips it
                tk = slack[:, None, :] * inv_rate[None]
            t = np.fmin(t, np.fmin.reduce(tk, axis=2))
        return np.maximum(t, 0.0)

    def sums(
        self, pyramid: np.ndarray, points_xy_m: np.ndarray, region: HalfPlanes | None = None
    ) -> np.ndarray:
        """Raw ray sums, shape (n_points, n_rays), for points of shape (n_points, 2).

        Works in scratch buffers kept per number of points (the tree asks for the same
        few sizes at every step), so one caster must not be used by two threads at once.
        """
        pts = np.asarray(points_xy_m, dtype=np.float64).reshape(-1, 2)
        t_exit = self.exit_distance(pts, region).astype(np.float32)
        p32 = pts.astype(np.float32)
        flat, tmp, vals, w, inside = self._scratch(len(pts))
        # the float32 sample coordinates, truncated to int32 as they are cast
        np.add((p32[:, 0, None] * self._inv_cell)[:, None, :], self._ox, out=flat,
               casting="unsafe")
        np.add((p32[:, 1, None] * self._inv_cell)[:, None, :], self._oy, out=tmp,
               casting="unsafe")
        np.multiply(tmp, self._cols, out=tmp)
        flat += tmp
        flat += self._base
        np.take(pyramid, flat, mode="clip", out=vals)
        np.less(self._dist, t_exit[:, :, None], out=inside)
        np.multiply(inside, self._weight, out=w)  # the weight, 0 beyond the exit
        return np.einsum("prm,prm->pr", vals, w).astype(np.float64)

    def _scratch(self, n_points: int) -> tuple[np.ndarray, ...]:
        """(flat index, temporary, values, weights, inside) buffers of shape
        (n_points, n_rays, n_samples), allocated once per ``n_points``."""
        bufs = self._buffers.get(n_points)
        if bufs is None:
            shape = (n_points, *self._ox.shape)
            bufs = (np.empty(shape, np.int32), np.empty(shape, np.int32),
                    np.empty(shape, np.float32), np.empty(shape, np.float32),
                    np.empty(shape, bool))
            self._buffers[n_points] = bufs
        return bufs

    def gains(
        self, pyramid: np.ndarray, points_xy_m: np.ndarray, region: HalfPlanes | None = None
    ) -> np.ndarray:
        """Normalised gains (eq. 1), shape (n_points, n_rays); rows with no belief are 0."""
        s = self.sums(pyramid, points_xy_m, region)
        tot = s.sum(axis=1, keepdims=True)
        return np.divide(s, tot, out=np.zeros_like(s), where=tot > 0)


class RayPyramid:
    """The pyramid rays read, kept in step with a changing belief incrementally.

    :meth:`refresh` recomputes only the blocks above the changed rectangles;
    the result is bit-identical to a full rebuild.
    """

    def __init__(self, rays: RayCaster, values: np.ndarray):
        self.rays = rays
        sizes = [r * c for r, c in rays._shapes]
        self.flat = np.empty(sum(sizes), dtype=np.float32)
        self.levels, at = [], 0
        for (r, c), n in zip(rays._shapes, sizes, strict=True):
            self.levels.append(self.flat[at : at + n].reshape(r, c))
            at += n
        self.refresh(values, [(0, rays.grid.rows, 0, rays.grid.cols)])

    def refresh(self, values: np.ndarray, rects: list[tuple[int, int, int, int]]) -> None:
        for i0, i1, j0, j1 in merge_rects(rects):
            self.levels[0][i0:i1, j0:j1] = values[i0:i1, j0:j1]
            for lv in range(1, len(self.levels)):
                rows, cols = self.levels[lv - 1].shape
                i0, j0 = 2 * (i0 // 2), 2 * (j0 // 2)
                i1, j1 = min(i1 + i1 % 2, rows), min(j1 + j1 % 2, cols)
                fine = self.levels[lv - 1][i0:i1, j0:j1]
                i0, i1, j0, j1 = i0 // 2, (i1 + 1) // 2, j0 // 2, (j1 + 1) // 2
                self.levels[lv][i0:i1, j0:j1] = self.rays._coarsen(lv, fine, (2 * i0, 2 * j0))


def merge_rects(rects: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Greedily merge rectangles whose bounding box is at most twice their areas."""
    out: list[list[int]] = []
    for i0, i1, j0, j1 in rects:
        area = (i1 - i0) * (j1 - j0)
        for m in out:
            bi0, bi1, bj0, bj1 = min(m[0], i0), max(m[1], i1), min(m[2], j0), max(m[3], j1)
            if (bi1 - bi0) * (bj1 - bj0) <= 2 * (m[4] + area):
                m[:] = [bi0, bi1, bj0, bj1, (bi1 - bi0) * (bj1 - bj0)]
                break
        else:
            out.append([i0, i1, j0, j1, area])
    return [(m[0], m[1], m[2], m[3]) for m in out]


def select_directions(gains: np.ndarray, n_actions: int, mode: str) -> np.ndarray:
    """Indices (n_points, n_actions) of the rays to expand at each point.

    ``top``: the n_actions rays of highest gain, as the paper reads. ``peaks``:
    local maxima of the gain over angle first, best first, then the best of the
    remaining rays; neighbouring rays of one lobe would otherwise fill the tree
    with near-duplicate branches. Ties resolve to the lower ray index.
    """
    n = gains.shape[1]
    k = min(n_actions, n)
    score = gains.copy()
    if mode == "peaks":
        left, right = np.roll(gains, 1, axis=1), np.roll(gains, -1, axis=1)
        peak = (gains >= left) & (gains > right) & (gains > 0)
        score = score + peak * 2.0  # gains are <= 1, so every peak ranks first
    elif mode != "top":
        raise ValueError(f"unknown action selection {mode!r}")
    return np.argsort(-score, axis=1, kind="stable")[:, :k]
