"""Setpoint stream deadlines: the intervals between a vehicle's setpoints, in mission time.

The autopilot is the judge of a late stream: PX4 leaves offboard control when no
setpoint is newer than ``COM_OF_LOSS_T`` (default 1 s; PX4-Autopilot
``src/modules/commander/HealthAndArmingChecks/checks/offboardCheck.cpp``), ArduCopter
stops following a velocity target older than ``GUID_TIMEOUT`` (default 3 s; ardupilot
``ArduCopter/mode_guided.cpp``, ``ModeGuided::velaccel_control_run``). A stream that
keeps its deadlines has intervals of one period; :class:`StreamStats` keeps them all
and summarises them for the report, the progress line and the end-of-run verdict.
"""

from __future__ import annotations

import math

import numpy as np

#: an interval longer than this (mission time) is a gap, counted in the report
GAP_S = 0.5
#: the progress line warns about a vehicle whose last ``RECENT`` intervals hold one
#: longer than ``BEHIND_PERIODS`` periods
BEHIND_PERIODS = 3.0
RECENT = 50


class StreamStats:
    """Every interval between consecutive setpoints sent to one vehicle."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.intervals: list[float] = []
        #: clock time at which the longest interval ended
        self.worst_end_s: float | None = None
        self._worst = 0.0
        self._last: float | None = None

    def sent(self, t_s: float) -> None:
        """A setpoint went out at mission clock time ``t_s``."""
        if self._last is not None:
            self._interval(t_s - self._last, t_s)
        self._last = t_s

    def _interval(self, d: float, end_s: float) -> None:
        if self.worst_end_s is None or d > self._worst:
            self.worst_end_s, self._worst = end_s, d
        self.intervals.append(d)

    def pause(self, now_s: float) -> None:
        """The stream stops on purpose at ``now_s`` (the vehicle returns, or the link is
        down): a setpoint overdue by then is a gap, closed now; the next setpoint starts
        a new run."""
        if self._last is not None and now_s - self._last > self.period_s:
            self._interval(now_s - self._last, now_s)
        self._last = None

    def behind_s(self, now_s: float) -> float | None:
        """The longest recent interval, the time since the last setpoint included, when
        it exceeds ``BEHIND_PERIODS`` periods; None while the stream keeps up."""
        if self._last is None:
            return None
        worst = max([now_s - self._last, *self.intervals[-RECENT:]])
        return worst if worst > BEHIND_PERIODS * self.period_s else None

    def summary(self, t0_s: float = 0.0) -> dict:
        """p50, p99, max and the gaps over ``GAP_S`` (mission time), the count, and when
        the longest interval ended (``max_end_t_s``, clock time less ``t0_s``)."""
        x = np.asarray(self.intervals, dtype=float)
        if x.size == 0:
            return {"period_s": self.period_s, "n": 0, "p50_s": None, "p99_s": None,
                    "max_s": None, "max_end_t_s": None, "gaps_over_0_5_s": 0}
        return {"period_s": self.period_s, "n": int(x.size),
                "p50_s": float(np.percentile(x, 50)), "p99_s": float(np.percentile(x, 99)),
                "max_s": float(x.max()), "max_end_t_s": self.worst_end_s - t0_s,
                "gaps_over_0_5_s": int((x > GAP_S).sum())}


def verdict(speedup: float, streams: dict[int, dict]) -> str | None:
    """One line when some vehicle's stream slipped past what its autopilot tolerates.

    ``streams``: {vehicle id: its :meth:`StreamStats.summary` with ``tolerance_param``
    and ``tolerance_s`` (None: no limit)}. The largest speed-up that would have held
    scales the measured worst gap (wall time = mission time / speed-up) to the
    tolerance."""
    worst = None
    for vid, s in streams.items():
        tol_s = s["tolerance_s"]
        if s["max_s"] is None or tol_s is None or s["max_s"] <= tol_s:
            continue
        ratio = s["max_s"] / tol_s
        if worst is None or ratio > worst[0]:
            worst = (ratio, vid, s)
    if worst is None:
        return None
    ratio, vid, s = worst
    param, tol_s = s["tolerance_param"], s["tolerance_s"]
    held = math.floor(10.0 * speedup / ratio) / 10.0
    return (f"the setpoint stream did not keep up at speed-up {speedup:g}: vehicle {vid}'s "
            f"gaps reached {s['max_s']:.2f} s of mission time (p99 {s['p99_s']:.2f} s), "
            f"past the {tol_s:g} s its autopilot tolerates ({param}); the measured gaps "
            f"would have held up to speed-up {held:g}")
