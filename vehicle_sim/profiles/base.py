"""What every autopilot profile shares: arming, modes, takeoff/land/RTL, failsafes, home.

A profile subclass supplies the mode numbering, the parameter set, the rules for
entering modes, arming and accepting setpoints, its return altitude and its own
timeouts. :meth:`Autopilot.step` turns the current mode into a
:class:`~vehicle_sim.dynamics.Setpoint` for the point mass. Times are simulated seconds,
passed in; nothing here reads a clock.

Frames: the physics frame is NED metres from the vehicle's start point (its ground
point at power-on). ``home_ned_m`` (set once the estimator has a position, and again
at every arming, to the *measured* position) and ``origin_ned_m`` (the EKF origin,
fixed) are points in that frame; the MAVLink boundary (``telemetry``, ``setpoints``)
converts local positions to and from the origin. RTL and landing use home.

Estimator readiness follows simulator parameters (defaults measured on each SITL, see
the profiles): ``VSIM_EKF_ORIG_S`` (the EKF origin is set), ``VSIM_HOME_S`` (home is
first set, never before the origin), ``VSIM_EKF_GPS_S`` (the position estimate is
usable) and ``VSIM_PREARM_S`` (the checks that need no position pass).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum, IntEnum

from vehicle_sim.battery import Battery
from vehicle_sim.dynamics import Limits, PointMass, Setpoint
from vehicle_sim.geofence import Geofence
from vehicle_sim.outbox import Outbox
from vehicle_sim.params import ParamDef, ParamStore

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_SEVERITY
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6
ARM_FORCE_MAGIC = 21196
Vec3 = tuple[float, float, float]


class Mode(Enum):
    STABILIZE = "stabilize"  # ArduPilot's manual mode (no RC here: holds position in the air)
    POSCTL = "posctl"  # PX4 POSCTL (needs RC: never armable here)
    HOLD = "hold"  # PX4 AUTO.LOITER, ArduPilot LOITER
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF
    LAND = "land"
    RTL = "rtl"
    OFFBOARD = "offboard"  # PX4 OFFBOARD, ArduPilot GUIDED


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Action(IntEnum):
    NONE = 0
    WARN = 1
    HOLD = 2
    RTL = 3
    LAND = 4


_ACTION_RANK = {Mode.HOLD: 1, Mode.RTL: 2, Mode.LAND: 3}
_ACTION_MODE = {Action.HOLD: Mode.HOLD, Action.RTL: Mode.RTL, Action.LAND: Mode.LAND}


@dataclass(frozen=True, kw_only=True)
class RawTarget:
    """A setpoint message, already in the physics frame; None marks an ignored field."""

    type_mask: int
    pos_ned_m: tuple[float | None, float | None, float | None]
    vel_ned_mps: tuple[float | None, float | None, float | None]
    acc_ned_mps2: tuple[float | None, float | None, float | None]
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None

    @property
    def has_pos(self) -> bool:
        return any(v is not None for v in self.pos_ned_m)

    @property
    def has_vel(self) -> bool:
        return any(v is not None for v in self.vel_ned_mps)

    @property
    def has_acc(self) -> bool:
        return any(v is not None for v in self.acc_ned_mps2)

    def setpoint(self) -> Setpoint:
        return Setpoint(pos_ned_m=self.pos_ned_m, vel_ned_mps=self.vel_ned_mps,
                        acc_ned_mps2=self.acc_ned_mps2, yaw_rad=self.yaw_rad,
                        yaw_rate_radps=self.yaw_rate_radps)


@dataclass(frozen=True, kw_only=True)
class FlightConfig:
    """The profile's parameters, in generic SI terms."""

    limits: Limits
    takeoff_alt_m: float
    takeoff_speed_mps: float
    land_speed_mps: float
    fence_action: Action
    fence_alt_max_m: float
    fence_radius_m: float
    battery_action: Action
    battery_low_fraction: float
    gcs_loss_action: Action
    gcs_loss_timeout_s: float
    disarm_after_land_s: float
    disarm_preflight_s: float
    #: how long RTL waits above home before it lands
    rtl_loiter_s: float = 0.0
    #: RTL's horizontal speed (None: the normal limit)
    rtl_speed_mps: float | None = None


