"""Minimum separation between vehicles: a deterministic roundabout rule.

Each vehicle applies it on its own, to its own setpoint, from the latest state it heard
from each peer, extrapolated to now (``predict``). Around a peer's predicted position q
lies a guard disc of radius ``R = min_separation_m + buffer``; the buffer is what the
peer may have strayed from its prediction (it grows with the age of its state). With d
the step the setpoint asks for (setpoint minus the vehicle's position):

- a step that would enter the disc, or any step toward the peer within ``BAND_M`` of
  the disc, loses its inward (radial) part, and that part is turned counter-clockwise
  around the peer, added to the step's own sideways part (the step gets no longer):
  the vehicle yields by going round. Both vehicles of a pair turn the same way round each other, so
  two vehicles meeting head-on each keep right and pass; nobody waits for the other;
- a vehicle already inside the disc (they started close, or a peer came at it) moves
  out radially, at most one tick at full speed per setpoint, rather than freezing;
- if a step still ends inside a disc, and deeper than the vehicle is now (several
  peers, or the fence pushed it back), the vehicle holds where it is, with zero
  velocity: it waits (``violates``, applied by the envelope after the fence).

"Radial" is the direction between the two vehicles at the time of the peer's state:
this vehicle's own position then (its track, ``OwnTrack``) minus the peer's, both moved
on by their velocities then. Both vehicles of a pair compute it from the same moment,
so they get exactly opposite directions even when their states are equally old, and
two vehicles on top of each other part along x (the lower id to the west) instead of
fleeing together from where the other was. Velocity is turned with the step;
acceleration loses its inward part. Setpoints whose step keeps away from every disc
pass unchanged, bit for bit.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

#: a peer's velocity is trusted for this long; an older state is not extrapolated further
EXTRAPOLATE_MAX_S = 1.0
#: the smallest buffer beyond min_separation_m (tracking lag, telemetry age)
MIN_BUFFER_M = 1.0
#: a state older than this is not separated from: where the peer is is no longer known
MAX_AGE_S = 2.0
#: a state is taken to be at most this much older than the time since it arrived (agents
#: in different processes start their mission clocks at different moments)
MAX_TRANSIT_S = 1.0
#: within this of a disc, a step toward the peer is turned round it already, so that a
#: vehicle never alternates between stepping in (the peer's prediction lags) and going round
BAND_M = 1.0


@dataclass(frozen=True, kw_only=True)
class Peer:
    """A peer's state (position and velocity at ``then_s`` on this vehicle's clock), its
    predicted position now, and the guard radius around that."""

    id: int
    p_xy_m: np.ndarray
    v_xy_mps: np.ndarray
    then_s: float
    q_xy_m: np.ndarray
    radius_m: float


class OwnTrack:
    """This vehicle's recent positions and velocities, to look up where it was when a
    peer's state was taken."""

    def __init__(self, keep_s: float = MAX_AGE_S + MAX_TRANSIT_S + 1.0) -> None:
        self.keep_s = keep_s
        self._samples: deque[tuple[float, np.ndarray, np.ndarray]] = deque()

    def add(self, t_s: float, p_xy_m: np.ndarray, v_xy_mps: np.ndarray) -> None:
        if self._samples and t_s <= self._samples[-1][0]:
            if t_s < self._samples[-1][0]:
                return  # out of order: keep the track monotonic
            self._samples.pop()
        self._samples.append((t_s, np.array(p_xy_m, dtype=np.float64),
                              np.array(v_xy_mps, dtype=np.float64)))
        while self._samples and self._samples[0][0] < t_s - self.keep_s:
            self._samples.popleft()

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The last sample at or before ``t_s`` moved on by its velocity to ``t_s`` (the
        first sample, if all are later); None if the track is empty."""
        if not self._samples:
            return None
        best = self._samples[0]
        for sample in self._samples:
            if sample[0] > t_s + 1e-9:
                break
            best = sample
        t0, p, v = best
        return p + max(t_s - t0, 0.0) * v, v


def state_age_s(now_s: float, t_s: float, heard_s: float) -> float:
    """A state's age from its time stamp, but at least the time since it arrived and at
    most MAX_TRANSIT_S more than that."""
    since = max(now_s - heard_s, 0.0)
    return min(max(now_s - t_s, since), since + MAX_TRANSIT_S)


def predict(heard: Iterable[tuple], now_s: float, *, min_separation_m: float,
            amax_mps2: float) -> list[Peer]:
    """Peers from ``(state, heard_s)`` pairs (``PeerState``-like: id, t_s, p_xy_m,
    v_xy_mps; heard_s: when it arrived), extrapolated to ``now_s`` along their velocity
    (for at most EXTRAPOLATE_MAX_S), sorted by id. States that are not finite, or older
    than MAX_AGE_S, are left out. The buffer is the larger of MIN_BUFFER_M and how far
    a peer accelerating at ``amax_mps2`` strays from the straight line in the state's age,
    amax age^2 / 2 (at the maximum age, 4 m at 2 m/s^2)."""
    out = []
    for s, heard_s in heard:
        px, py = np.asarray(s.p_xy_m, dtype=np.float64).tolist()
        vx, vy = np.asarray(s.v_xy_mps, dtype=np.float64).tolist()
        if not all(map(math.isfinite, (px, py, vx, vy, float(s.t_s), float(heard_s)))):
            continue
        age = state_age_s(now_s, s.t_s, heard_s)
        if age > MAX_AGE_S:
            continue
        ahead = min(age, EXTRAPOLATE_MAX_S)
        buffer = max(MIN_BUFFER_M, 0.5 * amax_mps2 * age * age)
        out.append(Peer(id=s.id, p_xy_m=np.array([px, py]), v_xy_mps=np.array([vx, vy]),
                        then_s=now_s - age, q_xy_m=np.array([px + ahead * vx, py + ahead * vy]),
                        radius_m=min_separation_m + buffer))
    return sorted(out, key=lambda peer: peer.id)


def _dist_to_segment(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    den = float(np.dot(ab, ab))
    t = 0.0 if den <= 0 else min(max(float(np.dot(q - a, ab)) / den, 0.0), 1.0)
    return float(np.hypot(*(a + t * ab - q)))


def _radial(own_id: int, peer: Peer, now_s: float, p: np.ndarray,
            track: OwnTrack | None) -> np.ndarray:
    """Unit vector from the peer to this vehicle, from both states at the peer's moment."""
    then = None if track is None else track.at(peer.then_s)
    if then is None:
        r = p - peer.q_xy_m
    else:
        ahead = min(now_s - peer.then_s, EXTRAPOLATE_MAX_S)
        r = (then[0] - peer.p_xy_m) + ahead * (then[1] - peer.v_xy_mps)
    n = float(np.hypot(*r))
    if n > 1e-9:
        return r / n
    # on top of each other: part along x, the lower id to the west
    return np.array([-1.0, 0.0]) if own_id < peer.id else np.array([1.0, 0.0])


