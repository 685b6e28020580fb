"""Hostile peer payloads through decode and merge (hypothesis): the belief stays finite,
non-negative and never rises, and every malformed payload is counted.

The path is the live one without a network: a sample goes to ``ZenohPeerBus._on_sample``
(decoding with the grid's size, the sender check, the inbox), ``drain`` hands the
messages over, and ``CoverageSync.incoming`` merges coverage into a :class:`Belief`, as
the agent does. ``tests/peers/test_codec.py`` has the hand-written decoding cases; here
the payloads are well-formed JSON with hostile contents: NaN, negative and >1 belief,
cells and values of different lengths, indices off the grid, unsorted and repeated
cells, zlib bombs, other versions, absurd positions. Bounded and derandomized.
"""

from __future__ import annotations

import base64
import json
import math
import zlib
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.clock import ManualClock
from gcs.peers.codec import MAX_ITEMS, MAX_POS_M, PayloadError, decode, encode
from gcs.peers.crdt import CoverageSummary, CoverageSync, Detected
from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid
from gcs.searcher import PeerState

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
ROOT = Path(__file__).resolve().parents[2]
ROWS, COLS = 12, 16
N = ROWS * COLS
ME, PEER = 1, 2
KEY = f"search/m/vehicles/{PEER}/coverage"


class _Payload:
    def __init__(self, data: bytes) -> None:
        self._data = data

    def to_bytes(self) -> bytes:
        return self._data


class _Sample:
    """What Zenoh hands ``_on_sample``: a key expression and a payload."""

    def __init__(self, key: str, data: bytes) -> None:
        self.key_expr = key
        self.payload = _Payload(data)


_PRIOR = np.random.default_rng(3).random((ROWS, COLS)) + 0.01
#: where every replica starts: the prior as the belief normalises it
_BASE = Belief(Grid(ROWS, COLS, 1.0), _PRIOR).values.ravel()


def _receiver() -> tuple[ZenohPeerBus, CoverageSync, Belief]:
    belief = Belief(Grid(ROWS, COLS, 1.0), _PRIOR)
    bus = ZenohPeerBus(ZenohBusConfig(vehicle_id=ME, mission="m", n_cells=N), ManualClock())
    sync = CoverageSync(vehicle_id=ME, base=belief.values, coverage_period_s=1.0,
                        snapshot_period_s=10.0)
    return bus, sync, belief


def _merge(bus: ZenohPeerBus, sync: CoverageSync, belief: Belief) -> None:
    """What the agent does with drained coverage; the belief may only go down."""
    for msg in bus.drain(ME):
        if isinstance(msg, CoverageSummary):
            before = belief.values.copy()
            removed = sync.incoming(msg, belief)
            assert removed >= 0.0
            assert (belief.values <= before).all()


def _sane(belief: Belief, sync: CoverageSync) -> None:
    assert np.isfinite(belief.values).all() and (belief.values >= 0).all()
    r = sync.replica.values
    assert np.isfinite(r).all() and (r >= 0).all() and (r <= _BASE).all()


def _b64(raw: bytes) -> str:
    return base64.b64encode(zlib.compress(raw, 1)).decode()


# ----- strategies: a good summary, then one hostile change --------------------------------

@st.composite
def good_summaries(draw) -> CoverageSummary:
    cells = np.array(sorted(draw(st.sets(st.integers(0, N - 1), max_size=20))), dtype=np.int64)
    values = np.array([draw(st.floats(0, 1e-3)) for _ in cells], dtype=np.float64)
    found = tuple(Detected(key=draw(st.integers(-5, 30)), vehicle=PEER,
                           t_s=draw(st.floats(0, 100))) for _ in range(draw(st.integers(0, 2))))
    return CoverageSummary(vehicle=PEER, seq=draw(st.integers(1, 99)), t_s=1.0,
                           snapshot=draw(st.booleans()), cells=cells, values=values,
                           found=found)


