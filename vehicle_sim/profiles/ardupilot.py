"""ArduPilot Copter behaviour, after ArduPilot's guided-mode documentation.

- ``custom_mode`` is the Copter mode number: STABILIZE 0, GUIDED 4, LOITER 5, RTL 6,
  LAND 9.
- Takeoff is GUIDED, then arm, then ``NAV_TAKEOFF`` with ``param7`` the altitude above
  home; it fails in other modes, disarmed, or already flying. A landed vehicle does not
  lift off on setpoints alone.
- SET_POSITION_TARGET_*: a group (position, velocity, acceleration) counts as ignored
  if any of its three bits is set. Accepted: position, velocity, acceleration,
  position+velocity, velocity+acceleration, all three. Rejected (the vehicle stops
  and holds where it is): position+acceleration without velocity, and nothing.
- Velocity and acceleration targets time out after ``GUID_TIMEOUT`` seconds (the vehicle
  stops and holds); position targets persist.
- Speeds and distances in parameters are in centimetres, as in ArduPilot. Integer
  parameters are sent as their value in the float field (C cast).
"""

from __future__ import annotations

import math

from vehicle_sim.dynamics import Limits, Setpoint
from vehicle_sim.params import ParamDef
from vehicle_sim.profiles.base import (
    ACCEPTED,
    FAILED,
    Action,
    Autopilot,
    FlightConfig,
    Mode,
    RawTarget,
    action_from,
)

MODE_NUMBERS = {Mode.STABILIZE: 0, Mode.OFFBOARD: 4, Mode.HOLD: 5, Mode.RTL: 6, Mode.LAND: 9}
_BY_NUMBER = {v: k for k, v in MODE_NUMBERS.items()}
# FENCE_ACTION: 0 report only, 1 RTL (or land), 2 land, 4 brake (hold here)
FENCE_ACTIONS = {0: Action.WARN, 1: Action.RTL, 2: Action.LAND, 4: Action.HOLD}
# BATT_FS_LOW_ACT: 0 none, 1 land, 2 RTL
BATTERY_ACTIONS = {0: Action.WARN, 1: Action.LAND, 2: Action.RTL}
# FS_GCS_ENABLE: 0 disabled, 1 RTL, 5 land
GCS_ACTIONS = {0: Action.NONE, 1: Action.RTL, 5: Action.LAND}


def _p(name: str, default: float, lo: float, hi: float, doc: str, *, is_int: bool = False):
    return ParamDef(name=name, default=default, min=lo, max=hi, is_int=is_int, doc=doc)


