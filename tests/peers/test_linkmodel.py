import math

import numpy as np
import pytest

from gcs.peers.linkmodel import (
    DelayLine,
    GilbertElliott,
    LinkEmulator,
    LinkParams,
    NetworkModel,
)


def _send(em, n, *, src=1, dst=2, dt_s=0.1, size=100, distance_m=None):
    return [em.transmit(src=src, dst=dst, t_s=k * dt_s, size_bytes=size, distance_m=distance_m)
            for k in range(n)]


def test_ideal_link_delivers_everything_at_once():
    em = LinkEmulator(NetworkModel())
    out = _send(em, 50)
    assert out == [k * 0.1 for k in range(50)]
    assert em.totals().lost_total == 0


@pytest.mark.parametrize("p", [0.0, 0.2, 0.5, 0.8, 1.0])
def test_drop_rate_matches_probability(p):
    n = 4000
    em = LinkEmulator(NetworkModel(default=LinkParams(drop_probability=p), seed=3))
    lost = sum(a is None for a in _send(em, n))
    # binomial: 4 standard deviations, at least one message of slack
    tol = 4 * math.sqrt(n * p * (1 - p)) + 1
    assert abs(lost - p * n) <= tol
    assert em.totals().lost["drop"] == lost


def test_same_seed_same_outcomes_other_seed_differs():
    model = NetworkModel(default=LinkParams(drop_probability=0.5, jitter_s=0.3), seed=7)
    a, b = _send(LinkEmulator(model), 200), _send(LinkEmulator(model), 200)
    assert a == b
    c = _send(LinkEmulator(NetworkModel(default=model.default, seed=8)), 200)
    assert a != c


def test_links_are_independent_of_each_others_traffic():
    model = NetworkModel(default=LinkParams(drop_probability=0.5), seed=1)
    alone = LinkEmulator(model)
    ref = _send(alone, 100, src=1, dst=2)
    busy = LinkEmulator(model)
    out = []
    for k in range(100):
        busy.transmit(src=1, dst=3, t_s=k * 0.1, size_bytes=10)
        out.append(busy.transmit(src=1, dst=2, t_s=k * 0.1, size_bytes=100))
    assert out == ref


def test_gilbert_elliott_loss_rate_and_burst_length():
    ge = GilbertElliott(p_good_to_bad=0.05, p_bad_to_good=0.25)
    em = LinkEmulator(NetworkModel(default=LinkParams(burst=ge), seed=11))
    n = 20000
    lost = np.array([a is None for a in _send(em, n, dt_s=0.01)])
    assert abs(lost.mean() - ge.loss_rate) < 0.03  # loss_rate = 1/6
    # runs of consecutive losses: geometric with mean 1 / p_bad_to_good = 4
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    runs = edges[1::2] - edges[0::2]
    assert 3.3 < runs.mean() < 4.8
    # burst loss is bursty: far longer runs than independent loss at the same rate
    iid = LinkEmulator(NetworkModel(default=LinkParams(drop_probability=ge.loss_rate), seed=11))
    lost_iid = np.array([a is None for a in _send(iid, n, dt_s=0.01)])
    e2 = np.flatnonzero(np.diff(np.r_[0, lost_iid.astype(int), 0]))
    assert runs.mean() > 2.5 * (e2[1::2] - e2[0::2]).mean()


def test_latency_and_jitter_bounds_and_reordering():
    em = LinkEmulator(NetworkModel(default=LinkParams(latency_s=1.0, jitter_s=0.2), seed=2))
    sent = [k * 0.05 for k in range(400)]
    arr = [em.transmit(src=1, dst=2, t_s=t, size_bytes=50) for t in sent]
    delays = np.array(arr) - np.array(sent)
    assert delays.min() >= 0.8 - 1e-12 and delays.max() <= 1.2 + 1e-12
    assert abs(delays.mean() - 1.0) < 0.02
    inversions = sum(1 for a, b in zip(arr, arr[1:], strict=False) if b < a)
    assert inversions > 20  # 0.4 s of jitter window over 0.05 s spacing: often reordered


def test_jitter_never_makes_negative_delay():
    em = LinkEmulator(NetworkModel(default=LinkParams(latency_s=0.0, jitter_s=0.5), seed=2))
    assert all(a >= k * 0.1 for k, a in enumerate(_send(em, 300)))


def test_bandwidth_cap_serialises_and_tail_drops():
    # 1000 B/s, 100 B every 0.05 s = 2000 B/s offered: the queue fills, then half is dropped
    p = LinkParams(bandwidth_bps=1000.0, queue_s=0.5)
    em = LinkEmulator(NetworkModel(default=p))
    n = 400
    arr = _send(em, n, dt_s=0.05, size=100)
    got = [a for a in arr if a is not None]
    assert all(b - a >= 0.1 - 1e-9 for a, b in zip(got, got[1:], strict=False))
    duration = n * 0.05
    assert len(got) <= duration * 1000 / 100 + 6  # never above the cap (+ the queue)
    assert em.totals().lost["queue"] > 0.4 * n
    waits = [a - k * 0.05 for k, a in enumerate(arr) if a is not None]
    assert max(waits) <= 0.5 + 0.1 + 1e-9


def test_bandwidth_below_cap_loses_nothing():
    em = LinkEmulator(NetworkModel(default=LinkParams(bandwidth_bps=10_000.0)))
    arr = _send(em, 200, dt_s=0.1, size=100)
    assert all(a is not None for a in arr)
    assert all(abs(a - k * 0.1 - 0.01) < 1e-9 for k, a in enumerate(arr))


def test_range_cuts_far_links_only():
    em = LinkEmulator(NetworkModel(default=LinkParams(range_m=50.0)))
    assert all(a is not None for a in _send(em, 20, distance_m=49.0))
    assert all(a is None for a in _send(em, 20, distance_m=51.0))
    assert all(a is not None for a in _send(em, 20, distance_m=None))  # unknown: in range
    assert em.totals().lost["range"] == 20


def test_per_link_override_applies_to_that_direction_only():
    model = NetworkModel(default=LinkParams(), links={(1, 2): LinkParams(drop_probability=1.0)})
    em = LinkEmulator(model)
    assert all(a is None for a in _send(em, 20, src=1, dst=2))
    assert all(a is not None for a in _send(em, 20, src=2, dst=1))
    assert all(a is not None for a in _send(em, 20, src=1, dst=3))


@pytest.mark.parametrize("bad", [dict(drop_probability=1.5), dict(latency_s=-1.0),
                                 dict(jitter_s=math.inf), dict(bandwidth_bps=0.0),
                                 dict(range_m=-5.0)])
def test_bad_params_are_refused(bad):
    with pytest.raises(ValueError):
        LinkParams(**bad)


def test_delay_line_releases_in_arrival_order():
    dl: DelayLine[str] = DelayLine()
    dl.push(2.0, "c")
    dl.push(1.0, "a")
    dl.push(1.0, "b")
    assert dl.pop_due(0.5) == []
    assert dl.pop_due(1.0) == ["a", "b"]
    assert dl.pop_due(5.0) == ["c"]
    assert len(dl) == 0