def _turn(x: np.ndarray, u: np.ndarray, t: np.ndarray, radial_min: float) -> np.ndarray:
    """x with its inward (radial) part turned counter-clockwise (added to its tangential
    part) and its radial part at least ``radial_min``, no longer than x (or than that
    radial part)."""
    xr, xt = float(np.dot(x, u)), float(np.dot(x, t))
    radial = max(xr, radial_min)
    length = max(float(np.hypot(*x)), radial)
    budget = np.sqrt(max(length * length - radial * radial, 0.0))
    return radial * u + min(max(xt + max(-xr, 0.0), -budget), budget) * t


def separate(own_id: int, now_s: float, p_xy_m: np.ndarray, s_xy_m: np.ndarray,
             v_xy_mps: np.ndarray, a_xy_mps2: np.ndarray, peers: Iterable[Peer], *,
             vmax_mps: float, tick_s: float, track: OwnTrack | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, str | None, int | None]:
    """(setpoint, velocity, acceleration, action, peer id): action is None (unchanged),
    "yield" (turned round a peer) or "apart" (moving out of a peer's disc, at most
    ``vmax_mps`` for ``tick_s`` per setpoint). ``p_xy_m`` is where the vehicle is."""
    p = np.asarray(p_xy_m, dtype=np.float64)
    s, v, a = (np.asarray(x, dtype=np.float64) for x in (s_xy_m, v_xy_mps, a_xy_mps2))
    action, who = None, None
    step = math.hypot(float(s[0] - p[0]), float(s[1] - p[1]))
    for peer in peers:
        rho = math.hypot(float(p[0] - peer.q_xy_m[0]), float(p[1] - peer.q_xy_m[1]))
        if rho >= peer.radius_m + BAND_M + step:
            continue  # out of reach of this step: the common case, decided cheaply
        inside = rho < peer.radius_m
        enters = not inside and _dist_to_segment(peer.q_xy_m, p, s) < peer.radius_m
        if not (inside or enters or rho < peer.radius_m + BAND_M):
            continue
        u = _radial(own_id, peer, now_s, p, track)
        if not (inside or enters) and float(np.dot(s - p, u)) >= 0:
            continue  # near the disc but stepping away from the peer
        t = np.array([-u[1], u[0]])
        out = min(peer.radius_m - rho, vmax_mps * tick_s) if inside else 0.0
        s = p + _turn(s - p, u, t, out)
        v = _turn(v, u, t, out / tick_s if tick_s > 0 else 0.0)
        a = a - min(float(np.dot(a, u)), 0.0) * u
        if action != "apart":
            action, who = ("apart" if inside else "yield"), peer.id
    return s, v, a, action, who


def violates(p_xy_m: np.ndarray, s_xy_m: np.ndarray, peers: Iterable[Peer]) -> int | None:
    """The first peer whose disc the setpoint enters, or ends deeper in than the vehicle
    is now (None: the setpoint keeps its distance from every peer)."""
    p, s = np.asarray(p_xy_m, dtype=np.float64), np.asarray(s_xy_m, dtype=np.float64)
    for peer in peers:
        now = float(np.hypot(*(p - peer.q_xy_m)))
        then = float(np.hypot(*(s - peer.q_xy_m)))
        if then < min(peer.radius_m, now) - 1e-9:
            return peer.id
    return None
