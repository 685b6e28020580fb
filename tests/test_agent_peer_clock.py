"""Agents in separate processes each start their mission clock when their own vehicle
is ready, seconds apart: a peer's raw time stamps are off by that offset. The agent
moves them onto its own clock, so a peer ahead is not held back and one behind does not
look stale (and so leave the partition)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_make_searcher import DEMO

from gcs.agent import Agent, AgentConfig
from gcs.clock import ManualClock
from gcs.geo import GeoOrigin
from gcs.mission import load_mission, load_mission_scene
from gcs.peers.memory import MemoryPeerBus, TargetReport
from gcs.run import make_searcher
from gcs.safety import live_envelope
from gcs.searcher import PeerState


def _agent(peers_elsewhere: bool) -> tuple[Agent, MemoryPeerBus]:
    m = load_mission(DEMO)
    scene = load_mission_scene(m)
    bus = MemoryPeerBus([1, 2, 3])
    cfg = AgentConfig(vehicle_id=1, search_alt_m=3.0, time_budget_s=600.0, n_targets=12,
                      peers_elsewhere=peers_elsewhere)
    agent = Agent(config=cfg, searcher=make_searcher(m, scene, 1), adapter=SimpleNamespace(
        name="px4"), geo=GeoOrigin(lat_deg=m.origin[0], lon_deg=m.origin[1], alt_m=m.origin[2]),
        bus=bus, clock=ManualClock(), target_key=lambda det, xyz: 0,
        envelope=live_envelope(m.safety, scene.grid, m.search, 1, 1.0 / cfg.setpoint_hz))
    return agent, bus


def _state(vid: int, t_s: float, seq: int) -> PeerState:
    return PeerState(id=vid, t_s=t_s, seq=seq, p_xy_m=np.array([10.0 * vid, 20.0]),
                     v_xy_mps=np.zeros(2))


@pytest.mark.parametrize("offset_s", [30.0, -30.0])
def test_a_peer_clock_ahead_or_behind_is_moved_onto_the_agents_clock(offset_s):
    agent, bus = _agent(peers_elsewhere=True)
    agent.searcher.peer_timeout_s = 5.0
    t = 100.0
    for k in range(3):  # latencies 0.3, 0.1 (the fastest) and 0.2 s
        stamp = t + offset_s - (0.3, 0.1, 0.2)[k]
        bus.publish(_state(2, stamp, k + 1))
    bus.publish(TargetReport(vehicle=2, key=5, t_s=t + offset_s - 0.4, x_m=1.0, y_m=2.0))
    now = t + 1e-6
    agent._hear(now)
    heard = agent.searcher.peers[2]
    assert heard.seq == 3  # none held back, none dropped
    # its age is its delivery against the fastest one (0.2 - 0.1 s), not the offset
    assert now - heard.t_s == pytest.approx(0.1, abs=1e-9)
    assert 2 in agent.searcher.peer_positions(t)  # fresh: it stays in the partition
    # the peer's detection time is on this agent's clock too (the team's found list)
    t_found, vehicle = agent.record.peer_found[5]
    assert vehicle == 2 and now - t_found == pytest.approx(0.3, abs=1e-9)


def test_in_one_process_the_shared_clock_is_left_alone():
    """`gcs run` flies every agent on one clock: stamps stay as published, and a stamp
    from the future is held until this agent's clock reaches it (as in gcs simulate)."""
    agent, bus = _agent(peers_elsewhere=False)
    bus.publish(_state(2, 130.0, 1))
    agent._hear(100.0)
    assert 2 not in agent.searcher.peers
    agent._hear(130.5)
    assert agent.searcher.peers[2].t_s == 130.0


def test_a_stamp_far_in_the_future_is_dropped_and_counted_not_held_for_ever():
    agent, bus = _agent(peers_elsewhere=False)
    bus.publish(_state(2, 1e300, 1))
    bus.publish(_state(3, 100.5, 1))  # the next tick's: held as usual
    agent._hear(100.0)
    assert agent.record.peer_stamps_refused == 1 and len(agent._held) == 1
    agent._hear(101.0)
    assert 3 in agent.searcher.peers and 2 not in agent.searcher.peers and not agent._held


def test_a_stamp_far_ahead_of_a_peers_clock_is_dropped_and_its_offset_kept():
    """Taken as the smallest age, one stamp from far in the future set the peer's clock
    offset for good: every later message of the peer looked ancient, and the peer left
    the partition. Such a stamp is now dropped and counted."""
    agent, bus = _agent(peers_elsewhere=True)
    agent.searcher.peer_timeout_s = 5.0
    for k in range(3):
        bus.publish(_state(2, 130.0 - 0.1 * (k + 1), k + 1))  # 30 s ahead, 0.1-0.3 s late
    agent._hear(100.0)
    bus.publish(_state(2, 1e6, 4))  # a broken (or hostile) stamp
    bus.publish(_state(2, 130.8, 5))
    agent._hear(101.0)
    assert agent.record.peer_stamps_refused == 1
    heard = agent.searcher.peers[2]  # moved by the offset kept: 0.1 s later than fastest
    assert heard.seq == 5 and 101.0 - heard.t_s == pytest.approx(0.1, abs=1e-9)
    assert 2 in agent.searcher.peer_positions(101.0)


def test_a_broken_first_stamp_sets_the_offset_only_until_the_peer_s_stamps_agree():
    """The first stamp cannot be judged: if it was the broken one, the peer's next
    messages disagree with the offset it set, and once OFFSET_CONFIRM of them agree
    with each other the offset is taken from them, so the peer is back in the
    partition."""
    from gcs.agent import OFFSET_CONFIRM

    agent, bus = _agent(peers_elsewhere=True)
    agent.searcher.peer_timeout_s = 5.0
    bus.publish(_state(2, 1e6, 1))
    agent._hear(100.0)
    t = 100.0
    for k in range(OFFSET_CONFIRM):
        t += 1.0
        bus.publish(_state(2, t + 30.0 - 0.1, k + 2))  # 30 s ahead, 0.1 s late
        agent._hear(t)
    agent._hear(t + 0.5)  # the last is on this tick's stamp (the fastest delivery): held
    heard = agent.searcher.peers[2]
    assert heard.seq == OFFSET_CONFIRM + 1
    assert heard.t_s == pytest.approx(t, abs=1e-9)
    assert 2 in agent.searcher.peer_positions(t + 0.5)
    assert agent.record.peer_stamps_refused == 0
