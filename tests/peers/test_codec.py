"""Payload format v1: round trips, and malformed payloads raise PayloadError (never crash)."""

from __future__ import annotations

import contextlib
import json
import random

import numpy as np
import pytest

from gcs.peers.codec import PayloadError, decode, encode
from gcs.peers.crdt import CoverageSummary, Detected
from gcs.peers.memory import TargetReport
from gcs.searcher import PeerState


def test_round_trips():
    st = PeerState(id=2, t_s=1.5, seq=9, p_xy_m=np.array([1.0, 2.0]),
                   v_xy_mps=np.array([0.5, -0.25]), goal_xy_m=None)
    back = decode(encode(st))
    assert back.id == 2 and back.seq == 9 and back.goal_xy_m is None
    assert (back.p_xy_m == st.p_xy_m).all() and (back.v_xy_mps == st.v_xy_mps).all()
    tr = TargetReport(vehicle=1, key=-5, t_s=3.0, x_m=1.0, y_m=2.0)
    assert decode(encode(tr)) == tr
    cov = CoverageSummary(vehicle=3, seq=4, t_s=2.0, snapshot=True,
                          cells=np.array([1, 5, 99], dtype=np.int64),
                          values=np.array([0.0, 1e-5, 0.25]),
                          found=(Detected(key=1, vehicle=3, t_s=1.0),))
    back = decode(encode(cov), n_cells=100)
    assert (back.cells == cov.cells).all() and (back.values == cov.values).all()
    assert back.found == cov.found and back.snapshot


@pytest.mark.parametrize("payload", [
    b"", b"\xff\xfe", b"[]", b"null", b'{"v": 2, "type": "state"}',
    b'{"v": 1, "type": "nope"}',
    b'{"v": 1, "type": "state", "id": 1, "t_s": 0, "seq": 1, "p_xy_m": [1], "v_xy_mps": [0,0]}',
    b'{"v": 1, "type": "state", "id": true, "t_s": 0, "seq": 1, "p_xy_m": [1, 2], '
    b'"v_xy_mps": [0, 0]}',
    b'{"v": 1, "type": "state", "id": 1, "t_s": NaN, "seq": 1, "p_xy_m": [1, 2], '
    b'"v_xy_mps": [0, 0]}',
    b'{"v": 1, "type": "coverage", "vehicle": 1, "seq": 1, "t_s": 0, "snapshot": false, '
    b'"cells": "!!", "values": "", "found": []}',
    b"[" * 100000,
])
def test_malformed_payloads_raise_payload_error(payload):
    with pytest.raises(PayloadError):
        decode(payload)


def test_coverage_cells_outside_the_grid_are_refused():
    cov = CoverageSummary(vehicle=3, seq=4, t_s=2.0, snapshot=False,
                          cells=np.array([100], dtype=np.int64), values=np.array([0.0]))
    with pytest.raises(PayloadError, match="outside"):
        decode(encode(cov), n_cells=100)


def test_random_corruptions_never_raise_anything_else():
    rng = random.Random(5)
    good = encode(PeerState(id=2, t_s=1.5, seq=9, p_xy_m=np.array([1.0, 2.0]),
                            v_xy_mps=np.array([0.5, -0.25])))
    for _ in range(500):
        b = bytearray(good)
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        with contextlib.suppress(PayloadError):
            decode(bytes(b))
    obj = json.loads(good)
    assert obj["v"] == 1 and obj["type"] == "state"