#: per key, values of the wrong type or range
WRONG = {
    "vehicle": [None, "x", [], {}, -1, True, math.inf, 1.5],
    "seq": [None, "x", [], {}, -1, False, math.inf, 2.5],
    "t_s": [None, "x", [], {}, True, math.inf, math.nan],
    "snapshot": [None, "x", [], {}, 1, 0],
    "found": [None, "x", {}, -1, True],
}
HOSTILE_VALUES = st.sampled_from([math.nan, math.inf, -math.inf, -1e-9, -1.0, 1.5, 1e300])


@st.composite
def hostile(draw) -> bytes:
    """A coverage payload that decodes as JSON but must be refused."""
    s = draw(good_summaries())
    obj = json.loads(encode(s))
    cells, values = list(s.cells), list(s.values)
    kind = draw(st.sampled_from(["value", "lengths", "off-grid", "unsorted", "bomb",
                                 "version", "type", "found", "raw-bytes"]))
    if kind == "value":  # NaN, infinite, negative or above 1
        cells = cells or [0]
        values = values or [0.0]
        values[draw(st.integers(0, len(values) - 1))] = draw(HOSTILE_VALUES)
    elif kind == "lengths":  # more or fewer values than cells
        if values and draw(st.booleans()):
            values = values[:-1]
        else:
            values = values + [0.0] * draw(st.integers(1, 3))
    elif kind == "off-grid":
        cells = sorted({*cells, draw(st.integers(N, 2**32 - 1))})
        values = [0.0] * len(cells)
    elif kind == "unsorted":  # a repeated cell, or two in descending order
        a = draw(st.integers(1, N - 1))
        cells, values = ([a, a] if draw(st.booleans()) else [a, a - 1]), [0.0, 0.5e-3]
    elif kind == "bomb":  # a few kB that decompress to more items than the grid has
        obj["cells"] = _b64(bytes(4 * draw(st.sampled_from([N + 1, 10**5]))))
        obj["values"] = _b64(bytes(8 * 3))
        return json.dumps(obj).encode()
    elif kind == "version":
        obj["v"] = draw(st.sampled_from([0, 2, 10, "1", None, True, 1.0, [1]]))
        return json.dumps(obj).encode()
    elif kind == "type":
        key = draw(st.sampled_from(sorted(WRONG)))
        obj[key] = draw(st.sampled_from(WRONG[key]))
        return json.dumps(obj).encode()
    elif kind == "found":
        obj["found"] = [draw(st.sampled_from([[1, 2], [1, -2, 0.0], ["k", 2, 0.0],
                                              [1, 2, math.nan], [1, True, 0.0], 7]))]
        return json.dumps(obj).encode()
    else:  # the arrays' bytes themselves: truncated, not zlib, a ragged length
        raw = np.asarray(values or [0.0], dtype="<f8").tobytes()
        obj["values"] = draw(st.sampled_from([
            base64.b64encode(zlib.compress(raw)[:-3]).decode(),
            base64.b64encode(raw).decode(), _b64(raw[:-1]), "not base64!"]))
        return json.dumps(obj).encode()
    obj["cells"] = _b64(np.asarray(cells, dtype="<u4").tobytes())
    obj["values"] = _b64(np.asarray(values, dtype="<f8").tobytes())
    return json.dumps(obj).encode()


# ----- properties -----------------------------------------------------------------------

@FUZZ
@given(payloads=st.lists(st.tuples(st.booleans(), good_summaries(), hostile()),
                         min_size=1, max_size=8))
def test_hostile_coverage_is_counted_and_never_corrupts_the_belief(payloads):
    bus, sync, belief = _receiver()
    n_bad = 0
    for good_first, good, bad in payloads:
        for data in ([encode(good), bad] if good_first else [bad, encode(good)]):
            with_bad = data is bad
            malformed = bus.stats.malformed
            bus._on_sample(_Sample(KEY, data))
            if with_bad:
                n_bad += 1
                assert bus.stats.malformed == malformed + 1, bus.stats.last_error
            _merge(bus, sync, belief)
            _sane(belief, sync)
    assert bus.stats.malformed == n_bad
    assert bus.stats.received == len(payloads) and sync.merged == len(payloads)


