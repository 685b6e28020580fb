"""gcs.peers.monitor: the pure state object, the sample feed, and the CLI's endpoints."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.mission.network import ZenohSpec
from gcs.monitor_cli import MonitorUsageError, endpoints_for
from gcs.peers.codec import encode
from gcs.peers.crdt import CoverageSummary, Detected
from gcs.peers.memory import TargetReport
from gcs.peers.monitor import MonitorConfig, MonitorSession, MonitorState
from gcs.searcher import PeerState


class FixedClock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


def state_msg(vid: int, x: float, y: float, seq: int = 1) -> PeerState:
    return PeerState(id=vid, t_s=float(seq), seq=seq, p_xy_m=np.array([x, y]),
                     v_xy_mps=np.zeros(2), goal_xy_m=None)


def test_positions_ages_and_presence_show_in_the_line():
    s = MonitorState()
    s.on_presence(1, True)
    s.on_message(state_msg(1, 10.0, 2.5), now_s=3.0)
    s.on_message(state_msg(2, 30.0, 4.0), now_s=4.0)
    line = s.line(now_s=5.0)
    assert "vehicle 1 (10.0, 2.5) m age 2.0s present" in line
    assert "vehicle 2 (30.0, 4.0) m age 1.0s absent" in line
    s.on_presence(1, False)
    assert "vehicle 1 (10.0, 2.5) m age 2.0s absent" in s.line(now_s=5.0)


def test_found_targets_are_a_union_without_duplicates():
    s = MonitorState(targets_total=3)
    s.on_message(TargetReport(vehicle=1, key=2, t_s=1.0, x_m=0.0, y_m=0.0), now_s=0.0)
    s.on_message(TargetReport(vehicle=2, key=2, t_s=2.0, x_m=0.0, y_m=0.0), now_s=0.0)
    cov = CoverageSummary(vehicle=2, seq=1, t_s=3.0, snapshot=True,
                          cells=np.array([], dtype=np.int64), values=np.array([]),
                          found=(Detected(key=0, vehicle=2, t_s=3.0),
                                 Detected(key=2, vehicle=2, t_s=2.0)))
    s.on_message(cov, now_s=0.0)
    assert s.found == {2: 1, 0: 2}
    assert "found 2/3 [0,2]" in s.line(now_s=0.0)


def test_coverage_percent_is_the_prior_mass_cleared_and_merges_idempotently():
    base = np.full(4, 0.25)
    s = MonitorState(base=base)
    assert s.covered_pct() is None and "coverage" not in s.line(now_s=0.0)
    cov = CoverageSummary(vehicle=1, seq=1, t_s=1.0, snapshot=False, cells=np.array([0, 1]),
                          values=np.array([0.0, 0.05]))
    s.on_message(cov, now_s=1.0)
    s.on_message(cov, now_s=1.0)  # a duplicate changes nothing
    assert s.covered_pct() == pytest.approx(45.0)
    assert "coverage 45.0%" in s.line(now_s=1.0)
    assert s.coverage_messages == 2


def test_without_a_prior_coverage_is_a_message_count():
    s = MonitorState()
    s.on_message(CoverageSummary(vehicle=1, seq=1, t_s=1.0, snapshot=False,
                                 cells=np.array([0]), values=np.array([0.0])), now_s=0.0)
    assert "coverage msgs 1" in s.line(now_s=0.0)


def test_malformed_and_spoofed_payloads_are_counted_never_raised():
    s = MonitorState()
    sess = MonitorSession(MonitorConfig(mission="m"), s, FixedClock(2.0), n_cells=4)
    for data in (b"", b"not json", b'{"v": 2, "type": "state"}', b"[1]",
                 b'{"v": 1, "type": "state", "id": 1}', b"\xff\xfe"):
        sess.feed("search/m/vehicles/1/state", data)
    assert s.malformed == 6 and s.received == 0
    sess.feed("search/m/vehicles/2/state", encode(state_msg(1, 0.0, 0.0)))  # key says 2
    sess.feed("search/m/vehicles/1/found", encode(state_msg(1, 0.0, 0.0)))  # wrong topic
    assert s.spoofed == 2 and s.vehicles() == []
    sess.feed("search/m/vehicles/1/state", encode(state_msg(1, 1.0, 2.0)))
    assert [v.p_xy_m for v in s.vehicles()] == [(1.0, 2.0)]
    assert "malformed 6" in s.line(now_s=2.0)


def test_signature_changes_with_news_not_with_age():
    s = MonitorState()
    s.on_message(state_msg(1, 1.0, 1.0), now_s=0.0)
    sig = s.signature()
    s.line(now_s=10.0)
    assert s.signature() == sig
    s.on_message(state_msg(1, 2.0, 1.0), now_s=1.0)
    assert s.signature() != sig


def test_endpoints_come_from_the_flags_or_the_mission():
    z = ZenohSpec(mode="client", connect=("tcp/127.0.0.1:7447",))
    assert endpoints_for(z, (), None) == ("client", (), ("tcp/127.0.0.1:7447",))
    assert endpoints_for(ZenohSpec(mode="router", connect=("tcp/a:1",)), (), None)[0] == "client"
    assert endpoints_for(ZenohSpec(mode="peer", listen=("tcp/127.0.0.1:9",)), (), None) == (
        "client", (), ("tcp/127.0.0.1:9",))
    assert endpoints_for(ZenohSpec(), ("tcp/x:1",), "peer") == ("peer", (), ("tcp/x:1",))
    with pytest.raises(MonitorUsageError, match="--connect"):
        endpoints_for(ZenohSpec(), (), None)
