"""A real Zenoh partition that heals: three peer processes, Zenoh clients of one
router-mode session (standing in for zenohd) on loopback. The router is closed while the
peers keep looking and detecting, so their replicas diverge; a new router on the same
endpoint heals the network, the clients reconnect by themselves, and every replica
converges to the cell-wise minimum of everything anyone observed (the partition
included), with the same detections, each once. What was lost in the partition is
repaired by the periodic snapshots. The peers report their replica on command
(``mark`` on stdin, see zenoh_peer_proc.py), so the test reads them at given instants."""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from gcs.peers.zenoh_bus import ZenohBusConfig, zenoh_config

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
PROC = Path(__file__).with_name("zenoh_peer_proc.py")
IDS = (1, 2, 3)


class Peer:
    """One zenoh_peer_proc.py process under control: commands on stdin, its JSON lines
    read by a thread (so a silent peer fails a bounded wait instead of hanging)."""

    def __init__(self, args: dict) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.id = args["id"]
        self.p = subprocess.Popen([sys.executable, str(PROC), json.dumps(args)], env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.put(line)

    def line(self, timeout_s: float = 10.0) -> dict:
        try:
            return json.loads(self.lines.get(timeout=timeout_s))
        except queue.Empty:
            raise AssertionError(f"peer {self.id} silent (exit {self.p.poll()})") from None

    def send(self, command: str) -> None:
        self.p.stdin.write(command + "\n")
        self.p.stdin.flush()


def _marks(peers: list[Peer], full: bool = False) -> dict[int, dict]:
    for p in peers:  # ask all first: the marks are taken within one tick of each other
        p.send("mark full" if full else "mark")
    out = {}
    for p in peers:
        m = p.line()
        assert m.get("mark") == p.id, m
        out[p.id] = m
    return out


def _until(peers: list[Peer], ok, what: str, timeout_s: float, full: bool = False):
    """Poll the peers' marks (every 0.1 s) until ``ok(marks)``; bounded."""
    deadline = time.monotonic() + timeout_s
    while True:
        marks = _marks(peers, full)
        if ok(marks):
            return marks
        assert time.monotonic() < deadline, f"not {what} within {timeout_s} s: {marks}"
        time.sleep(0.1)


def _router(endpoint: str) -> zenoh.Session:
    return zenoh.open(zenoh_config(ZenohBusConfig(vehicle_id=250, mission="itest",
                                                  mode="router", listen=(endpoint,))))


def _others(vid: int) -> list[int]:
    return [o for o in IDS if o != vid]


def test_a_partition_heals_and_the_coverage_crdt_converges():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    t0 = time.monotonic()
    router = _router(endpoint)
    peers: list[Peer] = []
    try:
        peers = [Peer(dict(id=k, mode="client", connect=[endpoint], control=True,
                           duration_s=40.0, observe_until_s=40.0, look_period_s=0.25))
                 for k in IDS]
        for p in peers:
            assert "ready" in p.line(15.0)
        # connected: everyone present, and a snapshot merged from every other peer
        _until(peers, lambda ms: all(
            m["present"] == _others(v) and set(m["snapshots_merged"]) == set(map(str,
                                                                               _others(v)))
            for v, m in ms.items()), "connected", 10.0)

        # ----- partition: no router, the peers go on looking and detecting --------------
        router.close()
        router = None
        t_cut = time.monotonic()
        cut = _until(peers, lambda ms: all(m["present"] == [] for m in ms.values()),
                     "seen apart", 5.0, full=True)
        detections = {1: (500, 501), 2: (502,), 3: (500,)}  # 500 seen on both sides
        for p in peers:
            for key in detections[p.id]:
                p.send(f"found {key}")
        sent = {v: m["snapshots_sent"] for v, m in cut.items()}
        # two snapshots each into the void (their deltas are lost for good)
        _until(peers, lambda ms: all(m["snapshots_sent"] >= sent[v] + 2
                                     for v, m in ms.items()), "partitioned for 2 s", 8.0)
        for p in peers:
            p.send("still")
        apart = _until(peers, lambda ms: all(m["belief_equals_replica"] for m in ms.values()),
                       "settled", 5.0, full=True)
        partition_s = time.monotonic() - t_cut

        # the replicas diverged: each looked on, and heard nothing of the others' looks
        values = {v: np.array(m["values"]) for v, m in apart.items()}
        for v, m in apart.items():
            assert m["present"] == []
            assert (values[v] < np.array(cut[v]["values"])).any(), f"{v} looked on"
            assert {str(k) for k in detections[v]} <= set(m["found"])
            for o in _others(v):  # cells o cleared in the partition, unknown to v
                news = (values[o] < np.array(cut[o]["values"])) & (values[o] < values[v])
                assert news.any(), f"{v} heard {o}'s partition looks"
                for k in detections[o]:  # o's detection, unheard (or v's own)
                    assert m["found"].get(str(k), [v])[0] == v, (v, o, k)
        assert len({m["coverage"] for m in apart.values()}) == 3

        # ----- heal: a new router on the same endpoint; the clients reconnect -----------
        t_heal = time.monotonic()
        router = _router(endpoint)
        _until(peers, lambda ms: all(m["present"] == _others(v)
                                              for v, m in ms.items()),
                        "present again", 10.0)
        t_present = time.monotonic()
        final = _until(peers, lambda ms: len({m["coverage"] for m in ms.values()}) == 1,
                       "converged", 6.0, full=True)
        t_converged = time.monotonic()

        # the same state everywhere, and exactly what was known when the looks stopped:
        # the cell-wise minimum of every replica, the partition's looks included
        want = np.minimum.reduce(list(values.values()))
        for v, m in final.items():
            assert m["present"] == _others(v)
            assert m["belief_equals_replica"]
            assert np.array_equal(np.array(m["values"]), want), v
        found = final[1]["found"]
        assert all(m["found"] == found for m in final.values())
        # every detection once: each peer's first (before the cut) and the partition's
        assert sorted(map(int, found)) == [101, 102, 103, 500, 501, 502]
        # target 500, seen on both sides of the partition, is the earlier detection
        both = [tuple(apart[v]["found"]["500"]) for v in (1, 3)]
        assert tuple(found["500"]) == min(both, key=lambda d: (d[1], d[0]))

        for p in peers:
            p.send("stop")
        reports = [p.line() for p in peers]  # the final reports, printed on exit
        assert all(p.p.wait(timeout=10) == 0 for p in peers)
        for r in reports:
            assert sorted(int(k) for k in r["vanished"]) == _others(r["id"])
            assert r["coverage"] == final[1]["coverage"]
        print(f"partition {partition_s:.1f} s; present again {t_present - t_heal:.1f} s and "
              f"converged {t_converged - t_heal:.1f} s after the heal; "
              f"total {time.monotonic() - t0:.1f} s")
    finally:
        for p in peers:
            if p.p.poll() is None:
                p.p.kill()
                p.p.communicate(timeout=10)
        if router is not None:
            router.close()