class Autopilot:
    """Flight logic shared by the profiles. Subclasses fill in the hooks below."""

    name = "base"
    mav_autopilot = 0
    param_bytewise = False
    setpoints_lift_off = True  # may an external setpoint take a landed, armed vehicle off?
    #: MAV_RESULT of a refused arm or disarm
    arm_refused_result = DENIED
    #: COMPONENT_ARM_DISARM param2 values that force
    force_magics: tuple[float, ...] = (float(ARM_FORCE_MAGIC),)

    def __init__(self, *, body: PointMass, battery: Battery,
                 fence_polygon_ned_m: tuple[tuple[float, float], ...] | None = None,
                 start_amsl_m: float = 0.0, origin_ned_m: Vec3 = (0.0, 0.0, 0.0),
                 measure: Callable[[], Vec3] | None = None) -> None:
        self.body = body
        self.battery = battery
        self.params = ParamStore(self.param_defs(), bytewise=self.param_bytewise)
        self.fence_polygon = fence_polygon_ned_m
        #: AMSL altitude of the physics frame's origin (the start point's ground)
        self.start_amsl_m = start_amsl_m
        #: the EKF origin in the physics frame (fixed)
        self.origin_ned_m: Vec3 = tuple(float(v) for v in origin_ned_m)  # type: ignore[assignment]
        self._measure = measure or (lambda: (self.body.pos[0], self.body.pos[1],
                                             self.body.pos[2]))
        self.outbox = Outbox()
        self.armed = False
        self.mode = self.initial_mode()
        self.landed_state = LandedState.ON_GROUND
        #: every status text sent (the newest 256), as (severity, text)
        self.statustexts: deque[tuple[int, str]] = deque(maxlen=256)
        self.target: RawTarget | None = None
        self.target_t_s = -math.inf
        self._goal: Setpoint | None = None
        self._rtl_phase = ""
        self._rtl_z_m = 0.0
        self._rtl_loiter_until_s = 0.0
        self._armed_t_s = 0.0
        self._ground_since_s: float | None = None
        self._airborne_since_arm = False
        self._gcs_heartbeat_t_s: float | None = None
        self._tripped: set[str] = set()
        self._goal_is_takeoff = False
        self.guidance: Setpoint | None = None
        #: which part of the geofence is breached now (None: inside, or not flying)
        self.fence_breach: str | None = None
        # estimator and readiness
        self.origin_valid = False
        self.position_valid = False
        self.home_ned_m: Vec3 | None = None
        self.home_set_count = 0
        #: the pre-arm checks pass (for the current mode), refreshed at 1 Hz
        self.prearm_ok = False
        self._prearm_next_s = 0.0

    # ----- hooks for the profiles -------------------------------------------------
    def param_defs(self) -> list[ParamDef]:
        raise NotImplementedError

    def initial_mode(self) -> Mode:
        raise NotImplementedError

    def config(self) -> FlightConfig:
        raise NotImplementedError

    def encode_mode(self) -> int:
        """custom_mode for HEARTBEAT."""
        raise NotImplementedError

    def decode_mode(self, base_mode: float, main: float, sub: float) -> Mode | None:
        """DO_SET_MODE parameters to a mode (None if unknown)."""
        raise NotImplementedError

    def decode_custom_mode(self, base_mode: int, custom_mode: int) -> Mode | None:
        """SET_MODE's (base_mode, custom_mode) to a mode (None if unknown)."""
        raise NotImplementedError

    def mode_refusal(self, t_s: float, mode: Mode) -> str | None:
        """Why this mode cannot be entered now (None if it can)."""
        return None

    def accept_target(self, raw: RawTarget) -> RawTarget | None:
        """The target as this autopilot understands it, or None if it rejects it."""
        raise NotImplementedError

    def takeoff(self, t_s: float, alt_param: float, relative: bool | None) -> int:
        raise NotImplementedError

    def profile_failsafes(self, t_s: float) -> None:
        """Profile-specific timeouts (offboard loss, guided timeout)."""

    def prearm_failure(self, t_s: float) -> str | None:
        """Why the pre-arm checks fail now, in the current mode (None: they pass)."""
        return None

    def arm_check_failure(self, t_s: float, force: bool) -> str | None:
        """Why an arm request is refused now (None: arm)."""
        if self.params["VSIM_ARM_DENY"] >= 1:
            return "refused (VSIM_ARM_DENY)"
        return None

    def rtl_return_alt_m(self, dist_m: float, alt_m: float) -> float:
        """The altitude above home RTL returns at, from ``dist_m`` horizontally away and
        ``alt_m`` above home."""
        raise NotImplementedError

    def on_origin_set(self) -> None:
        """The estimator just set its origin."""

    def on_position_valid(self) -> None:
        """The estimator's position just became usable."""

    def on_prearm_update(self, t_s: float, failure: str | None) -> None:
        """Called at each 1 Hz pre-arm refresh."""

    # ----- frames ------------------------------------------------------------------
    @property
    def home_or_start(self) -> Vec3:
        """Home, or the start point before home is set."""
        return self.home_ned_m if self.home_ned_m is not None else (0.0, 0.0, 0.0)

    def alt_above_home_m(self) -> float:
        return self.home_or_start[2] - self.body.pos[2]

    def set_home(self, pos_ned_m: Vec3) -> None:
        """Home is here now; every channel is told (``outbox`` item ``("home",)``)."""
        self.home_ned_m = (float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2]))
        self.home_set_count += 1
        self.outbox.post(("home",))

    # ----- inputs ---------------------------------------------------------------
    def note(self, severity: int, text: str) -> None:
        item = (severity, text[:50])
        self.statustexts.append(item)
        self.outbox.post(("text",) + item)

    def on_gcs_heartbeat(self, t_s: float) -> None:
        self._gcs_heartbeat_t_s = t_s
        self._tripped.discard("gcs")

    def on_target(self, t_s: float, raw: RawTarget) -> bool:
        """A setpoint message arrived; returns whether it was accepted."""
        target = self.accept_target(raw)
        if target is None:
            return False
        self.target, self.target_t_s = target, t_s
        if self.mode is Mode.OFFBOARD:
            self._goal, self._goal_is_takeoff = None, False
        return True

    def arm(self, t_s: float, arm: bool, force: bool) -> int:
        """COMPONENT_ARM_DISARM; ``force``: param2 was the force magic number."""
        self._estimator(t_s)
        if arm == self.armed:
            return ACCEPTED
        if not arm:
            if not self.body.on_ground and not force:
                text = self.disarm_denied_text()
                if text:
                    self.note(SEV_CRITICAL, text)
                return self.arm_refused_result
            self._disarm("commanded")
            return ACCEPTED
        if not self.body.on_ground:
            return self.arm_refused_result
        refusal = self.arm_check_failure(t_s, force)
        if refusal is not None:
            self.note(SEV_CRITICAL, refusal)
            return self.arm_refused_result
        self.armed = True
        self._armed_t_s = t_s
        self._airborne_since_arm = False
        self._ground_since_s = None
        self._tripped.discard("battery")
        self.on_armed(t_s)
        return ACCEPTED

    def on_armed(self, t_s: float) -> None:
        """Just armed: re-set home to the measured position (once there is an origin)."""
        self.note(SEV_INFO, "Armed")
        if self.origin_valid:
            self.set_home(self._measure())

    def disarm_denied_text(self) -> str | None:
        return "Disarm denied: not landed"

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._goal = None
        self.note(SEV_INFO, f"Disarmed ({why})")

    def set_mode(self, t_s: float, mode: Mode, *, why: str = "commanded") -> int:
        refusal = self.mode_refusal(t_s, mode)
        if refusal is not None:
            self.note(SEV_WARNING, f"Mode change denied: {refusal}")
            return TEMPORARILY_REJECTED
        self._enter(mode)
        if why != "commanded":
            self.note(SEV_WARNING, f"Failsafe ({why}): {mode.value}")
        return ACCEPTED

    def _enter(self, mode: Mode) -> None:
        self.mode = mode
        self._goal = None
        self._goal_is_takeoff = False
        self._rtl_phase = "start"
        if mode is Mode.OFFBOARD:
            self._tripped.discard("offboard")

    def land(self, t_s: float) -> int:
        return self.set_mode(t_s, Mode.LAND)

    def return_to_launch(self, t_s: float) -> int:
        if not self.armed:
            return DENIED
        return self.set_mode(t_s, Mode.RTL)

    # ----- the periodic update ------------------------------------------------------
    def step(self, t_s: float) -> Setpoint | None:
        """Run the estimator, pre-arm checks, failsafes and landing logic; return the
        setpoint the body should track."""
        self._estimator(t_s)
        if t_s >= self._prearm_next_s:
            self._prearm_next_s = t_s + 1.0
            failure = self.prearm_failure(t_s)
            self.prearm_ok = failure is None
            self.on_prearm_update(t_s, failure)
        self._landing_logic(t_s)
        if self.armed and not self.body.on_ground:
            self._failsafes(t_s)
        else:
            self.fence_breach = None
        self.guidance = self._guide(t_s) if self.armed else None
        return self.guidance

    def _estimator(self, t_s: float) -> None:
        p = self.params
        if not self.origin_valid and t_s >= p["VSIM_EKF_ORIG_S"]:
            self.origin_valid = True
            self.outbox.post(("origin",))
            self.on_origin_set()
        if self.origin_valid and self.home_ned_m is None and t_s >= p["VSIM_HOME_S"]:
            self.set_home(self._measure())
        if self.origin_valid and not self.position_valid and t_s >= p["VSIM_EKF_GPS_S"]:
            self.position_valid = True
            self.on_position_valid()

    def _landing_logic(self, t_s: float) -> None:
        cfg = self.config()
        b = self.body
        if not self.armed:
            self.landed_state = LandedState.ON_GROUND if b.on_ground else LandedState.IN_AIR
            return
        if not b.on_ground:
            self._airborne_since_arm = True
            self._ground_since_s = None
        elif self._ground_since_s is None:
            self._ground_since_s = t_s
        if b.on_ground:
            ground_s = t_s - (self._ground_since_s or t_s)
            if self._airborne_since_arm and ground_s >= cfg.disarm_after_land_s:
                self._disarm("landed")
            elif not self._airborne_since_arm and self.landed_state is not LandedState.TAKEOFF \
                    and t_s - self._armed_t_s >= cfg.disarm_preflight_s > 0:
                self._disarm("no takeoff")
        self.landed_state = self._landed_state()

    def _landed_state(self) -> LandedState:
        if self._goal is not None and self._goal_is_takeoff:
            return LandedState.TAKEOFF
        if self.body.on_ground:
            return LandedState.ON_GROUND
        if self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land"):
            return LandedState.LANDING
        return LandedState.IN_AIR

    def _failsafes(self, t_s: float) -> None:
        cfg = self.config()
        st = self.body.state()
        fence = Geofence(polygon_ned_m=self.fence_polygon, alt_max_m=cfg.fence_alt_max_m,
                         radius_m=cfg.fence_radius_m)
        breach = fence.breach(st.pos_ned_m[0], st.pos_ned_m[1], st.alt_m)
        self.fence_breach = breach
        if cfg.fence_action is not Action.NONE:
            self._trip(t_s, "fence", breach is not None, cfg.fence_action, f"geofence {breach}")
        low = self.battery.remaining <= cfg.battery_low_fraction
        self._trip(t_s, "battery", low, cfg.battery_action, "battery low")
        if cfg.gcs_loss_action is not Action.NONE and self._gcs_heartbeat_t_s is not None:
            lost = t_s - self._gcs_heartbeat_t_s > cfg.gcs_loss_timeout_s
            self._trip(t_s, "gcs", lost, cfg.gcs_loss_action, "GCS link lost")
        self.profile_failsafes(t_s)

    def _trip(self, t_s: float, key: str, active: bool, action: Action, why: str) -> None:
        """Edge-triggered failsafe: act once when the condition becomes true."""
        if not active:
            self._tripped.discard(key)
            return
        if key in self._tripped:
            return
        self._tripped.add(key)
        self.failsafe(t_s, action, why)

    def failsafe(self, t_s: float, action: Action, why: str) -> None:
        if action in (Action.NONE, Action.WARN):
            self.note(SEV_WARNING, f"Failsafe warning: {why}")
            return
        mode = _ACTION_MODE[action]
        if _ACTION_RANK.get(self.mode, 0) >= _ACTION_RANK[mode]:
            return  # never downgrade LAND to RTL, or RTL to HOLD
        self._enter(mode)
        self.note(SEV_CRITICAL, self.failsafe_text(why, mode))

    def failsafe_text(self, why: str, mode: Mode) -> str:
        return f"Failsafe: {why}, {mode.value}"

    # ----- guidance -----------------------------------------------------------------
    def _guide(self, t_s: float) -> Setpoint:
        b = self.body
        if self.mode is Mode.OFFBOARD and self._goal is None and self.target is not None:
            if b.on_ground and not self.setpoints_lift_off:
                return _idle()
            return self.target.setpoint()
        if self.mode is Mode.LAND:
            return self._land_guidance()
        if self.mode is Mode.RTL:
            return self._rtl_guidance(t_s)
        if self._goal is None:
            if b.on_ground:
                return _idle()
            x, y, z = b.pos
            self._goal = Setpoint(pos_ned_m=(x, y, z))
        return self._goal_with_takeoff_check()

    def _goal_with_takeoff_check(self) -> Setpoint:
        goal = self._goal
        assert goal is not None
        if self._goal_is_takeoff:
            z_goal = goal.pos_ned_m[2] or 0.0
            if abs(self.body.pos[2] - z_goal) < 0.2 and abs(self.body.vel[2]) < 0.3:
                self._goal_is_takeoff = False
                self.takeoff_done()
        return goal

    def takeoff_done(self) -> None:
        self.note(SEV_INFO, "Takeoff complete")

    def start_takeoff(self, z_goal_m: float) -> None:
        """Climb straight up to ``z_goal_m`` (physics frame) at the takeoff speed."""
        cfg = self.config()
        x, y, _ = self.body.pos
        self._goal = Setpoint(pos_ned_m=(x, y, z_goal_m), vmax_up_mps=cfg.takeoff_speed_mps)
        self._goal_is_takeoff = True

    def _land_guidance(self) -> Setpoint:
        if self._goal is None:
            x, y, _ = self.body.pos
            v = self.config().land_speed_mps
            self._goal = Setpoint(pos_ned_m=(x, y, None), vel_ned_mps=(None, None, v),
                                  vmax_down_mps=v)
        return self._goal

    def _rtl_guidance(self, t_s: float) -> Setpoint:
        """Climb (never descend) to the profile's return altitude, fly home at it, wait
        ``rtl_loiter_s`` above home, then land straight down."""
        cfg = self.config()
        x, y, z = self.body.pos
        hx, hy, hz = self.home_or_start
        if self._rtl_phase == "start":
            dist = math.hypot(x - hx, y - hy)
            alt = self.rtl_return_alt_m(dist, hz - z)
            self._rtl_z_m = min(z, hz - alt)
            self._rtl_phase, self._goal = "climb", None
        if self._rtl_phase == "climb":
            if self._goal is None:
                self._goal = Setpoint(pos_ned_m=(x, y, self._rtl_z_m))
            if abs(z - self._rtl_z_m) < 0.3:
                self._rtl_phase, self._goal = "return", None
            else:
                return self._goal
        if self._rtl_phase == "return":
            if self._goal is None:
                self._goal = Setpoint(pos_ned_m=(hx, hy, self._rtl_z_m),
                                      vmax_xy_mps=cfg.rtl_speed_mps)
            if math.hypot(x - hx, y - hy) < 0.5:
                self._rtl_phase, self._goal = "loiter", None
                self._rtl_loiter_until_s = t_s + cfg.rtl_loiter_s
            else:
                return self._goal
        if self._rtl_phase == "loiter":
            if t_s < self._rtl_loiter_until_s:
                if self._goal is None:
                    self._goal = Setpoint(pos_ned_m=(hx, hy, self._rtl_z_m))
                return self._goal
            self._rtl_phase, self._goal = "land", None
        if self._goal is None:
            v = cfg.land_speed_mps
            self._goal = Setpoint(pos_ned_m=(hx, hy, None), vel_ned_mps=(None, None, v),
                                  vmax_down_mps=v)
        return self._goal


def _idle() -> Setpoint:
    """Armed on the ground, motors idling: no climb."""
    return Setpoint(vel_ned_mps=(0.0, 0.0, 0.0))


def action_from(table: dict[int, Action], value: float) -> Action:
    return table.get(int(value), Action.HOLD)
