"""The Zenoh peer bus between OS processes on loopback (explicit endpoints, no multicast
scouting): presence, a crashed peer vanishing, CRDT convergence under emulated loss,
reordering and duplication, malformed payloads, a router-mode topology, clean exits."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from gcs.clock import ManualClock
from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus, zenoh_config

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
PROC = Path(__file__).with_name("zenoh_peer_proc.py")


def _ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _spawn(args: dict) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, str(PROC), json.dumps(args)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _ready(procs: list[subprocess.Popen]) -> None:
    """Wait until every process has its bus open (a dead one gives EOF: fails here)."""
    for p in procs:
        line = p.stdout.readline()
        assert line.startswith('{"ready"'), (line, p.poll())


def _report(p: subprocess.Popen, timeout_s: float = 30.0) -> dict:
    out, err = p.communicate(timeout=timeout_s)
    assert p.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def _mesh(n: int, **common) -> tuple[list[int], list[dict]]:
    ports = _ports(n)
    args = [dict(id=k + 1, listen=[_ep(ports[k])], connect=[_ep(p) for p in ports[:k]],
                 **common) for k in range(n)]
    return ports, args


def _outside_session(connect: list[str]) -> zenoh.Session:
    cfg = ZenohBusConfig(vehicle_id=200, mission="itest", connect=tuple(connect))
    return zenoh.open(zenoh_config(cfg))


def test_presence_and_crdt_convergence_under_loss_reordering_duplication():
    ports, args = _mesh(3, duration_s=6.0, observe_until_s=2.0, drop=0.5, jitter_s=0.1,
                        duplicate=True)
    procs = [_spawn(a) for a in args]
    _ready(procs)
    outside = _outside_session([_ep(ports[0])])
    prankster = _outside_session([_ep(p) for p in ports])
    heard: set[str] = set()
    try:
        sub = outside.declare_subscriber("search/itest/vehicles/*/state",
                                         lambda s: heard.add(str(s.key_expr).split("/")[-2]))
        junk = prankster.declare_publisher("search/itest/vehicles/7/state")
        spoof = prankster.declare_publisher("search/itest/vehicles/8/coverage")
        with pytest.raises(subprocess.TimeoutExpired):
            procs[0].wait(timeout=1.5)
        for _ in range(5):
            junk.put(b"\x00not json")
            spoof.put(b'{"v": 1, "type": "found", "vehicle": 2, "key": 1, "t_s": 0, '
                      b'"x_m": 0, "y_m": 0}')
        reports = [_report(p) for p in procs]
        sub.undeclare()
    finally:
        outside.close()
        prankster.close()
    # an outside peer on one listen endpoint hears every vehicle (and maybe the junk)
    assert heard - {"7"} == {"1", "2", "3"}
    fingerprints = {r["coverage"] for r in reports}
    assert len(fingerprints) == 1, reports
    for r in reports:
        others = sorted({1, 2, 3} - {r["id"]})
        assert r["present"] == others
        assert sorted(int(k) for k in r["heard"]) == others
        assert r["found"] == [101, 102, 103]  # each once, whatever was lost or duplicated
        assert r["belief_equals_replica"]
        st = r["stats"]
        assert st["malformed"] >= 1 and st["spoofed"] >= 1, reports
        assert st["emulated_lost"] > 0.3 * st["received"]


def test_a_crashed_peer_vanishes_and_is_reported():
    _, args = _mesh(3, duration_s=8.0)
    args[2]["die_after_s"] = 2.0
    procs = [_spawn(a) for a in args]
    _ready(procs)
    reports = [_report(p) for p in procs[:2]]
    procs[2].communicate(timeout=10)
    assert procs[2].returncode == -signal.SIGKILL
    for r in reports:
        other = 3 - r["id"]
        assert r["present"] == [other]  # half-way (4 s): 3 has gone, the other is there
        assert "3" in r["vanished"]
        # seen gone soon after its death at ~2 s (its clock), well before the 10 s lease
        assert r["vanished"]["3"] < 5.0


def test_router_mode_topology_with_clients():
    (port,) = _ports(1)
    router = ZenohBusConfig(vehicle_id=250, mission="itest", mode="router",
                            listen=(_ep(port),))
    session = zenoh.open(zenoh_config(router))  # stands in for zenohd
    try:
        procs = [_spawn(dict(id=k, mode="client", connect=[_ep(port)], duration_s=3.0,
                             observe_until_s=1.0)) for k in (1, 2)]
        reports = [_report(p) for p in procs]
    finally:
        session.close()
    assert reports[0]["coverage"] == reports[1]["coverage"]
    assert reports[0]["present"] == [2] and reports[1]["present"] == [1]
    assert reports[0]["found"] == [101, 102]


def test_kill_and_terminate_under_traffic_never_hang():
    _, args = _mesh(3, duration_s=60.0, observe_until_s=60.0)
    procs = [_spawn(a) for a in args]
    _ready(procs)
    with pytest.raises(subprocess.TimeoutExpired):
        procs[0].wait(timeout=2.0)
    procs[1].kill()
    procs[0].terminate()
    procs[2].terminate()
    for p in procs:
        p.communicate(timeout=15)  # TimeoutExpired here would be a hang
    assert procs[1].returncode == -signal.SIGKILL
    assert procs[0].returncode == 0 and procs[2].returncode == 0


def test_in_process_bus_drains_on_the_injected_clock():
    (port,) = _ports(1)
    import numpy as np

    from gcs.peers.linkmodel import LinkParams, NetworkModel
    from gcs.searcher import PeerState

    clock = ManualClock()
    slow = NetworkModel(default=LinkParams(latency_s=5.0))
    a = ZenohBusConfig(vehicle_id=1, mission="itest", listen=(_ep(port),))
    b = ZenohBusConfig(vehicle_id=2, mission="itest", connect=(_ep(port),), network=slow)
    with ZenohPeerBus(a, clock) as bus_a, ZenohPeerBus(b, clock) as bus_b:
        got = []
        for k in range(200):
            bus_a.publish(PeerState(id=1, t_s=0.0, seq=k + 1, p_xy_m=np.zeros(2),
                                    v_xy_mps=np.zeros(2)))
            if bus_b.pump() or bus_b.stats.received:
                break
            subprocess.run([sys.executable, "-c", "pass"], check=True)  # let Zenoh work
        assert bus_b.stats.received > 0
        assert bus_b.drain(2) == []  # held for 5 s of (manual) clock time
        clock.advance(5.0)
        got = bus_b.drain(2)
        assert got and all(m.id == 1 for m in got)
        assert bus_a.drain(1) == []  # own messages never come back


def test_a_zenoh_json5_config_file_passes_through(tmp_path):
    """Settings only in the mission's zenoh JSON5 file (here: the listen endpoint, the
    kind of file that carries TLS or user/password settings) reach the session: a
    second bus that connects to that endpoint hears the first."""
    import numpy as np

    from gcs.searcher import PeerState

    (port,) = _ports(1)
    conf = tmp_path / "zenoh.json5"
    conf.write_text('{\n  // only in this file\n  mode: "peer",\n'
                    f'  listen: {{ endpoints: ["{_ep(port)}"] }},\n'
                    '  scouting: { multicast: { enabled: false } },\n}\n')
    clock = ManualClock()
    a = ZenohBusConfig(vehicle_id=1, mission="itest", config_file=conf)
    b = ZenohBusConfig(vehicle_id=2, mission="itest", connect=(_ep(port),))
    with ZenohPeerBus(a, clock) as bus_a, ZenohPeerBus(b, clock) as bus_b:
        for k in range(200):
            bus_a.publish(PeerState(id=1, t_s=0.0, seq=k + 1, p_xy_m=np.zeros(2),
                                    v_xy_mps=np.zeros(2)))
            if bus_b.pump() or bus_b.stats.received:
                break
            subprocess.run([sys.executable, "-c", "pass"], check=True)  # let Zenoh work
        assert bus_b.stats.received > 0
        assert all(m.id == 1 for m in bus_b.drain(2))


def test_shared_memory_is_off_even_if_the_config_file_turns_it_on(tmp_path):
    conf = tmp_path / "zenoh.json5"
    conf.write_text('{ transport: { shared_memory: { enabled: true } } }\n')
    for cfg in (ZenohBusConfig(vehicle_id=1, mission="itest"),
                ZenohBusConfig(vehicle_id=1, mission="itest", config_file=conf)):
        assert zenoh_config(cfg).get_json("transport/shared_memory/enabled") == "false"


def _zenoh_shm_maps() -> list[str]:
    return [line for line in Path("/proc/self/maps").read_text().splitlines()
            if line.endswith(".zenoh")]


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/self/maps")
def test_a_large_coverage_summary_crosses_over_the_network_not_shared_memory():
    """Zenoh would put a message over 3 kB in a shared-memory pool that the receiver
    maps (/dev/shm/*.zenoh); ours goes over the loopback link and maps none."""
    import numpy as np

    from gcs.peers.crdt import CoverageSummary

    (port,) = _ports(1)
    clock = ManualClock()
    n = 20_000
    a = ZenohBusConfig(vehicle_id=1, mission="itest", listen=(_ep(port),), n_cells=n)
    b = ZenohBusConfig(vehicle_id=2, mission="itest", connect=(_ep(port),), n_cells=n)
    cells = np.arange(0, n, 2, dtype=np.int64)
    values = np.random.default_rng(0).random(len(cells)) / n  # incompressible: ~100 kB
    with ZenohPeerBus(a, clock) as bus_a, ZenohPeerBus(b, clock) as bus_b:
        for k in range(200):
            bus_a.publish(CoverageSummary(vehicle=1, seq=k + 1, t_s=0.0, snapshot=True,
                                          cells=cells, values=values))
            if bus_b.pump() or bus_b.stats.received:
                break
            subprocess.run([sys.executable, "-c", "pass"], check=True)  # let Zenoh work
        assert bus_b.stats.received > 0 and bus_a.stats.published_bytes > 3072 * (k + 1)
        got = [m for m in bus_b.drain(2) if isinstance(m, CoverageSummary)]
        assert got and np.array_equal(got[0].values, values)
        assert _zenoh_shm_maps() == []
