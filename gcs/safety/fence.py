"""The geofence: a simple polygon in scene ENU metres, kept ``margin_m`` inside.

The allowed set is every point of the polygon at least ``margin_m`` from its boundary
(the polygon eroded by a disc). Its boundary is made of the edges moved ``margin_m``
inwards and, at concave (reflex) vertices, arcs of radius ``margin_m``. A point outside
the allowed set is moved to the nearest allowed point, found exactly among three kinds of
candidates: its projection on every inward-moved edge, its projection on every reflex
vertex's circle, and the corners where those pieces meet (precomputed). The nearest
candidate that is itself allowed is the answer: the nearest allowed point is either a
corner or the local (so the global) minimum of the distance along one piece.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: a point this close to the margin counts as inside (floating-point noise is no breach)
TOL_M = 1e-6
#: polygons up to this many edges check one point in plain Python floats
SCALAR_MAX_EDGES = 64


class PolygonError(ValueError):
    """A polygon that cannot be a geofence; the text says why (one line)."""


def _cross(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    return u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]


def _segments_touch(a, b, c, d) -> bool:
    """Do the closed segments ab and cd share a point?"""
    def orient(p, q, r) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on(p, q, r) -> bool:  # r on segment pq, given collinear
        return (min(p[0], q[0]) - 1e-12 <= r[0] <= max(p[0], q[0]) + 1e-12
                and min(p[1], q[1]) - 1e-12 <= r[1] <= max(p[1], q[1]) + 1e-12)

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if (o1 > 0) != (o2 > 0) and (o3 > 0) != (o4 > 0) and 0 not in (o1, o2, o3, o4):
        return True
    return ((o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d))
            or (o3 == 0 and on(c, d, a)) or (o4 == 0 and on(c, d, b)))


def check_polygon(vertices: Sequence[Sequence[float]]) -> np.ndarray:
    """The polygon's vertices as an (n, 2) counter-clockwise array, or PolygonError.

    A simple polygon: at least 3 distinct vertices, finite, no edge crossing or
    touching another except its two neighbours at their shared vertex, and an area. A
    last vertex equal to the first (a closed ring) is dropped.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise PolygonError("expected a list of [x_m, y_m] vertices")
    if not np.isfinite(v).all():
        raise PolygonError("expected finite coordinates")
    if len(v) > 3 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    n = len(v)
    if n < 3:
        raise PolygonError(f"expected at least 3 vertices, got {n}")
    nxt = np.roll(v, -1, axis=0)
    if (np.hypot(*(nxt - v).T) <= 1e-9).any():
        raise PolygonError("expected distinct consecutive vertices (an edge has zero length)")
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex; checked for folding below
            if _segments_touch(v[i], nxt[i], v[j], nxt[j]):
                raise PolygonError(f"expected a simple polygon, but edge {i} "
                                   f"(vertex {i} to {(i + 1) % n}) meets edge {j} "
                                   f"(vertex {j} to {(j + 1) % n})")
    for i in range(n):  # an edge that doubles back along its neighbour
        e1, e2 = nxt[i] - v[i], nxt[(i + 1) % n] - nxt[i]
        if abs(float(_cross(e1, e2))) <= 1e-12 * float(np.dot(e1, e1) + np.dot(e2, e2)) \
                and float(np.dot(e1, e2)) < 0:
            raise PolygonError(f"expected a simple polygon, but it doubles back at vertex "
                               f"{(i + 1) % n}")
    area2 = float(np.sum(_cross(v, nxt)))
    if abs(area2) <= 1e-9:
        raise PolygonError("expected a polygon with an area")
    return v if area2 > 0 else v[::-1].copy()


