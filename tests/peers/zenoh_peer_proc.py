"""A stand-in vehicle for the Zenoh integration tests, run as its own OS process.

``python zenoh_peer_proc.py '<json args>'``: it publishes its state at 20 Hz, observes a
seeded random part of a small grid until ``observe_until_s``, shares coverage and one
detection through the CRDT (deltas, every one sent twice with ``duplicate``), and prints
one JSON report on exit (after ``duration_s``, or on SIGTERM). ``die_after_s`` makes it
SIGKILL itself under traffic. Its first line, ``{"ready": id}``, says the bus is open
(and SIGTERM is handled from then on). ``present`` is who was alive half-way through.

``look_period_s`` spaces its looks out (default: one every 50 ms tick). With
``control``, it also takes commands on stdin, one a line, handled on its next tick:
``mark`` prints ``{"mark": ...}`` (its replica's fingerprint, detections, who is present,
snapshots sent and merged so far), ``mark full`` adds the belief's cell values;
``found KEY`` records a detection of KEY now; ``still`` stops its looks; ``stop`` ends
it as SIGTERM does.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import signal
import sys

import numpy as np

from gcs.clock import WallClock
from gcs.peers.crdt import CoverageSummary, CoverageSync
from gcs.peers.linkmodel import LinkParams, NetworkModel
from gcs.peers.memory import TargetReport
from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid
from gcs.searcher import PeerState

GRID = Grid(rows=20, cols=30, cell_m=1.0)


class Commands:
    """Lines from stdin, read without blocking the loop (os.read, not buffered I/O, so no
    line waits in a buffer the selector cannot see); EOF ends the reading."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.fd, self.loop = sys.stdin.fileno(), loop
        self.pending: list[str] = []
        self._buf = b""
        loop.add_reader(self.fd, self._read)

    def _read(self) -> None:
        data = os.read(self.fd, 4096)
        if not data:
            self.loop.remove_reader(self.fd)
            return
        *lines, self._buf = (self._buf + data).split(b"\n")
        self.pending += [ln.decode().strip() for ln in lines if ln.strip()]

    def take(self) -> list[str]:
        out, self.pending = self.pending, []
        return out


def fingerprint(sync: CoverageSync) -> str:
    h = hashlib.sha256(sync.replica.values.tobytes())
    h.update(json.dumps(sorted((k, d.vehicle, d.t_s) for k, d in sync.replica.found.items()))
             .encode())
    return h.hexdigest()[:16]


async def main(a: dict) -> dict:
    me = a["id"]
    clock = WallClock()
    net = None
    if a.get("drop", 0) or a.get("jitter_s", 0):
        net = NetworkModel(default=LinkParams(drop_probability=a.get("drop", 0.0),
                                              latency_s=a.get("jitter_s", 0.0),
                                              jitter_s=a.get("jitter_s", 0.0)), seed=me)
    cfg = ZenohBusConfig(vehicle_id=me, mission="itest", mode=a.get("mode", "peer"),
                         listen=tuple(a.get("listen", ())), connect=tuple(a.get("connect", ())),
                         network=net, n_cells=GRID.rows * GRID.cols)
    prior = np.random.default_rng(0).random(GRID.shape) + 0.1
    belief = Belief(GRID, prior)
    sync = CoverageSync(vehicle_id=me, base=belief.values, coverage_period_s=0.2,
                        snapshot_period_s=1.0)
    rng = np.random.default_rng(me)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGTERM, stop.set)
    heard: dict[int, int] = {}
    vanished: dict[int, float] = {}
    found: set[int] = set()
    present_mid: list[int] | None = None
    commands = Commands(loop) if a.get("control") else None
    looking, next_look = True, 0.0
    snapshots_sent, snapshots_merged = 0, {}
    with ZenohPeerBus(cfg, clock) as bus:
        print(json.dumps({"ready": me}), flush=True)
        t, seq, next_t = 0.0, 0, 0.0
        while not stop.is_set() and t < a["duration_s"]:
            t = clock.now()
            if a.get("die_after_s") is not None and t >= a["die_after_s"]:
                os.kill(os.getpid(), signal.SIGKILL)
            for msg in bus.drain(me):
                if isinstance(msg, PeerState):
                    heard[msg.id] = max(heard.get(msg.id, 0), msg.seq)
                elif isinstance(msg, CoverageSummary):
                    sync.incoming(msg, belief)
                    if msg.snapshot:
                        snapshots_merged[msg.vehicle] = snapshots_merged.get(msg.vehicle, 0) + 1
                elif isinstance(msg, TargetReport):
                    found.add(msg.key)
            if present_mid is None and t >= a["duration_s"] / 2:
                present_mid = sorted(bus.present())
            for vid in bus.vanished():
                vanished[vid] = t
            for c in commands.take() if commands else ():
                if c.startswith("mark"):
                    print(json.dumps(mark(me, t, bus, sync, belief, snapshots_sent,
                                          snapshots_merged, full=c == "mark full")), flush=True)
                elif c.startswith("found "):
                    sync.record_found(int(c.split()[1]), t)
                elif c == "still":
                    looking = False
                elif c == "stop":
                    stop.set()
            if looking and t < a.get("observe_until_s", 0.0) and t >= next_look:
                next_look = t + a.get("look_period_s", 0.0)
                belief.observe(rng.uniform(0, 30), rng.uniform(0, 20), 3.0)
            if looking and seq == 10 and t < a.get("observe_until_s", 0.0):
                sync.record_found(100 + me, t)
            seq += 1
            bus.publish(PeerState(id=me, t_s=t, seq=seq, p_xy_m=np.array([float(me), t]),
                                  v_xy_mps=np.array([0.0, 1.0])))
            summary = sync.outgoing(t, belief)
            if summary is not None:
                snapshots_sent += summary.snapshot
                for _ in range(2 if a.get("duplicate") else 1):
                    bus.publish(summary)
            next_t += 0.05
            await clock.sleep_until(next_t)
        stats = vars(bus.stats).copy()
    return {"id": me, "present": present_mid, "heard": heard, "vanished": vanished,
            "stats": stats, "coverage": fingerprint(sync), "found": sorted(sync.replica.found),
            "belief_equals_replica": bool(np.array_equal(belief.values.reshape(-1),
                                                         sync.replica.values))}


def mark(me: int, t: float, bus: ZenohPeerBus, sync: CoverageSync, belief: Belief,
         snapshots_sent: int, snapshots_merged: dict[int, int], *, full: bool) -> dict:
    """This peer's replica now, for a ``mark`` command."""
    out = {"mark": me, "t_s": t, "present": sorted(bus.present()),
           "coverage": fingerprint(sync),
           "found": {k: [d.vehicle, d.t_s] for k, d in sorted(sync.replica.found.items())},
           "snapshots_sent": snapshots_sent,
           "snapshots_merged": {str(k): n for k, n in sorted(snapshots_merged.items())},
           "belief_equals_replica": bool(np.array_equal(belief.values.reshape(-1),
                                                        sync.replica.values))}
    if full:
        out["values"] = belief.values.reshape(-1).tolist()
    return out


if __name__ == "__main__":
    report = asyncio.run(main(json.loads(sys.argv[1])))
    print(json.dumps(report), flush=True)
