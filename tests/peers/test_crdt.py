"""The coverage/detection CRDT: joins are idempotent, commutative and associative
(seeded random orders and duplicates), and the sync converges after losses."""

from __future__ import annotations

import random

import numpy as np
import pytest

from gcs.peers.crdt import Coverage, CoverageSummary, CoverageSync, Detected
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid

N = 200


def _summary(rng: random.Random, vehicle: int, seq: int) -> CoverageSummary:
    k = rng.randint(0, 30)
    cells = np.array(sorted(rng.sample(range(N), k)), dtype=np.int64)
    values = np.array([rng.choice([0.0, rng.random() / N]) for _ in range(k)])
    found = tuple(Detected(key=rng.randint(0, 9), vehicle=vehicle, t_s=rng.choice([1.0, 2.0]))
                  for _ in range(rng.randint(0, 3)))
    return CoverageSummary(vehicle=vehicle, seq=seq, t_s=float(seq), snapshot=False,
                           cells=cells, values=values, found=found)


def _replica(msgs) -> Coverage:
    c = Coverage(np.full(N, 1.0 / N))
    for m in msgs:
        c.merge(m)
    return c


@pytest.mark.parametrize("seed", range(20))
def test_any_order_with_duplicates_gives_the_same_state(seed):
    rng = random.Random(seed)
    msgs = [_summary(rng, vehicle=rng.randint(1, 3), seq=s) for s in range(25)]
    ref = _replica(msgs)
    shuffled = msgs + rng.choices(msgs, k=15)  # duplicates
    rng.shuffle(shuffled)
    assert _replica(shuffled).same_state(ref)
    # and the state is the cell-wise minimum / earliest detection, computed directly
    want = np.full(N, 1.0 / N)
    for m in msgs:
        np.minimum.at(want, m.cells, m.values)
    assert np.array_equal(ref.values, want)
    for key, d in ref.found.items():
        cands = [f for m in msgs for f in m.found if f.key == key]
        assert (d.t_s, d.vehicle) == min((f.t_s, f.vehicle) for f in cands)
    assert set(ref.found) == {f.key for m in msgs for f in m.found}


@pytest.mark.parametrize("seed", range(10))
def test_the_known_cells_are_those_below_the_base(seed):
    """The replica keeps one bool per cell, not the base: known cells (what a snapshot
    sends) are exactly the cells whose value is below where every replica started."""
    rng = random.Random(50 + seed)
    base = np.array([rng.choice([0.0, rng.random() / N]) for _ in range(N)])
    c = Coverage(base)
    for s in range(20):
        m = _summary(rng, vehicle=2, seq=s)
        c.merge(m)
        c.merge(m)  # a duplicate, and values equal to the current ones, change nothing
        assert np.array_equal(c.known_cells(), np.flatnonzero(c.values < base))
    assert c.base_total == float(base.sum())


@pytest.mark.parametrize("seed", range(10))
def test_merging_replicas_is_associative_and_idempotent(seed):
    rng = random.Random(100 + seed)
    groups = [[_summary(rng, v, s) for s in range(8)] for v in (1, 2, 3)]
    a, b, c = (_replica(g) for g in groups)

    def as_summary(r: Coverage) -> CoverageSummary:
        cells = r.known_cells()
        return CoverageSummary(vehicle=0, seq=0, t_s=0.0, snapshot=True, cells=cells,
                               values=r.values[cells], found=tuple(r.found.values()))

    left = _replica([as_summary(_replica([as_summary(a), as_summary(b)])), as_summary(c)])
    right = _replica([as_summary(a), as_summary(_replica([as_summary(b), as_summary(c)]))])
    assert left.same_state(right)
    twice = _replica([as_summary(left), as_summary(left)])
    assert twice.same_state(left)


def _grid_belief():
    grid = Grid(rows=20, cols=30, cell_m=1.0)
    prior = np.random.default_rng(0).random(grid.shape) + 0.1
    return grid, prior


def test_sync_converges_after_lost_deltas_thanks_to_snapshots():
    grid, prior = _grid_belief()
    own, peer = Belief(grid, prior), Belief(grid, prior)
    tx = CoverageSync(vehicle_id=1, base=own.values, coverage_period_s=1.0, snapshot_period_s=5.0)
    rx = CoverageSync(vehicle_id=2, base=peer.values, coverage_period_s=1.0,
                      snapshot_period_s=5.0)
    rng = random.Random(3)
    sizes = []
    for t in range(12):
        own.observe(rng.uniform(0, 30), rng.uniform(0, 20), 3.0)
        if t == 4:
            tx.record_found(7, float(t))
        s = tx.outgoing(float(t), own)
        if s is None:
            continue
        sizes.append((s.snapshot, len(s.cells)))
        if not s.snapshot and rng.random() < 0.7:
            continue  # most deltas lost
        rx.incoming(s, peer)
    # the last snapshot (t = 10) carried everything up to then
    snap = [k for k, (is_snap, _) in enumerate(sizes) if is_snap]
    assert snap, "a snapshot is sent"
    s = tx.outgoing(100.0, own)  # a late snapshot repairs the rest
    assert s.snapshot
    rx.incoming(s, peer)
    assert np.array_equal(peer.values, own.values)
    assert list(rx.replica.found) == [7]
    assert abs(peer.remaining - own.remaining) < 1e-12
    # deltas are smaller than snapshots (bounded bandwidth)
    deltas = [n for is_snap, n in sizes if not is_snap]
    assert max(deltas) < max(n for is_snap, n in sizes if is_snap)


