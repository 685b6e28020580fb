"""What ``gcs run`` writes into its journal (:mod:`gcs.journal`) while it flies.

- ``start`` (synced): the mission (copied to ``DIR/mission.toml``), the mission clock's
  origin (Unix time of clock 0) and speedup, each vehicle's ground connection with its
  bound port, the vehicle-sim PIDs under ``--sim``.
- ``search`` (synced): the common search start, clock time ``t0_clock_s``.
- ``detection`` (written before anyone is told): vehicle, target key, search time
  ``t_s``, scene x/y, WGS84, the vehicle's path length, the detector's component.
- ``snapshot`` (synced), every ``[run] snapshot_period_s`` of mission time during the
  search and at every detection: each vehicle's belief values and looked-at cells
  (exact float64/bool arrays, zlib and base64) and the team's found set.
- ``state`` every 0.5 s of mission time per vehicle: phase, mode, armed, landed,
  battery, position, path length, and the path samples since the last state;
  ``command``: every COMMAND_LONG sent. Both are synced once a second of mission time.
- ``resume`` (synced): a restarted ground service took over; ``end`` (synced): the
  mission ended (a normal end or Ctrl-C), so it cannot be resumed.

Records are written on the event loop as they happen (a process that dies loses none);
"synced" means an fsync follows at once on the journal's worker thread, so a slow disk
never holds the event loop and its setpoint streams.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from gcs.clock import Clock
from gcs.journal import JournalWriter, encode_array

STATE_PERIOD_S = 0.5
SYNC_PERIOD_S = 1.0


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


class JournalRecorder:
    """Journals one mission's agents; the runner calls it, it never flies anything."""

    def __init__(self, writer: JournalWriter, clock: Clock, *, snapshot_period_s: float
                 ) -> None:
        self.writer = writer
        self.clock = clock
        self.snapshot_period_s = snapshot_period_s
        self.agents: list = []
        self.t0_clock_s: float | None = None
        self._samples_done: dict[int, tuple[int, int]] = {}
        self.snapshots = 0
        # snapshots are copied on the event loop, encoded and written on one worker
        # thread (in order), and every fsync runs there too: a large belief or a slow
        # disk must not stall the setpoint streams
        self._snapshot_worker = ThreadPoolExecutor(1, thread_name_prefix="journal")

    def append(self, record: dict[str, Any], *, sync: bool) -> None:
        """Write ``record`` now; ``sync``: fsync it next, on the worker thread."""
        self.writer.append({"clock_s": self.clock.now(), **record})
        if sync:
            self._sync_soon()

    def _sync_soon(self) -> None:
        self._snapshot_worker.submit(self.writer.sync)

    def watch(self, agent, link) -> None:
        """Journal this agent's detections and its link's commands."""
        self.agents.append(agent)
        vid = agent.cfg.vehicle_id
        rec = agent.record
        self._samples_done[vid] = (len(rec.samples), len(rec.wgs84_path))
        agent.on_detection = self.detection
        link.commands.on_send = lambda cmd, params, comp: self.command(vid, cmd, params, comp)

    def search(self, t0_clock_s: float) -> None:
        self.t0_clock_s = t0_clock_s
        self.append({"kind": "search", "t0_clock_s": t0_clock_s}, sync=True)

    def detection(self, agent, d, report) -> None:
        self.append({"kind": "detection", "vehicle": agent.cfg.vehicle_id, "target": d.key,
                     "t_s": d.t_s, "x_m": d.x_m, "y_m": d.y_m, "lat_deg": d.lat_deg,
                     "lon_deg": d.lon_deg, "component": d.component,
                     "path_length_m": d.path_length_m}, sync=True)
        self.snapshot("detection")

    def command(self, vid: int, command: int, params: list[float], component: int) -> None:
        from gcs.link.commands import command_name

        self.append({"kind": "command", "vehicle": vid, "command": command,
                     "name": command_name(command), "component": component,
                     "params": [_finite(p) for p in params]}, sync=False)

    def snapshot(self, reason: str) -> None:
        """Every vehicle's belief now, and the team's found set (synced, written by the
        worker thread from copies taken now)."""
        beliefs, found = {}, {}
        for a in self.agents:
            b = a.searcher.belief
            beliefs[str(a.cfg.vehicle_id)] = (b.values.copy(), b.observed.copy())
            for key, (t, vid) in a.record.peer_found.items():
                found.setdefault(key, [key, t, vid])
            for d in a.record.detections:
                found[d.key] = [d.key, d.t_s, a.cfg.vehicle_id]
        keys = set().union(*(a.record.team_found for a in self.agents)) if self.agents else set()
        for key in keys - set(found):
            found[key] = [key, None, None]
        record = {"clock_s": self.clock.now(), "kind": "snapshot", "reason": reason,
                  "found": sorted(found.values(), key=lambda f: f[0])}
        self._snapshot_worker.submit(self._write_snapshot, record, beliefs)
        self.snapshots += 1

    def _write_snapshot(self, record: dict[str, Any], beliefs: dict) -> None:
        record["vehicles"] = {vid: {"values": encode_array(v), "observed": encode_array(o)}
                              for vid, (v, o) in beliefs.items()}
        self.writer.append(record, sync=True)

    def close(self) -> None:
        """Wait for the snapshots in hand, then close the journal (all synced)."""
        self._snapshot_worker.shutdown(wait=True)
        self.writer.close()

    def states(self) -> None:
        for a in self.agents:
            self.append(self._state(a), sync=False)

    def _state(self, a) -> dict[str, Any]:
        rec, s, vid = a.record, a.ap.state, a.cfg.vehicle_id
        n_done, w_done = self._samples_done[vid]
        samples, wgs = rec.samples[n_done:], rec.wgs84_path[w_done:]
        self._samples_done[vid] = (n_done + len(samples), w_done + len(wgs))
        mode = a.ap.mode_name(s) if s.heartbeat_t_s is not None else None
        return {"kind": "state", "vehicle": vid, "phase": rec.phase, "mode": mode,
                "custom_mode": s.custom_mode, "armed": s.armed, "landed": s.on_ground,
                "battery": s.battery_fraction, "pos_ned_m": s.pos_ned_m,
                "path_m": rec.path_m, "error": rec.error, "end_reason": rec.end_reason,
                "samples": [list(x) for x in samples], "wgs84": [list(x) for x in wgs]}

    async def loop(self) -> None:
        """States every 0.5 s, snapshots every ``snapshot_period_s`` once the search has
        started, and an fsync a second (all mission time, on absolute deadlines)."""
        now = self.clock.now()
        next_state, next_sync = now, now + SYNC_PERIOD_S
        next_snap: float | None = None
        while True:
            now = self.clock.now()
            if now >= next_state:
                self.states()
                next_state += STATE_PERIOD_S
            if self.t0_clock_s is not None:
                if next_snap is None:
                    next_snap = self.t0_clock_s + self.snapshot_period_s
                if now >= next_snap:
                    self.snapshot("period")
                    while next_snap <= now:
                        next_snap += self.snapshot_period_s
            if now >= next_sync:
                self._sync_soon()
                next_sync += SYNC_PERIOD_S
            await self.clock.sleep_until(min(next_state, next_sync))

    def end(self, *, aborted: bool) -> None:
        """The last states, then ``end`` after any snapshot still being written."""
        self.states()
        record = {"clock_s": self.clock.now(), "kind": "end", "aborted": aborted}
        self._snapshot_worker.submit(self.writer.append, record, sync=True)


def start_record(*, mission, out_dir: Path, origin_unix_s: float, speedup: float, sim: bool,
                 connections: dict[int, str], sim_pids: dict[int, int],
                 fleet_ids: list[int]) -> dict[str, Any]:
    """The ``start`` record; the mission file is copied into ``out_dir`` beside it."""
    import hashlib

    text = Path(mission.path).read_bytes()
    (out_dir / "mission.toml").write_bytes(text)
    return {"kind": "start", "v": 1, "mission": mission.name,
            "mission_path": str(Path(mission.path).resolve()),
            "mission_sha256": hashlib.sha256(text).hexdigest(),
            "origin_unix_s": origin_unix_s, "speedup": speedup, "sim": sim,
            "vehicles": [v.id for v in mission.vehicles], "fleet": fleet_ids,
            "connections": {str(k): v for k, v in connections.items()},
            "sim_pids": {str(k): v for k, v in sim_pids.items()},
            "snapshot_period_s": mission.run.snapshot_period_s}
