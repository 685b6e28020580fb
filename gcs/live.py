"""Live progress of ``gcs run``: redrawn in place on a terminal, a plain line log otherwise.

Shows targets found, coverage (share of the map any vehicle has looked at), mission
time, and each vehicle's phase, flight mode and battery, with a warning on a vehicle whose
setpoint stream falls behind (an interval of more than three periods among its last
setpoints, :meth:`gcs.deadlines.StreamStats.behind_s`).
"""

from __future__ import annotations

import sys
from typing import TextIO

import numpy as np


class LiveStatus:
    def __init__(self, stream: TextIO | None = None, *, log_every_s: float = 30.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.log_every_s = log_every_s
        self._lines = 0
        self._next_log_s = 0.0
        self._last_phases: dict[int, str] = {}

    def snapshot(self, runner, result) -> tuple[str, list[str]]:
        agents = result.agents
        if not agents:
            return "starting", []
        found: set[int] = set()
        for a in agents:
            found |= {d.key for d in a.record.detections}
        observed = np.logical_or.reduce([a.searcher.belief.observed for a in agents])
        total = len(result.scene.targets_xy_m)
        t = runner.clock.now() - agents[0]._t0 if agents[0]._t0 is not None else 0.0
        head = (f"t {t:6.0f} s  found {len(found)}/{total or '?'}  "
                f"coverage {float(np.mean(observed)):4.0%}")
        rows = []
        for a in agents:
            s = a.ap.state
            batt = "--" if s.battery_fraction is None else f"{s.battery_fraction:3.0%}"
            mode = a.ap.mode_name(s) if s.heartbeat_t_s is not None else "-"
            err = f"  {a.record.error}" if a.record.error else ""
            late = a.stream_stats.behind_s(runner.clock.now()) if a._streaming else None
            if late is not None:
                err = f"  SETPOINTS BEHIND: gap {late:.1f} s{err}"
            rows.append(f"  vehicle {a.cfg.vehicle_id:>3} {a.ap.name:<9} {a.record.phase:<10} "
                        f"{mode:<14} battery {batt}{'  armed' if s.armed else ''}{err}")
        return head, rows

    def update(self, runner, result) -> None:
        head, rows = self.snapshot(runner, result)
        if self.tty:
            if self._lines:
                self.stream.write(f"\x1b[{self._lines}F")
            for line in [head, *rows]:
                self.stream.write("\x1b[2K" + line[:160] + "\n")
            self._lines = 1 + len(rows)
            self.stream.flush()
            return
        phases = {a.cfg.vehicle_id: a.record.phase for a in result.agents}
        t = runner.clock.now()
        if phases != self._last_phases or t >= self._next_log_s:
            self._last_phases = phases
            self._next_log_s = t + self.log_every_s
            self.stream.write(head + " | " + "; ".join(r.strip() for r in rows) + "\n")
            self.stream.flush()

    def close(self) -> None:
        self.stream.flush()
