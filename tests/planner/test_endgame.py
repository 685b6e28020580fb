import numpy as np
import pytest

from gcs.planner.belief import Belief
from gcs.planner.endgame import (
    Segment,
    barred_entries,
    best_segment,
    lane_segments,
    order_segments,
    rollout_segment,
    work_slab,
)
from gcs.planner.grid import Grid


def _sweep(belief: Belief, a, b, side):
    n = max(2, int(np.linalg.norm(b - a) / 0.2) + 1)
    for t in np.linspace(0.0, 1.0, n):
        q = a + t * (b - a)
        belief.observe(q[0], q[1], side)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shape", [(40, 60), (63, 41), (25, 25)])
@pytest.mark.parametrize("cell_m", [1.0, 0.7, 1.5, 2.0, 2.5, 3.0, 6.0])
def test_sweeping_every_segment_clears_every_remnant(seed, shape, cell_m):
    """On any cell size: a 5 m sensor on 2 m cells once got 4 m lanes centred every 5 m,
    whose cells were never all looked at, so the same lanes were flown for hours."""
    rng = np.random.default_rng(seed)
    grid = Grid(*shape, cell_m)
    field = np.where(rng.random(shape) < 0.08, rng.random(shape), 0.0)
    field[0, 0] = 1.0
    segs = lane_segments(grid, field, 5.0, floor=0.0)
    b = Belief(grid, field)
    route = order_segments(segs, np.array([0.0, 0.0]), 5.0)
    for k in range(0, len(route), 2):
        _sweep(b, route[k], route[k + 1], 5.0)
    assert b.remaining == pytest.approx(0.0, abs=1e-12)
    assert np.all(b.values == 0.0)
    assert sum(s.mass for s in segs) == pytest.approx(field.sum())


def test_segments_stay_on_global_lanes_and_inside_the_map():
    grid = Grid(30, 50, 1.0)
    field = np.zeros(grid.shape)
    field[12, 3:9] = 1.0
    (seg,) = lane_segments(grid, field, 5.0, floor=0.0)
    assert seg.a_xy_m[1] == seg.b_xy_m[1] == 12.5  # lane 2: y in [10, 15)
    assert 0 <= min(seg.a_xy_m[0], seg.b_xy_m[0]) <= max(seg.a_xy_m[0], seg.b_xy_m[0]) <= 50


def test_the_next_segment_is_the_most_belief_per_metre():
    grid = Grid(50, 100, 1.0)
    field = np.zeros(grid.shape)
    field[2, 10:20] = 1.0  # near, light
    field[42, 10:20] = 3.0  # far, heavier: 3x the mass for 40 m more transit
    segs = lane_segments(grid, field, 5.0, floor=0.0)
    entry, _, rate = best_segment(segs, np.array([15.0, 2.5]), 5.0)
    assert entry[1] == 2.5
    field[42, 10:20] = 50.0
    segs = lane_segments(grid, field, 5.0, floor=0.0)
    entry, _, _ = best_segment(segs, np.array([15.0, 2.5]), 5.0)
    assert entry[1] == 42.5


@pytest.mark.parametrize("shape", [(60, 160), (160, 60), (37, 53)])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_work_bands_are_disjoint_cover_the_map_and_share_the_work(shape, n):
    """Vehicles holding the same belief split it into disjoint bands of whole lanes, so
    two of them never sweep the same remnants, and each band holds about 1/n of the
    work (to within one lane's worth)."""
    rng = np.random.default_rng(n)
    grid = Grid(*shape, 1.0)
    active = rng.random(shape) < 0.6
    anchors = {10 + k: np.array([rng.uniform(0, grid.width_m), rng.uniform(0, grid.height_m)])
               for k in range(n)}
    masks = [work_slab(grid, active, vid, anchors, 5.0).mask for vid in anchors]
    assert np.array_equal(np.sum(masks, axis=0), np.ones(shape))
    split_x = grid.width_m >= grid.height_m
    per_line = active.sum(axis=0 if split_x else 1)
    lane_work = np.add.reduceat(per_line, np.arange(0, per_line.size, 5)).max()
    for m in masks:
        assert abs(active[m].sum() - active.sum() / n) <= lane_work
        lines = m.any(axis=0 if split_x else 1)
        starts = np.flatnonzero(np.diff(np.r_[0, lines.astype(int)]) == 1)
        assert len(starts) <= 1  # one contiguous band
        if len(starts):
            assert starts[0] % 5 == 0  # whole lanes: cut on multiples of S