ARDUPILOT_PARAMS = [
    _p("GUID_TIMEOUT", 3.0, 0.1, 5.0, "guided velocity/accel target timeout, s"),
    _p("FS_GCS_ENABLE", 0, 0, 5, "GCS failsafe action", is_int=True),
    _p("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "GCS failsafe timeout, s"),
    _p("FENCE_ENABLE", 1, 0, 1, "geofence enabled", is_int=True),
    _p("FENCE_ACTION", 1, 0, 4, "geofence breach action", is_int=True),
    _p("FENCE_ALT_MAX", 120.0, 10.0, 1000.0, "max altitude above home, m"),
    _p("FENCE_RADIUS", 0.0, 0.0, 10000.0, "max distance from home, m (0 off)"),
    _p("BATT_CAPACITY", 5000, 0, 1000000, "battery capacity, mAh", is_int=True),
    _p("BATT_LOW_MAH", 750, 0, 1000000, "low battery remaining, mAh", is_int=True),
    _p("BATT_FS_LOW_ACT", 2, 0, 2, "low battery action", is_int=True),
    _p("DISARM_DELAY", 10, 0, 127, "disarm if no takeoff after arming, s", is_int=True),
    _p("WPNAV_SPEED", 500.0, 20.0, 2000.0, "max horizontal speed, cm/s"),
    _p("WPNAV_ACCEL", 250.0, 50.0, 500.0, "max horizontal acceleration, cm/s^2"),
    _p("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "max climb speed, cm/s"),
    _p("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "max descent speed, cm/s"),
    _p("PILOT_SPEED_UP", 250.0, 50.0, 500.0, "takeoff climb speed, cm/s"),
    _p("LAND_SPEED", 50.0, 30.0, 200.0, "final landing speed, cm/s"),
    _p("RTL_ALT", 1500.0, 200.0, 300000.0, "RTL altitude, cm"),
    _p("VSIM_BAT_DRAIN", 1.0, 0.0, 1000.0, "simulator: battery drain multiplier"),
    _p("VSIM_ARM_DENY", 0, 0, 1, "simulator: 1 refuses every arm request", is_int=True),
]


class ArduPilotAutopilot(Autopilot):
    name = "ardupilot"
    mav_autopilot = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    param_bytewise = False
    setpoints_lift_off = False

    def param_defs(self) -> list[ParamDef]:
        return ARDUPILOT_PARAMS

    def initial_mode(self) -> Mode:
        return Mode.STABILIZE

    def config(self) -> FlightConfig:
        p = self.params
        cap = max(p["BATT_CAPACITY"], 1.0)
        return FlightConfig(
            limits=Limits(vmax_xy_mps=p["WPNAV_SPEED"] / 100, vmax_up_mps=p["WPNAV_SPEED_UP"] / 100,
                          vmax_down_mps=p["WPNAV_SPEED_DN"] / 100,
                          amax_xy_mps2=p["WPNAV_ACCEL"] / 100),
            takeoff_alt_m=2.5, takeoff_speed_mps=p["PILOT_SPEED_UP"] / 100,
            land_speed_mps=p["LAND_SPEED"] / 100, rtl_alt_m=p["RTL_ALT"] / 100,
            fence_action=(action_from(FENCE_ACTIONS, p["FENCE_ACTION"])
                          if p["FENCE_ENABLE"] else Action.NONE),
            fence_alt_max_m=p["FENCE_ALT_MAX"], fence_radius_m=p["FENCE_RADIUS"],
            battery_action=action_from(BATTERY_ACTIONS, p["BATT_FS_LOW_ACT"]),
            battery_low_fraction=p["BATT_LOW_MAH"] / cap,
            gcs_loss_action=action_from(GCS_ACTIONS, p["FS_GCS_ENABLE"]),
            gcs_loss_timeout_s=p["FS_GCS_TIMEOUT"],
            disarm_after_land_s=1.0, disarm_preflight_s=p["DISARM_DELAY"],
        )

    def encode_mode(self) -> int:
        return MODE_NUMBERS.get(self.mode, 0)

    def decode_mode(self, base_mode: float, main: float, sub: float) -> Mode | None:
        if not int(base_mode) & 1:
            return None
        return _BY_NUMBER.get(int(main))

    def decode_custom_mode(self, base_mode: int, custom_mode: int) -> Mode | None:
        return self.decode_mode(base_mode, custom_mode, 0)

    def arm_refusal(self, t_s: float) -> str | None:
        if self.mode in (Mode.RTL, Mode.LAND):
            return "mode not armable"
        return None

    def mode_refusal(self, t_s: float, mode: Mode) -> str | None:
        if mode is Mode.TAKEOFF:
            return "no such mode"
        return None

    def accept_target(self, raw: RawTarget) -> RawTarget | None:
        pos_ignore = raw.type_mask & 0b111 != 0
        vel_ignore = raw.type_mask & 0b111000 != 0
        acc_ignore = raw.type_mask & 0b111000000 != 0
        pos_acc_only = not pos_ignore and vel_ignore and not acc_ignore
        if pos_acc_only or (pos_ignore and vel_ignore and acc_ignore):
            self.note(4, f"Guided: type_mask {raw.type_mask} rejected")
            self._reject_stop()
            return None
        groups = ((pos_ignore, raw.pos_ned_m), (vel_ignore, raw.vel_ned_mps),
                  (acc_ignore, raw.acc_ned_mps2))
        if any(not ignore and None in values for ignore, values in groups):
            return None  # a NaN in a group it should use: refused, never flown as zero
        none3 = (None, None, None)
        return RawTarget(
            type_mask=raw.type_mask,
            pos_ned_m=none3 if pos_ignore else raw.pos_ned_m,
            vel_ned_mps=none3 if vel_ignore else raw.vel_ned_mps,
            acc_ned_mps2=none3 if acc_ignore else raw.acc_ned_mps2,
            yaw_rad=raw.yaw_rad, yaw_rate_radps=raw.yaw_rate_radps,
        )

    def _reject_stop(self) -> None:
        """An invalid target: stop and hold where the vehicle is (guided re-init)."""
        if self.mode is Mode.OFFBOARD:
            x, y, z = self.body.pos
            self.target = None
            if not self.body.on_ground:
                self._goal = Setpoint(pos_ned_m=(x, y, z))

    def takeoff(self, t_s: float, alt_param: float, relative: bool | None) -> int:
        if self.mode is not Mode.OFFBOARD or not self.armed or not self.body.on_ground:
            self.note(4, "Takeoff failed: needs GUIDED, armed, landed")
            return FAILED
        alt = alt_param if math.isfinite(alt_param) else 0.0
        if relative is False:
            alt -= self.home_amsl_m
        if not 0.5 <= alt <= 500.0:
            return FAILED
        self.start_takeoff(alt)
        return ACCEPTED

    def profile_failsafes(self, t_s: float) -> None:
        t = self.target
        if self.mode is not Mode.OFFBOARD or t is None or self._goal is not None or t.has_pos:
            return
        if t_s - self.target_t_s > self.params["GUID_TIMEOUT"]:
            x, y, z = self.body.pos
            self._goal = Setpoint(pos_ned_m=(x, y, z))
            self.note(5, "Guided: velocity target timed out")

