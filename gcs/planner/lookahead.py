"""The lookahead tree (paper eqs. 2-4), solved by dynamic programming.

From the vehicle's state the tree expands ``depth`` levels; at each node the
``n_actions`` directions of highest ray gain (from that node's position) are
the actions. An action is uniformly accelerated motion over ``step_s`` from
the node's velocity V to V_s = Vmax (cos S, sin S), ending at
P + (V + V_s) / 2 * T (eq. 3, with the step time written out). Its reward is
the belief swept by the square footprint along that motion; a cell counts at
most once per branch. The value of a branch is sum_d gamma^d r_d; backward
induction over the (regular) tree gives the best sequence, whose end point is
the local goal P_L.

All nodes of one level are handled at once: footprints are rasterised into a
local window around the vehicle (big enough for the whole tree) as the union
of the sensor squares at samples along each motion, and each branch carries
the mask of cells it has already swept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.planner.grid import Grid
from gcs.planner.rays import HalfPlanes, RayCaster, select_directions


@dataclass(frozen=True, kw_only=True)
class TreeParams:
    depth: int
    n_actions: int
    step_s: float
    vmax_mps: float
    sensor_side_m: float
    discount: float
    action_selection: str = "peaks"


@dataclass(frozen=True, kw_only=True)
class TreeResult:
    """The best branch: its discounted gain, its way points and ray indices."""

    gain: float
    waypoints_xy_m: np.ndarray  # (depth, 2): node end points along the best branch
    directions: np.ndarray  # (depth,) ray indices
    nodes_expanded: int

    @property
    def goal_xy_m(self) -> np.ndarray:
        return self.waypoints_xy_m[-1]


RegionTest = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: the most cells one level of the tree may sweep at once (edges x window cells, see
#: level_cells): about 1 GB at the peak of expand_tree. The paper's settings on 1 m
#: cells need 8.7e5; Vmax 20 m/s, 6.3e7 (5 s a step on this 2-core machine).
MAX_LEVEL_CELLS = 1e8


def level_cells(*, depth: int, n_actions: int, step_s: float, vmax_mps: float,
                sensor_side_m: float, cell_m: float) -> float:
    """Cells the tree's deepest level sweeps at once: ``n_actions ** depth`` edges, each
    with a mask over the window :func:`expand_tree` lays out (side 2 r + 1 cells, r the
    reach ``depth x step_s x vmax_mps`` plus half a footprint, in cells, plus 2). A float
    (inf when absurd inputs overflow); compare with :data:`MAX_LEVEL_CELLS`."""
    with np.errstate(over="ignore"):
        reach = np.float64(depth) * step_s * vmax_mps + 0.5 * sensor_side_m
        side = 2.0 * (reach / cell_m + 2.0) + 1.0
        return float(np.float64(n_actions) ** depth * side * side)


class _Window:
    """A square window of cells around the tree's root, padded with zeros.

    Its values are the belief where ``in_region`` (a test on cell-centre
    coordinates) holds, so only the window's cells are ever tested.
    """

    def __init__(
        self, grid: Grid, root: np.ndarray, radius_m: float, values: np.ndarray,
        in_region: RegionTest | None,
    ):
        c = grid.cell_m
        r = int(np.ceil(radius_m / c)) + 1
        ci, cj = grid.cell_of(root[0], root[1])
        self.i0, self.j0, self.n = ci - r, cj - r, 2 * r + 1
        self.values = np.zeros((self.n, self.n))
        a0, b0 = max(self.i0, 0), max(self.j0, 0)
        a1, b1 = min(self.i0 + self.n, grid.rows), min(self.j0 + self.n, grid.cols)
        if a1 > a0 and b1 > b0:
            block = values[a0:a1, b0:b1]
            if in_region is not None:
                x, y = np.meshgrid((np.arange(b0, b1) + 0.5) * c, (np.arange(a0, a1) + 0.5) * c)
                block = np.where(in_region(x, y), block, 0.0)
            self.values[a0 - self.i0 : a1 - self.i0, b0 - self.j0 : b1 - self.j0] = block
        self.cell_m = c

    def edge_boxes(self, samples: np.ndarray, side_m: float, box: int) -> _Boxes:
        """The union of the footprint squares at samples (E, m, 2) of each edge, clipped
        to the window, as a ``box`` x ``box`` mask and the box's corner in window cells
        (``box`` must hold an edge's squares; the corner is kept inside the window)."""
        c, h, top = self.cell_m, 0.5 * side_m, self.n - 1
        j_lo = np.maximum(np.ceil((samples[..., 0] - h) / c - 0.5) - self.j0, 0)
        j_hi = np.minimum(np.floor((samples[..., 0] + h) / c - 0.5) - self.j0, top)
        i_lo = np.maximum(np.ceil((samples[..., 1] - h) / c - 0.5) - self.i0, 0)
        i_hi = np.minimum(np.floor((samples[..., 1] + h) / c - 0.5) - self.i0, top)
        oi = np.minimum(i_lo.min(axis=1), self.n - box).astype(np.int64)
        oj = np.minimum(j_lo.min(axis=1), self.n - box).astype(np.int64)
        idx = np.arange(box)
        rows = (idx >= (i_lo - oi[:, None])[..., None]) & (idx <= (i_hi - oi[:, None])[..., None])
        cols = (idx >= (j_lo - oj[:, None])[..., None]) & (idx <= (j_hi - oj[:, None])[..., None])
        mask = (rows[:, :, :, None] & cols[:, :, None, :]).any(axis=1)
        return _Boxes(oi=oi, oj=oj, mask=mask)


@dataclass(frozen=True)
class _Boxes:
    """Per edge: the corner (oi, oj) of its box in window cells and its swept mask."""

    oi: np.ndarray  # (E,)
    oj: np.ndarray  # (E,)
    mask: np.ndarray  # (E, box, box) bool

    def index(self) -> tuple[np.ndarray, np.ndarray]:
        """Window row and column indices of every box cell, (E, box, 1) and (E, 1, box)."""
        idx = np.arange(self.mask.shape[1])
        return (self.oi[:, None] + idx)[:, :, None], (self.oj[:, None] + idx)[:, None, :]


def _motion_samples(p: np.ndarray, v: np.ndarray, vs: np.ndarray, t_s: float, m: int) -> np.ndarray:
    """Positions (E, m, 2) along uniformly accelerated motion from (p, v) to velocity vs."""
    t = np.linspace(t_s / m, t_s, m)[None, :, None]
    acc = (vs - v) / t_s
    return p[:, None, :] + v[:, None, :] * t + 0.5 * acc[:, None, :] * t**2


def expand_tree(
    grid: Grid,
    values: np.ndarray,
    rays: RayCaster,
    pyramid: np.ndarray,
    root_xy_m: np.ndarray,
    root_v_mps: np.ndarray,
    params: TreeParams,
    region: HalfPlanes | None = None,
    in_region: RegionTest | None = None,
) -> TreeResult | None:
    """Expand the tree over the belief ``values``.

    Rewards count only cells where ``in_region(x, y)`` holds (the vehicle's
    Voronoi region; None: the whole map). ``pyramid`` is the belief's ray
    pyramid and ``region`` the half-planes that stop the rays. Returns None
    when no action stays on the map.
    """
    na, depth, T = params.n_actions, params.depth, params.step_s
    v0 = max(params.vmax_mps, float(np.linalg.norm(root_v_mps)))
    reach = depth * T * v0
    win = _Window(grid, root_xy_m, reach + 0.5 * params.sensor_side_m, values, in_region)
    # an edge moves at most v0 T: its box holds that and one footprint square
    box = min(win.n, int(np.ceil(v0 * T / grid.cell_m))
              + int(np.ceil(params.sensor_side_m / grid.cell_m)) + 2)
    # motion samples at most one cell apart, so the union of squares is a sweep
    m = max(2, int(np.ceil(v0 * T / grid.cell_m)))
    p = np.asarray(root_xy_m, dtype=np.float64)[None, :]
    v = np.asarray(root_v_mps, dtype=np.float64)[None, :]
    swept = np.zeros((1, win.n, win.n), dtype=bool)  # per branch: cells already counted
    alive = np.ones(1, dtype=bool)
    rewards, ends, dirs = [], [], []
    for d in range(depth):
        sel = select_directions(rays.gains(pyramid, p, region), na, params.action_selection)
        vs = params.vmax_mps * rays.directions[sel].reshape(-1, 2)
        pr, vr = np.repeat(p, na, axis=0), np.repeat(v, na, axis=0)
        end = pr + 0.5 * (vr + vs) * T
        alive = np.repeat(alive, na) & (end[:, 0] >= 0) & (end[:, 0] < grid.width_m)
        alive &= (end[:, 1] >= 0) & (end[:, 1] < grid.height_m)
        boxes = win.edge_boxes(_motion_samples(pr, vr, vs, T, m), params.sensor_side_m, box)
        rows, cols = boxes.index()
        parent = np.arange(len(end)) // na
        new_box = boxes.mask & ~swept[parent[:, None, None], rows, cols]
        # the reward is summed over the whole window, exactly as when every edge had a
        # window-sized mask: the same einsum on the same layout gives the same bits
        new = np.zeros((len(end), win.n, win.n), dtype=bool)
        new[np.arange(len(end))[:, None, None], rows, cols] = new_box
        r = np.einsum("eij,ij->e", new, win.values)
        rewards.append(np.where(alive, r * params.discount**d, -np.inf))
        ends.append(end)
        dirs.append(sel.reshape(-1))
        p, v = end, vs
        if d + 1 < depth:
            swept = swept[parent] | new
    return _best_branch(rewards, ends, dirs, na)


def _best_branch(rewards, ends, dirs, na: int) -> TreeResult | None:
    """Backward induction over the regular tree; the best root-to-leaf sequence."""
    value = rewards[-1]
    choice = []
    for d in range(len(rewards) - 2, -1, -1):
        child = value.reshape(-1, na)
        choice.append(np.argmax(child, axis=1))
        value = rewards[d] + child.max(axis=1)
    choice.reverse()
    k = int(np.argmax(value))
    if not np.isfinite(value[k]):
        return None
    path = [k]
    for d in range(len(rewards) - 1):
        path.append(path[-1] * na + int(choice[d][path[-1]]))
    waypoints = np.stack([ends[d][i] for d, i in enumerate(path)])
    directions = np.array([dirs[d][i] for d, i in enumerate(path)])
    expanded = sum(len(r) for r in rewards)
    return TreeResult(
        gain=float(value[k]), waypoints_xy_m=waypoints, directions=directions,
        nodes_expanded=expanded,
    )