def test_bands_follow_the_anchor_order_and_run_lanes_along_their_long_side():
    grid = Grid(120, 160, 1.0)
    active = np.ones(grid.shape, dtype=bool)
    anchors = {1: np.array([150.0, 2.5]), 2: np.array([10.0, 2.5]), 3: np.array([80.0, 2.5])}
    cols = {vid: np.flatnonzero(work_slab(grid, active, vid, anchors, 5.0).mask[0])
            for vid in anchors}
    assert cols[2].max() < cols[3].min() and cols[3].max() < cols[1].min()
    slab = work_slab(grid, active, 2, anchors, 5.0)
    assert not slab.along_x  # a band about 53 m wide and 120 m tall: lanes run north
    alone = work_slab(grid, active, 2, {2: anchors[2]}, 5.0)
    assert alone.mask.all() and alone.along_x


def test_active_cells_follow_the_belief_exactly():
    from gcs.planner.endgame import ActiveCells

    grid = Grid(40, 60, 1.0)
    rng = np.random.default_rng(3)
    belief = Belief(grid, rng.random(grid.shape), detection_probability=0.7)
    floor = 0.5 / grid.rows / grid.cols
    cells = ActiveCells(belief.values, floor)
    belief.take_dirty()
    for x, y in rng.random((40, 2)) * [60.0, 40.0]:
        belief.observe(x, y, 5.0)
        cells.update(belief.values, belief.take_dirty())
        active = belief.values > floor
        assert np.array_equal(cells.active, active)
        assert np.array_equal(cells.per_col, active.sum(axis=0))
        assert np.array_equal(cells.per_row, active.sum(axis=1))


@pytest.mark.parametrize("cell_m, lane_share", [(1.0, 1.0), (2.0, 1.2), (3.0, 1.2)])
def test_a_search_on_coarse_cells_does_not_fly_the_same_ground_again(cell_m, lane_share):
    """Cells looked at per metre flown, over a 900 s one-vehicle search: near what the
    lane width allows. With a 5 m sensor, lanes are 5 rows of 1 m, 3 of 2 m or 2 of 3 m
    (a footprint looks at every cell whose centre it covers), so 1.0, 1.2 and 1.2 times
    the footprint's width. With lanes misplaced on 2 m and 3 m cells this was 0.15-0.22,
    and 1-2 of 12 targets were found (measured when fixed: 0.99, 1.15, 1.15)."""
    from gcs.mission.generators import generate_scene
    from gcs.planner.config import SearchSettings
    from gcs.sim import SimVehicle, simulate

    scene = generate_scene("blobs", 1, {"width_m": 120.0, "height_m": 120.0,
                                        "cell_m": cell_m, "n_blobs": 4, "n_targets": 12})
    settings = SearchSettings()
    r = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                 settings=settings, vehicles=[SimVehicle(id=1, start_xy_m=(60.0, 2.5))],
                 time_budget_s=900.0, seed=0, safety=None)
    track = r.tracks[1]
    looked = Belief(scene.grid, np.ones(scene.grid.shape))
    for _, x, y in track:
        looked.observe(x, y, settings.sensor_side_m)
    path_m = float(np.hypot(*np.diff(track[:, 1:], axis=0).T).sum())
    area_m2 = float(looked.observed.sum()) * cell_m**2
    assert path_m > 1000.0
    assert area_m2 / (path_m * settings.sensor_side_m) >= 0.9 * lane_share


def _seg(a, b, mass):
    return Segment(a_xy_m=np.array(a, float), b_xy_m=np.array(b, float), mass=float(mass))