@dataclass(frozen=True, eq=False)
class Fence:
    """A geofence polygon (counter-clockwise vertices, scene ENU metres) and the margin
    setpoints keep inside it. Build it with :meth:`polygon` or :meth:`rectangle`."""

    vertices: np.ndarray
    margin_m: float
    _a: np.ndarray = field(repr=False)
    _ab: np.ndarray = field(repr=False)
    _ab2: np.ndarray = field(repr=False)
    _normal_in: np.ndarray = field(repr=False)
    _reflex: np.ndarray = field(repr=False)
    _corners: np.ndarray = field(repr=False)
    #: the edges as Python floats (ax, ay, abx, aby, ab2, bx, by), for one-point checks:
    #: every setpoint is checked, and numpy's per-call cost on 2-vectors was ~20x this
    _edges: tuple = field(repr=False, default=())

    @classmethod
    def polygon(cls, vertices: Sequence[Sequence[float]], margin_m: float) -> Fence:
        """PolygonError if the polygon is not simple or has no point ``margin_m`` inside."""
        if not (np.isfinite(margin_m) and margin_m >= 0):
            raise PolygonError(f"expected a margin >= 0 m, got {margin_m}")
        v = check_polygon(vertices)
        a = v
        ab = np.roll(v, -1, axis=0) - v
        ab2 = np.einsum("ij,ij->i", ab, ab)
        normal_in = np.stack([-ab[:, 1], ab[:, 0]], axis=1) / np.sqrt(ab2)[:, None]
        prev = v - np.roll(v, 1, axis=0)
        reflex = _cross(prev, ab) < 0  # a right turn on a counter-clockwise walk
        fence = cls(vertices=v, margin_m=float(margin_m), _a=a, _ab=ab, _ab2=ab2,
                    _normal_in=normal_in, _reflex=reflex, _corners=np.zeros((0, 2)))
        corners = fence._find_corners()
        if len(corners) == 0:
            raise PolygonError(f"expected a polygon with room {margin_m:g} m inside its "
                               "edges (the fence margin), but it is too narrow")
        object.__setattr__(fence, "_corners", corners)
        if len(v) <= SCALAR_MAX_EDGES:
            object.__setattr__(fence, "_edges", tuple(
                (float(p[0]), float(p[1]), float(d[0]), float(d[1]), float(d2),
                 float(p[0] + d[0]), float(p[1] + d[1])) for p, d, d2 in zip(a, ab, ab2,
                                                                              strict=True)))
        return fence

    @classmethod
    def rectangle(cls, width_m: float, height_m: float, margin_m: float) -> Fence:
        """The map ``[0, width] x [0, height]``; a map narrower than twice the margin keeps
        its centre line (the margin shrinks to half its width or height)."""
        margin = min(margin_m, 0.5 * width_m, 0.5 * height_m)
        return cls.polygon([(0.0, 0.0), (width_m, 0.0), (width_m, height_m), (0.0, height_m)],
                           margin)

    # ----- queries ---------------------------------------------------------------------
    def _nearest_on_edges(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For points x (m, 2): the nearest point on every edge (m, n, 2) and its distance."""
        rel = x[:, None, :] - self._a[None, :, :]
        t = np.clip(np.einsum("mnk,nk->mn", rel, self._ab) / self._ab2, 0.0, 1.0)
        foot = self._a[None, :, :] + t[:, :, None] * self._ab[None, :, :]
        return foot, np.hypot(*(x[:, None, :] - foot).transpose(2, 0, 1))

    def _inside_polygon(self, x: np.ndarray) -> np.ndarray:
        """Even-odd rule for points x (m, 2); boundary points may go either way (they are
        never allowed with a margin, and the margin test settles them with none)."""
        a, b = self._a, self._a + self._ab
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        px, py = x[:, 0:1], x[:, 1:2]
        crosses = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + (py - ay) * (bx - ax) / (by - ay)
        return np.sum(crosses & (px < x_at), axis=1) % 2 == 1

    def _allowed_xy(self, px: float, py: float) -> bool:
        """:meth:`_allowed` for one point, in Python floats (same formulas, same order)."""
        dmin, inside = math.inf, False
        for ax, ay, abx, aby, ab2, bx, by in self._edges:
            t = min(max(((px - ax) * abx + (py - ay) * aby) / ab2, 0.0), 1.0)
            d = math.hypot(px - (ax + t * abx), py - (ay + t * aby))
            dmin = min(dmin, d)
            if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
                inside = not inside
        return dmin >= self.margin_m - TOL_M and (inside or dmin <= TOL_M)

    def _allowed(self, x: np.ndarray) -> np.ndarray:
        _, d = self._nearest_on_edges(x)
        dmin = d.min(axis=1)
        on_boundary = dmin <= TOL_M
        return (dmin >= self.margin_m - TOL_M) & (self._inside_polygon(x) | on_boundary)

    def contains_many(self, x: np.ndarray) -> np.ndarray:
        """Which of the points (m, 2) lie inside the polygon (closed; margin ignored)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(x), dtype=bool)
        for k in range(0, len(x), 4096):  # bounded memory for big maps
            part = x[k:k + 4096]
            _, d = self._nearest_on_edges(part)
            out[k:k + 4096] = self._inside_polygon(part) | (d.min(axis=1) <= TOL_M)
        return out

    def allows(self, p_xy_m: np.ndarray) -> bool:
        """Is the point inside the polygon and at least the margin from its edges?"""
        x = np.asarray(p_xy_m, dtype=np.float64).reshape(2)
        if self._edges:
            return self._allowed_xy(float(x[0]), float(x[1]))
        return bool(self._allowed(x[None, :])[0])

    def project(self, p_xy_m: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The nearest allowed point, and the outward normals of the limits it touches
        (empty when the point was already allowed: it is then returned unchanged)."""
        x = np.asarray(p_xy_m, dtype=np.float64).reshape(2)
        if self.allows(x):
            return x, []
        cand = [self._corners]
        m = self.margin_m
        off_a = self._a + m * self._normal_in
        t = np.clip(np.einsum("nk,nk->n", x - off_a, self._ab) / self._ab2, 0.0, 1.0)
        cand.append(off_a + t[:, None] * self._ab)
        vx = self.vertices[self._reflex]
        if len(vx):
            rel = x - vx
            r = np.hypot(rel[:, 0], rel[:, 1])
            ok = r > 1e-12
            cand.append(vx[ok] + m * rel[ok] / r[ok, None])
        c = np.concatenate(cand)
        c = c[self._allowed(c)]
        if len(c) == 0:  # cannot happen for a fence that was built; never return outside
            c = self._corners
        q = c[int(np.argmin(np.hypot(*(c - x).T)))]
        return q, self._outward_normals(q)

    def _outward_normals(self, q: np.ndarray) -> list[np.ndarray]:
        """Directions out of the allowed set at an allowed boundary point q."""
        foot, d = self._nearest_on_edges(q[None, :])
        out = []
        for k in np.flatnonzero(d[0] <= self.margin_m + TOL_M):
            if d[0, k] > 1e-9:
                out.append((foot[0, k] - q) / d[0, k])
            else:
                out.append(-self._normal_in[k])
        return out

    # ----- the corners of the allowed set ----------------------------------------------
    def _find_corners(self) -> np.ndarray:
        m = self.margin_m
        segs = [(a + m * nrm, a + ab + m * nrm)
                for a, ab, nrm in zip(self._a, self._ab, self._normal_in, strict=True)]
        circles = list(self.vertices[self._reflex]) if m > 0 else []
        pts: list[np.ndarray] = []
        for i in range(len(segs)):
            for j in range(i + 1, len(segs)):
                pts += _seg_seg(*segs[i], *segs[j])
            for c in circles:
                pts += _seg_circle(*segs[i], c, m)
        for i in range(len(circles)):
            for j in range(i + 1, len(circles)):
                pts += _circle_circle(circles[i], circles[j], m)
        pts += [s[0] for s in segs]  # with no margin the corners are the vertices
        if not pts:
            return np.zeros((0, 2))
        c = np.array(pts)
        return c[self._allowed(c)]


def _seg_seg(p, p2, q, q2) -> list[np.ndarray]:
    r, s = p2 - p, q2 - q
    den = float(_cross(r, s))
    if abs(den) <= 1e-12 * (1.0 + float(np.dot(r, r) + np.dot(s, s))):
        return []
    t = float(_cross(q - p, s)) / den
    u = float(_cross(q - p, r)) / den
    if -1e-9 <= t <= 1 + 1e-9 and -1e-9 <= u <= 1 + 1e-9:
        return [p + t * r]
    return []


def _seg_circle(p, p2, c, radius) -> list[np.ndarray]:
    d = p2 - p
    f = p - c
    a, b, cc = float(np.dot(d, d)), 2.0 * float(np.dot(f, d)), float(np.dot(f, f)) - radius**2
    disc = b * b - 4 * a * cc
    if disc < 0:
        return []
    root = np.sqrt(disc)
    return [p + t * d for t in ((-b - root) / (2 * a), (-b + root) / (2 * a))
            if -1e-9 <= t <= 1 + 1e-9]


def _circle_circle(c1, c2, radius) -> list[np.ndarray]:
    d = c2 - c1
    dist = float(np.hypot(*d))
    if dist <= 1e-12 or dist > 2 * radius:
        return []
    mid = c1 + 0.5 * d
    h = np.sqrt(max(radius**2 - (0.5 * dist) ** 2, 0.0))
    perp = np.array([-d[1], d[0]]) / dist
    return [mid + h * perp, mid - h * perp]