def test_found_is_counted_once_whatever_arrives():
    grid, prior = _grid_belief()
    sync = CoverageSync(vehicle_id=1, base=prior / prior.sum(), coverage_period_s=1.0,
                        snapshot_period_s=10.0)
    b = Belief(grid, prior)
    assert sync.record_found(3, 5.0)
    later = CoverageSummary(vehicle=2, seq=1, t_s=6.0, snapshot=False,
                            cells=np.zeros(0, np.int64), values=np.zeros(0),
                            found=(Detected(key=3, vehicle=2, t_s=4.0),))
    for _ in range(3):
        sync.incoming(later, b)
    assert len(sync.replica.found) == 1
    assert sync.replica.found[3] == Detected(key=3, vehicle=2, t_s=4.0)  # the earlier one
    assert not sync.record_found(3, 9.0)


def test_belief_lower_keeps_totals_and_dirty_rectangles():
    grid, prior = _grid_belief()
    b = Belief(grid, prior)
    b.take_dirty()
    cells = np.array([0, 31, 65])
    removed = b.lower(cells, np.zeros(3))
    assert removed > 0 and abs(b.remaining - (1 - removed)) < 1e-12
    assert abs(b.mass() - b.remaining) < 1e-12
    (rect,) = b.take_dirty()
    assert rect == (0, 3, 0, 6)
    assert b.lower(cells, np.zeros(3)) == 0.0  # idempotent


def _partitioned_team(seed: int, snapshot_period_s: float):
    """Four vehicles tick by tick (1 s): looks until t = 30, detections on both sides,
    summaries delivered with 0-2 ticks of delay (so reordered) and sometimes twice, and
    every summary between groups {1, 2} and {3, 4} dropped while 10 <= t < 25."""
    grid, prior = _grid_belief()
    ids, side = (1, 2, 3, 4), {1: 0, 2: 0, 3: 1, 4: 1}
    beliefs = {v: Belief(grid, prior) for v in ids}
    base = beliefs[1].values.reshape(-1).copy()
    syncs = {v: CoverageSync(vehicle_id=v, base=beliefs[v].values, coverage_period_s=1.0,
                             snapshot_period_s=snapshot_period_s) for v in ids}
    finds = {3: [(2, 9)], 12: [(1, 7)], 14: [(3, 7)], 20: [(4, 8)]}  # t: (vehicle, key)
    rng = random.Random(seed)
    looked = np.zeros(grid.shape, dtype=bool)
    flight: list[tuple[int, int, CoverageSummary]] = []
    apart = None
    for t in range(40):
        cut = 10 <= t < 25
        due = [m for m in flight if m[0] <= t]
        flight = [m for m in flight if m[0] > t]
        rng.shuffle(due)
        for _, dst, s in due:
            syncs[dst].incoming(s, beliefs[dst])
        for v in ids:
            if t < 30:
                x, y = rng.uniform(0, 30), rng.uniform(0, 20)
                beliefs[v].observe(x, y, 3.0)
                looked[beliefs[v].footprint(x, y, 3.0)] = True
            for who, key in finds.get(t, ()):
                if who == v:
                    syncs[v].record_found(key, float(t))
            s = syncs[v].outgoing(float(t), beliefs[v])
            for dst in ids:
                if s is None or dst == v or (cut and side[dst] != side[v]):
                    continue
                for _ in range(2 if rng.random() < 0.2 else 1):
                    flight.append((t + 1 + rng.randint(0, 2), dst, s))
        if t == 24:
            apart = {v: (syncs[v].replica.values.copy(), dict(syncs[v].replica.found))
                     for v in ids}
    return syncs, beliefs, base, looked.reshape(-1), apart


@pytest.mark.parametrize("seed", range(5))
def test_a_partition_that_heals_converges_through_snapshots(seed):
    syncs, beliefs, base, looked, apart = _partitioned_team(seed, snapshot_period_s=5.0)
    # apart, the two sides diverged: each lacks the other side's looks and detections
    for a, b in ((1, 3), (3, 1)):
        assert (apart[b][0] < apart[a][0]).any()
    assert 8 not in apart[1][1] and apart[1][1][7].vehicle == 1
    assert apart[3][1][7].vehicle == 3 and 8 in apart[4][1]
    # healed: every replica the same, every look anyone made (pd = 1: a zero) in it,
    # each target once with its earliest detection
    ref = syncs[1].replica
    for v, sync in syncs.items():
        assert sync.replica.same_state(ref), v
        assert np.array_equal(beliefs[v].values.reshape(-1), sync.replica.values)
    assert np.array_equal(ref.values, np.where(looked, 0.0, base))
    assert ref.found == {7: Detected(key=7, vehicle=1, t_s=12.0),
                         8: Detected(key=8, vehicle=4, t_s=20.0),
                         9: Detected(key=9, vehicle=2, t_s=3.0)}


def test_without_snapshots_a_healed_partition_stays_apart():
    """Deltas carry a vehicle's own news once, so what the partition dropped is only
    repaired by snapshots: with none, the sides stay different after the heal."""
    syncs, *_ = _partitioned_team(0, snapshot_period_s=1e9)
    assert not syncs[1].replica.same_state(syncs[3].replica)
    assert 8 not in syncs[1].replica.found