@FUZZ
@given(summaries=st.lists(good_summaries(), min_size=1, max_size=10))
def test_good_coverage_only_lowers_the_belief(summaries):
    bus, sync, belief = _receiver()
    for s in summaries:
        bus._on_sample(_Sample(KEY, encode(s)))
        _merge(bus, sync, belief)
        _sane(belief, sync)
        for c, v in zip(s.cells, s.values, strict=True):
            assert belief.values.reshape(-1)[c] <= v
    assert bus.stats.malformed == 0 and sync.merged == len(summaries)


@FUZZ
@given(s=good_summaries(), kind=st.sampled_from(["off-grid", "nan", "negative", "above-1",
                                                 "lengths"]))
def test_the_merge_refuses_what_a_reader_without_the_grid_size_lets_through(s, kind):
    """Defence in depth: decoded without ``n_cells`` (or built in process), a summary with
    cells off the grid or impossible belief is refused and counted by incoming()."""
    _, sync, belief = _receiver()
    cells, values = list(s.cells) or [0], list(s.values) or [0.0]
    if kind == "off-grid":
        cells[-1] = N + 5
    elif kind == "lengths":
        values.append(0.0)
    else:
        values[0] = {"nan": math.nan, "negative": -0.5, "above-1": 2.0}[kind]
    bad = CoverageSummary(vehicle=PEER, seq=1, t_s=1.0, snapshot=False,
                          cells=np.array(cells, dtype=np.int64), values=np.array(values))
    before = belief.values.copy()
    assert sync.incoming(bad, belief) == 0.0
    assert sync.refused == 1 and sync.merged == 0
    assert np.array_equal(belief.values, before)
    _sane(belief, sync)


@FUZZ
@given(p=st.lists(st.sampled_from([math.nan, math.inf, 2 * MAX_POS_M, -1e300]), min_size=1,
                  max_size=1), field=st.sampled_from(["p_xy_m", "v_xy_mps", "goal_xy_m"]))
def test_absurd_peer_positions_are_malformed(p, field):
    obj = json.loads(encode(PeerState(id=PEER, t_s=1.0, seq=3, p_xy_m=np.array([1.0, 2.0]),
                                      v_xy_mps=np.array([0.5, 0.0]),
                                      goal_xy_m=np.array([3.0, 4.0]))))
    obj[field] = [1.0, p[0]]
    bus, _, _ = _receiver()
    bus._on_sample(_Sample(f"search/m/vehicles/{PEER}/state", json.dumps(obj).encode()))
    assert bus.stats.malformed == 1 and bus.drain(ME) == []


def test_a_zlib_bomb_is_refused_without_inflating_it():
    """64 MB of zeros in 0.3 MB: refused after inflating at most the grid's size (or
    MAX_ITEMS items when the reader does not know the grid)."""
    bomb = base64.b64encode(zlib.compress(bytes(4 * (MAX_ITEMS + 1)), 1)).decode()
    obj = json.loads(encode(CoverageSummary(vehicle=PEER, seq=1, t_s=0.0, snapshot=True,
                                            cells=np.zeros(0, np.int64), values=np.zeros(0))))
    obj["cells"] = bomb
    data = json.dumps(obj).encode()
    assert len(data) < 500_000
    for n_cells in (N, None):
        try:
            decode(data, n_cells=n_cells)
        except PayloadError as e:
            assert "more than" in e.reason
        else:
            raise AssertionError("a zlib bomb was decoded")


def test_live_zenoh_buses_are_told_the_grid_size(tmp_path, monkeypatch):
    """``gcs run`` / ``gcs agent`` buses refuse off-grid cells in the decoder: peer_buses
    passes the scene's cell count on (it used to leave it out, so off-grid cells reached
    the merge). No session is opened here."""
    from gcs.mission import load_mission
    from gcs.peers.live import peer_buses

    text = (ROOT / "missions" / "demo.toml").read_text()
    path = tmp_path / "m.toml"
    path.write_text(text + '\n[network]\nbus = "zenoh"\n')
    monkeypatch.setattr(ZenohPeerBus, "open", lambda self: self)
    monkeypatch.setattr(ZenohPeerBus, "close", lambda self: None)
    with peer_buses(load_mission(path), ManualClock(), n_cells=N) as buses:
        assert buses and all(b.cfg.n_cells == N for b in buses.values())
