"""gcs.track.Track: the flown path held as float64 rows reads like the list of tuples it
replaced, and costs a fraction of its memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from gcs.metrics import path_until
from gcs.track import Track


def _rows(n: int, seed: int = 3) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [(0.1 * k, float(x), float(y)) for k, (x, y) in enumerate(rng.random((n, 2)) * 100)]


def test_a_track_reads_like_the_list_it_replaces():
    rows = _rows(1000)
    tr = Track()
    assert not tr and len(tr) == 0 and np.asarray(tr).shape == (0, 3)
    for r in rows:
        tr.append(r)
    assert tr and len(tr) == len(rows)
    assert tr[-1] == rows[-1] and tr[0] == rows[0] and tr[517] == rows[517]
    assert tr[10:20] == rows[10:20] and tr[::5] + tr[-1:] == rows[::5] + rows[-1:]
    assert list(tr) == rows and tr == rows
    assert Track(rows) == tr
    np.testing.assert_array_equal(np.asarray(tr), np.array(rows))
    with pytest.raises(IndexError):
        tr[1000]


def test_metrics_read_a_track_as_they_read_the_list():
    rows = _rows(3000, seed=5)
    tr = Track(rows)
    for t in (0.0, 12.34, 150.0, 1e9):
        assert path_until(tr, t) == path_until(rows, t)


def test_a_track_costs_under_a_third_of_the_list_of_tuples():
    """The soak's memory growth was these samples; measured here, not assumed."""
    rows = _rows(20000, seed=1)

    def cost(make) -> int:
        tracemalloc.start()
        before = tracemalloc.get_traced_memory()[0]
        kept = make()
        used = tracemalloc.get_traced_memory()[0] - before
        tracemalloc.stop()
        assert len(kept) == len(rows)
        return used

    def as_list():
        out = []
        for t, x, y in rows:
            out.append((t + 0.0, x + 0.0, y + 0.0))  # fresh floats, as the agent makes
        return out

    def as_track():
        out = Track()
        for t, x, y in rows:
            out.append((t + 0.0, x + 0.0, y + 0.0))
        return out

    listed, tracked = cost(as_list), cost(as_track)
    assert tracked < listed / 3, (tracked, listed)
    assert tracked / len(rows) <= 2 * 24 + 1  # float64 rows, doubling leaves <= 2x
