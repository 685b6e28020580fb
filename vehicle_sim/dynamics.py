"""A multicopter as a point mass with a cascaded tracking controller.

Frame: MAVLink local NED (x north, y east, z down, metres from the vehicle's home).
The controller follows any mix of position, velocity and acceleration targets, per
axis (what MAVLink's ``type_mask`` can express):

- an axis with a position target flies toward it with speed ``min(kp*e, sqrt(2*a*e))``
  (no overshoot under the acceleration limit), plus the velocity target as feed-forward;
- an axis with only a velocity target tracks that velocity;
- an axis with only an acceleration target gets that acceleration;
- an axis with nothing holds zero velocity.

Horizontal speed and acceleration are limited as vectors, vertical ones per direction.
Wind (optional) pushes with an acceleration proportional to the wind speed (the drag
the attitude controller already balances at zero wind is folded into the controller);
a disturbance observer (the low-passed difference between commanded and achieved
acceleration) cancels the push. Disarmed motors give no thrust: the vehicle falls to the
ground (z = 0) and stops there. Physics steps take ``dt_s``; nothing here reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_MPS2 = 9.80665
Vec3 = tuple[float, float, float]
OptVec3 = tuple[float | None, float | None, float | None]


@dataclass(frozen=True, kw_only=True)
class Limits:
    vmax_xy_mps: float = 5.0
    vmax_up_mps: float = 3.0
    vmax_down_mps: float = 1.5
    amax_xy_mps2: float = 3.0
    amax_z_mps2: float = 4.0
    yaw_rate_max_radps: float = math.radians(90.0)


@dataclass(frozen=True, kw_only=True)
class Setpoint:
    """What to track, in local NED; ``None`` marks an ignored part (per axis)."""

    pos_ned_m: OptVec3 = (None, None, None)
    vel_ned_mps: OptVec3 = (None, None, None)
    acc_ned_mps2: OptVec3 = (None, None, None)
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None
    #: optional tighter limits for this setpoint (takeoff and landing speeds)
    vmax_xy_mps: float | None = None
    vmax_up_mps: float | None = None
    vmax_down_mps: float | None = None


@dataclass(frozen=True, kw_only=True)
class KinematicState:
    """A snapshot of the true state (no sensor noise)."""

    pos_ned_m: Vec3
    vel_ned_mps: Vec3
    acc_ned_mps2: Vec3
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_radps: float
    on_ground: bool

    @property
    def alt_m(self) -> float:
        """Height above home (metres, up positive)."""
        return -self.pos_ned_m[2]

    @property
    def speed_mps(self) -> float:
        return math.sqrt(sum(v * v for v in self.vel_ned_mps))


def _axis_speed(err_m: float, kp: float, a_mps2: float) -> float:
    """Speed toward a position error: linear near zero, sqrt (constant deceleration) far."""
    e = abs(err_m)
    return min(kp * e, math.sqrt(2.0 * a_mps2 * e))


def _clip_norm2(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > limit > 0:
        return x * limit / n, y * limit / n
    return x, y


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PointMass:
    """The vehicle's true kinematics; :meth:`step` advances it by ``dt_s``."""

    KP_POS = 1.0  # 1/s, position loop gain near the target
    KV = 3.0  # 1/s, velocity loop gain
    OBSERVER_TAU_S = 1.0  # time constant of the disturbance (wind) estimate
    DRAG_PER_S = 0.3  # wind push per m/s of wind, 1/s

    def __init__(self, *, limits: Limits, pos_ned_m: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float = 0.0):
        self.limits = limits
        self.pos = list(pos_ned_m)
        self.vel = [0.0, 0.0, 0.0]
        self.acc = [0.0, 0.0, 0.0]
        self.yaw = yaw_rad
        self.yaw_rate = 0.0
        self._d_hat = [0.0, 0.0, 0.0]
        self.on_ground = pos_ned_m[2] >= 0.0

    def step(self, dt_s: float, sp: Setpoint | None, *, armed: bool,
             wind_ned_mps: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Advance by ``dt_s``. ``sp`` None (or disarmed) means motors idle."""
        if armed and sp is not None:
            a_cmd = self._control(dt_s, sp)
            self._yaw_step(dt_s, sp)
        else:
            a_cmd = [0.0, 0.0, 0.0 if self.on_ground else G_MPS2]
            self._d_hat = [0.0, 0.0, 0.0]
            self.yaw_rate = 0.0
        push = [0.0 if self.on_ground else self.DRAG_PER_S * w for w in wind_ned_mps]
        acc = [a + d for a, d in zip(a_cmd, push, strict=True)]
        gain = min(1.0, dt_s / self.OBSERVER_TAU_S)
        self._d_hat = [h + gain * (d - h) for h, d in zip(self._d_hat, push, strict=True)]
        for k in range(3):
            self.vel[k] += acc[k] * dt_s
            self.pos[k] += self.vel[k] * dt_s
        self.acc = acc
        self._ground_contact(a_cmd)

    def _ground_contact(self, a_cmd: list[float]) -> None:
        if self.pos[2] >= 0.0:
            self.pos[2] = 0.0
            if self.vel[2] > 0.0 or a_cmd[2] >= 0.0:
                self.on_ground = True
                self.vel = [0.0, 0.0, 0.0]
                self.acc = [0.0, 0.0, 0.0]
                self._d_hat = [0.0, 0.0, 0.0]
                return
        self.on_ground = False

    def _control(self, dt_s: float, sp: Setpoint) -> list[float]:
        lim = self.limits
        vxy = min(lim.vmax_xy_mps, sp.vmax_xy_mps or math.inf)
        vup = min(lim.vmax_up_mps, sp.vmax_up_mps or math.inf)
        vdn = min(lim.vmax_down_mps, sp.vmax_down_mps or math.inf)
        v_des: list[float | None] = [None, None, None]
        for k in range(3):
            p, v = sp.pos_ned_m[k], sp.vel_ned_mps[k]
            if p is not None:
                if not math.isfinite(p):
                    v_des[k] = 0.0
                    continue
                err = p - self.pos[k]
                a_lim = lim.amax_xy_mps2 if k < 2 else lim.amax_z_mps2
                v_des[k] = math.copysign(_axis_speed(err, self.KP_POS, 0.8 * a_lim), err)
                v_des[k] += v if v is not None else 0.0
            elif v is not None:
                v_des[k] = v
            elif sp.acc_ned_mps2[k] is None:
                v_des[k] = 0.0
        # horizontal position errors are limited as a vector, not per axis
        if v_des[0] is not None and v_des[1] is not None:
            v_des[0], v_des[1] = _clip_norm2(v_des[0], v_des[1], vxy)
        if v_des[2] is not None:
            v_des[2] = min(max(v_des[2], -vup), vdn)
        a = [0.0, 0.0, 0.0]
        for k in range(3):
            ff = sp.acc_ned_mps2[k] or 0.0
            vd = v_des[k]
            if vd is None:
                a[k] = ff
                continue
            ev = vd - self.vel[k]
            a[k] = ff + self.KV * ev - self._d_hat[k]
        a[0], a[1] = _clip_norm2(a[0], a[1], lim.amax_xy_mps2)
        a[2] = min(max(a[2], -lim.amax_z_mps2), lim.amax_z_mps2)
        return a

    def _yaw_step(self, dt_s: float, sp: Setpoint) -> None:
        rmax = self.limits.yaw_rate_max_radps
        if sp.yaw_rad is not None and math.isfinite(sp.yaw_rad):
            err = _wrap_pi(sp.yaw_rad - self.yaw)
            rate = min(max(2.0 * err, -rmax), rmax)
        elif sp.yaw_rate_radps is not None and math.isfinite(sp.yaw_rate_radps):
            rate = min(max(sp.yaw_rate_radps, -rmax), rmax)
        else:
            rate = 0.0
        self.yaw_rate = rate
        self.yaw = _wrap_pi(self.yaw + rate * dt_s)

    def state(self) -> KinematicState:
        an, ae = self.acc[0], self.acc[1]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        ax_body, ay_body = c * an + s * ae, -s * an + c * ae
        return KinematicState(
            pos_ned_m=(self.pos[0], self.pos[1], self.pos[2]),
            vel_ned_mps=(self.vel[0], self.vel[1], self.vel[2]),
            acc_ned_mps2=(self.acc[0], self.acc[1], self.acc[2]),
            roll_rad=math.atan2(ay_body, G_MPS2),
            pitch_rad=-math.atan2(ax_body, G_MPS2),
            yaw_rad=self.yaw,
            yaw_rate_radps=self.yaw_rate,
            on_ground=self.on_ground,
        )


class Wind:
    """Optional seeded wind: a mean plus a first-order Gauss-Markov gust (NED, m/s)."""

    def __init__(self, *, mean_ne_mps: tuple[float, float] = (0.0, 0.0), gust_sd_mps: float = 0.0,
                 tau_s: float = 5.0, seed: int = 0) -> None:
        import random

        self.mean = mean_ne_mps
        self.gust_sd = gust_sd_mps
        self.tau_s = tau_s
        self._rng = random.Random(seed)
        self._g = [0.0, 0.0]

    def step(self, dt_s: float) -> Vec3:
        if self.gust_sd > 0:
            phi = math.exp(-dt_s / self.tau_s)
            q = self.gust_sd * math.sqrt(1.0 - phi * phi)
            self._g = [phi * g + q * self._rng.gauss(0.0, 1.0) for g in self._g]
        return (self.mean[0] + self._g[0], self.mean[1] + self._g[1], 0.0)
