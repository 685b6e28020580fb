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
