"""The safety envelope: the one place every setpoint passes before it is sent.

Rules, in order, each counted per setpoint in ``counts`` under its kind:

1. ``nonfinite``: NaN or inf anywhere in position, velocity or acceleration: refused;
   a hold (zero velocity and acceleration) at the last setpoint that passed, or at the
   vehicle's position when none did, goes through the other rules instead.
2. ``separation``: the roundabout rule of :mod:`gcs.safety.separation` (yield by going
   round, move apart when inside, hold if neither keeps the distance).
3. ``fence``: a position outside the geofence polygon, or within its margin, moves to
   the nearest point at least the margin inside; the velocity and acceleration lose
   their outward part at the limits it touches, so the vehicle stops at the fence
   instead of tracking a feed-forward that carries it out.
4. ``altitude``: the altitude (metres above home) is clamped to [min, max], and vertical
   velocity and acceleration pointing further out are dropped.
5. ``speed`` and ``accel``: a velocity or acceleration vector longer than the vehicle's
   limit is scaled down to it, keeping its direction.

A rule built with ``None`` is off. The envelope is pure computation (no clock, no
logging): the caller logs the corrections it returns (:class:`CorrectionLog`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.safety.fence import Fence
from gcs.safety.separation import OwnTrack, Peer, separate, violates

KINDS = ("nonfinite", "fence", "altitude", "speed", "accel", "separation")
#: a limit exceeded by less than this share is floating-point noise, not a violation
LIMIT_REL_TOL = 1e-6
#: the limits the separation rule assumes when the envelope has none (the paper's)
DEFAULT_VMAX_MPS = 2.0
DEFAULT_AMAX_MPS2 = 2.0


@dataclass(frozen=True)
class Setpoint:
    """Scene ENU: x east, y north (m), z up as the altitude above home (m); velocity and
    acceleration on the same axes."""

    p_m: np.ndarray
    v_mps: np.ndarray
    a_mps2: np.ndarray

    @classmethod
    def of(cls, p, v, a) -> Setpoint:
        return cls(*(np.array(x, dtype=np.float64).reshape(3) for x in (p, v, a)))

    @classmethod
    def hold(cls, p) -> Setpoint:
        return cls.of(p, np.zeros(3), np.zeros(3))

    def finite(self) -> bool:
        return all(map(math.isfinite, (*self.p_m.tolist(), *self.v_mps.tolist(),
                                       *self.a_mps2.tolist())))


@dataclass(frozen=True)
class Correction:
    kind: str
    what: str


@dataclass(frozen=True)
class Checked:
    """What to send (None: nothing safe is known yet) and what was corrected."""

    setpoint: Setpoint | None
    corrections: tuple[Correction, ...] = ()

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(c.kind for c in self.corrections)


def _drop_outward(x: np.ndarray, normals: Sequence[np.ndarray]) -> np.ndarray:
    """The nearest vector to ``x`` with no component along any of the outward normals
    (a projection onto the cone of directions that stay inside)."""
    if all(float(np.dot(x, n)) <= 0 for n in normals):
        return x
    cands = [x - float(np.dot(x, n)) * n for n in normals if float(np.dot(x, n)) > 0]
    cands.append(np.zeros_like(x))
    ok = [c for c in cands if all(float(np.dot(c, n)) <= 1e-12 for n in normals)]
    return min(ok, key=lambda c: float(np.hypot(*(c - x))))


def _clip_norm(x: np.ndarray, limit: float) -> tuple[np.ndarray, float]:
    n = math.sqrt(sum(c * c for c in x.tolist()))
    if n <= limit * (1.0 + LIMIT_REL_TOL):
        return x, n
    return x * (limit / n), n


class SafetyEnvelope:
    """One vehicle's envelope; ``counts`` per kind, ``last`` the last setpoint it passed."""

    def __init__(self, *, vehicle_id: int, fence: Fence | None = None,
                 min_alt_m: float | None = None, max_alt_m: float | None = None,
                 vmax_mps: float | None = None, amax_mps2: float | None = None,
                 min_separation_m: float | None = None, tick_s: float = 0.1) -> None:
        self.vehicle_id = vehicle_id
        self.fence = fence
        self.min_alt_m, self.max_alt_m = min_alt_m, max_alt_m
        self.vmax_mps, self.amax_mps2 = vmax_mps, amax_mps2
        self.min_separation_m = min_separation_m
        #: the limits peers are assumed to fly with (the step out of a disc, the buffer)
        self.separation_vmax_mps = vmax_mps if vmax_mps is not None else DEFAULT_VMAX_MPS
        self.separation_amax_mps2 = amax_mps2 if amax_mps2 is not None else DEFAULT_AMAX_MPS2
        self.tick_s = tick_s
        self.counts = dict.fromkeys(KINDS, 0)
        self.last: Setpoint | None = None
        self.track = OwnTrack()

    def check(self, sp: Setpoint, *, now_s: float | None = None,
              own_m: np.ndarray | None = None,
              own_v_mps: np.ndarray | None = None, own_t_s: float | None = None,
              peers: Sequence[Peer] = ()) -> Checked:
        """The setpoint to send instead of ``sp`` at ``now_s`` (mission time; None: no
        separation, as before the search). ``own_m``: where the vehicle is (x, y, altitude;
        at ``own_t_s``, default now), with its velocity ``own_v_mps``, for the separation
        rule and the hold of a refused setpoint; ``peers``: the predicted peers
        (:func:`gcs.safety.separation.predict`)."""
        fixes: list[Correction] = []
        own = None if own_m is None else np.asarray(own_m, dtype=np.float64).reshape(3)
        if own is not None and not np.isfinite(own).all():
            own = None
        if own is not None and now_s is not None:
            ov = np.zeros(2) if own_v_mps is None else np.asarray(own_v_mps, float)[:2]
            self.track.add(now_s if own_t_s is None else own_t_s, own[:2],
                           ov if np.isfinite(ov).all() else np.zeros(2))
        if not sp.finite():
            bad = [n for n, x in (("position", sp.p_m), ("velocity", sp.v_mps),
                                  ("acceleration", sp.a_mps2)) if not np.isfinite(x).all()]
            if self.last is not None:
                sp, where = Setpoint.hold(self.last.p_m), "the last safe setpoint"
            elif own is not None:
                sp, where = Setpoint.hold(own), "the vehicle's position"
            else:
                fix = Correction("nonfinite", "refused, and nothing safe is known: nothing sent")
                self._count([fix])
                return Checked(None, (fix,))
            fixes.append(Correction("nonfinite", f"refused (not finite: {', '.join(bad)}); "
                                                 f"holding at {where}"))
        p, v, a = sp.p_m.copy(), sp.v_mps.copy(), sp.a_mps2.copy()
        sep_on = (self.min_separation_m is not None and own is not None and now_s is not None
                  and len(peers) > 0)
        if sep_on:
            xy, v[:2], a[:2], action, who = separate(
                self.vehicle_id, now_s, own[:2], p[:2], v[:2], a[:2], peers,
                vmax_mps=self.separation_vmax_mps, tick_s=self.tick_s, track=self.track)
            if action is not None:
                p[:2] = xy
                fixes.append(Correction("separation", f"{action} (vehicle {who})"))
        if self.fence is not None:
            p, v, a = self._fence(p, v, a, fixes)
        if self.min_alt_m is not None or self.max_alt_m is not None:
            p, v, a = self._altitude(p, v, a, fixes)
        if sep_on and fixes:  # untouched, the step keeps clear of every disc (separate)
            who = violates(own[:2], p[:2], peers)
            if who is not None:
                p, v, a = np.array([own[0], own[1], p[2]]), np.zeros(3), np.zeros(3)
                if self.fence is not None:
                    p[:2] = self.fence.project(p[:2])[0]
                if not any(f.kind == "separation" for f in fixes):
                    fixes.append(Correction("separation", f"hold (vehicle {who})"))
                else:
                    fixes = [f if f.kind != "separation" else
                             Correction("separation", f"hold (vehicle {who})") for f in fixes]
        if self.vmax_mps is not None:
            v, n = _clip_norm(v, self.vmax_mps)
            if n > self.vmax_mps * (1.0 + LIMIT_REL_TOL):
                fixes.append(Correction("speed", f"{n:.2f} m/s clipped to {self.vmax_mps:g}"))
        if self.amax_mps2 is not None:
            a, n = _clip_norm(a, self.amax_mps2)
            if n > self.amax_mps2 * (1.0 + LIMIT_REL_TOL):
                fixes.append(Correction("accel", f"{n:.2f} m/s^2 clipped to "
                                                 f"{self.amax_mps2:g}"))
        out = sp if not fixes else Setpoint(p, v, a)
        self._count(fixes)
        self.last = out
        return Checked(out, tuple(fixes))

    def _count(self, fixes: Sequence[Correction]) -> None:
        for kind in {f.kind for f in fixes}:
            self.counts[kind] += 1

    def _fence(self, p, v, a, fixes):
        q, normals = self.fence.project(p[:2])
        if not normals:
            return p, v, a
        fixes.append(Correction("fence", f"({p[0]:.2f}, {p[1]:.2f}) moved "
                                         f"{float(np.hypot(*(q - p[:2]))):.2f} m inside, to "
                                         f"({q[0]:.2f}, {q[1]:.2f})"))
        p = p.copy()
        p[:2] = q
        v[:2] = _drop_outward(v[:2], normals)
        a[:2] = _drop_outward(a[:2], normals)
        return p, v, a

    def _altitude(self, p, v, a, fixes):
        lo = -np.inf if self.min_alt_m is None else self.min_alt_m
        hi = np.inf if self.max_alt_m is None else self.max_alt_m
        z = float(p[2])
        if lo <= z <= hi:
            return p, v, a
        p = p.copy()
        p[2] = min(max(z, lo), hi)
        sign = -1.0 if z < lo else 1.0  # the way out
        for x in (v, a):
            if x[2] * sign > 0:
                x[2] = 0.0
        fixes.append(Correction("altitude", f"{z:.2f} m clamped to {p[2]:g} m"))
        return p, v, a


class CorrectionLog:
    """Log corrections, one line each, at most one line per kind every ``period_s``
    (the first at once; later lines say how many were not logged in between)."""

    def __init__(self, logger: logging.Logger, prefix: str, period_s: float = 10.0) -> None:
        self.logger, self.prefix, self.period_s = logger, prefix, period_s
        self._next: dict[str, float] = {}
        self._quiet: dict[str, int] = {}

    def note(self, now_s: float, corrections: Sequence[Correction]) -> None:
        for c in corrections:
            if now_s < self._next.get(c.kind, -np.inf):
                self._quiet[c.kind] = self._quiet.get(c.kind, 0) + 1
                continue
            more = self._quiet.pop(c.kind, 0)
            tail = f" (+{more} more since the last line)" if more else ""
            self.logger.warning("%s: safety: %s: %s%s", self.prefix, c.kind, c.what, tail)
            self._next[c.kind] = now_s + self.period_s