def _tour_cost(segments, p, side, entry, exit_):
    """Belief-weighted completion (sum of mass x metres flown until swept) of the tour
    that starts with the segment entered at ``entry`` and then goes greedily by rate;
    written out plainly here, independent of the module."""
    left = list(range(len(segments)))
    first = next(i for i in left if {tuple(segments[i].a_xy_m), tuple(segments[i].b_xy_m)}
                 == {tuple(entry), tuple(exit_)})
    at, flown, total, nxt = np.asarray(p, float), 0.0, 0.0, (first, np.asarray(entry))
    while True:
        i, a = nxt
        s = segments[i]
        b = s.b_xy_m if np.array_equal(a, s.a_xy_m) else s.a_xy_m
        flown += np.linalg.norm(a - at) + np.linalg.norm(b - a) + side
        total += s.mass * flown
        at = b
        left.remove(i)
        if not left:
            return total
        best = max(((s2.mass / (np.linalg.norm(e - at) + np.linalg.norm(s2.a_xy_m - s2.b_xy_m)
                                + side), -k, -m, k, e)
                    for k in left for m, e in enumerate((segments[k].a_xy_m,
                                                         segments[k].b_xy_m))
                    for s2 in (segments[k],)), key=lambda r: r[:3])
        nxt = (best[3], best[4])


def test_the_rollout_fetches_the_fragment_the_greedy_choice_would_leave_behind():
    # a dense lane ahead and a short thin one beside the vehicle: the greedy rate takes
    # the dense lane first and must then come back the whole way for the short one
    segments = [_seg((10, 0), (110, 0), 30.0), _seg((0, 5), (8, 5), 3.0)]
    p, side = np.array([0.0, 0.0]), 5.0
    g_entry, g_exit, _ = best_segment(segments, p, side)
    r_entry, r_exit, _ = rollout_segment(segments, p, side, 8)
    assert np.array_equal(g_entry, [10, 0])  # greedy: the dense lane first
    assert np.array_equal(r_entry, [0, 5])   # rollout: the short one on the way
    assert _tour_cost(segments, p, side, r_entry, r_exit) < \
        _tour_cost(segments, p, side, g_entry, g_exit)


@pytest.mark.parametrize("seed", range(20))
def test_the_rollout_tour_is_never_worse_than_the_greedy_one(seed):
    rng = np.random.default_rng(seed)
    segments = []
    for _ in range(int(rng.integers(2, 14))):
        y = 5.0 * int(rng.integers(0, 20)) + 2.5
        x0, x1 = np.sort(rng.uniform(0, 150, 2))
        segments.append(_seg((x0, y), (x1, y), rng.gamma(1.0)))
    p, side = rng.uniform(0, 100, 2), 5.0
    g = best_segment(segments, p, side)
    r = rollout_segment(segments, p, side, 8)
    assert _tour_cost(segments, p, side, r[0], r[1]) <= \
        _tour_cost(segments, p, side, g[0], g[1]) * (1 + 1e-12)
    greedy = rollout_segment(segments, p, side, 0)  # no candidates: the greedy choice
    assert np.array_equal(greedy[0], g[0]) and np.array_equal(greedy[1], g[1])


def test_an_end_a_peer_is_nearer_to_is_barred_and_the_next_best_move_is_taken():
    # two vehicles sent to one point circle it for ever under the separation rule
    segments = [_seg((10, 0), (40, 0), 30.0), _seg((0, 20), (30, 20), 3.0)]
    p, side = np.array([0.0, 0.0]), 5.0
    assert barred_entries(segments, p, [], side) is None  # alone: nothing barred
    peer = np.array([12.0, 1.0])  # 2.2 m from (10, 0), nearer than this vehicle
    barred = barred_entries(segments, p, [peer], side)
    assert barred.tolist() == [[True, False], [False, False]]
    entry, _, _ = best_segment(segments, p, side, barred)
    assert np.array_equal(entry, [40, 0])  # the dense lane still, by its other end
    r_entry, _, _ = rollout_segment(segments, p, side, 8, barred)
    assert not any(np.array_equal(r_entry, e) for e in ([10, 0],))
    # a peer as near but this vehicle nearer still: the end stays this vehicle's
    assert not barred_entries(segments, np.array([10.5, 0.0]), [peer], side)[0, 0]
    # a peer nearer, but a footprint or more away: not on it
    assert not barred_entries(segments, np.array([40.0, 30.0]),
                              [np.array([10.0, 6.0])], side)[0, 0]
    every = np.ones((2, 2), dtype=bool)
    assert best_segment(segments, p, side, every) is None
    assert rollout_segment(segments, p, side, 8, every) is None
