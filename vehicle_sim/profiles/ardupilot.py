"""ArduPilot Copter behaviour (ArduPilot master 90700977, 2025-07-21).

Every rule names its firmware source; docs/vehicle_sim_fidelity.md has the table.

- ``custom_mode`` is the Copter mode number: STABILIZE 0, GUIDED 4, LOITER 5, RTL 6,
  LAND 9 (ArduCopter/mode.h ``Mode::Number``).
- Takeoff is GUIDED, then arm, then ``NAV_TAKEOFF`` with ``param7`` the altitude above
  home; FAILED in other modes, disarmed, or already flying. A landed vehicle does not
  lift off on setpoints alone.
- SET_POSITION_TARGET_*: a group (position, velocity, acceleration) counts as ignored
  if any of its three bits is set. Accepted: position, velocity, acceleration,
  position+velocity, velocity+acceleration, all three. Rejected (the vehicle stops
  and holds where it is): position+acceleration without velocity, and nothing.
- Velocity and acceleration targets time out after ``GUID_TIMEOUT`` seconds (the vehicle
  stops and holds); position targets persist.
- Arming: refused arms return FAILED with an ``Arm: ...`` text; the pre-arm state is
  refreshed at 1 Hz and a failing one is reported as ``PreArm: ...`` every 30 s.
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
    SEV_CRITICAL,
    SEV_INFO,
    Action,
    Autopilot,
    FlightConfig,
    Mode,
    RawTarget,
    action_from,
)

# ArduCopter/mode.h enum class Mode::Number
MODE_NUMBERS = {Mode.STABILIZE: 0, Mode.OFFBOARD: 4, Mode.HOLD: 5, Mode.RTL: 6, Mode.LAND: 9}
_BY_NUMBER = {v: k for k, v in MODE_NUMBERS.items()}
#: ArduCopter/mode.h: requires_GPS() of each mode modelled here
_REQUIRES_GPS = {Mode.STABILIZE: False, Mode.OFFBOARD: True, Mode.HOLD: True, Mode.RTL: True,
                 Mode.LAND: False}
#: ArduCopter/mode.h: allows_arming() (ModeRTL, ModeLand: false)
_ALLOWS_ARMING = {Mode.STABILIZE: True, Mode.OFFBOARD: True, Mode.HOLD: True}
_MODE_NAMES = {Mode.STABILIZE: "STABILIZE", Mode.OFFBOARD: "GUIDED", Mode.HOLD: "LOITER",
               Mode.RTL: "RTL", Mode.LAND: "LAND"}
# FENCE_ACTION: 0 report only, 1 RTL (or land), 2 land, 4 brake (hold here)
FENCE_ACTIONS = {0: Action.WARN, 1: Action.RTL, 2: Action.LAND, 4: Action.HOLD}
# BATT_FS_LOW_ACT: 0 none, 1 land, 2 RTL
BATTERY_ACTIONS = {0: Action.WARN, 1: Action.LAND, 2: Action.RTL}
# FS_GCS_ENABLE (ArduCopter/defines.h FS_GCS_*): 0 disabled, 1 RTL, 2 (removed, RTL),
# 3 SmartRTL or RTL, 4 SmartRTL or land, 5 land, 6 auto-RTL or RTL, 7 brake or land;
# vehicle_sim has no SmartRTL path, so 3 is RTL and 4 land
GCS_ACTIONS = {0: Action.NONE, 1: Action.RTL, 2: Action.RTL, 3: Action.RTL, 4: Action.LAND,
               5: Action.LAND, 6: Action.RTL, 7: Action.HOLD}
#: ArduCopter/config.h RTL_ALT_MIN (cm) and RTL_MIN_CONE_SLOPE
RTL_ALT_MIN_CM = 30.0
RTL_MIN_CONE_SLOPE = 0.5
#: libraries/GCS_MAVLink/GCS.h magic_force_arm_value / magic_force_arm_disarm_value
FORCE_ARM_MAGICS = (2989.0, 21196.0)
#: libraries/AP_Arming/AP_Arming.cpp PREARM_DISPLAY_PERIOD (s)
PREARM_DISPLAY_PERIOD_S = 30.0


def _p(name: str, default: float, lo: float, hi: float, doc: str, *, is_int: bool = False):
    return ParamDef(name=name, default=default, min=lo, max=hi, is_int=is_int, doc=doc)


def _stream_params() -> list[ParamDef]:
    """MAV<n>_<group> stream rates (Hz) of channels 0 and 1; ArduCopter defaults them all
    to 0 (libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp, APM_BUILD_COPTER_OR_HELI)."""
    out = []
    for n in (1, 2):
        for group in ("EXT_STAT", "POSITION", "EXTRA1", "EXTRA3"):
            out.append(_p(f"MAV{n}_{group}", 0, 0, 50, f"channel {n - 1} {group} stream rate, Hz",
                          is_int=True))
    return out


ARDUPILOT_PARAMS = [
    _p("MAV_SYSID", 1, 1, 255, "this vehicle's system id (as --sysid)", is_int=True),
    _p("MAV_GCS_SYSID", 255, 1, 255, "the ground station's system id", is_int=True),
    *_stream_params(),
    _p("GUID_TIMEOUT", 3.0, 0.1, 5.0, "guided velocity/accel target timeout, s"),
    _p("FS_GCS_ENABLE", 0, 0, 7, "GCS failsafe action", is_int=True),
    _p("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "GCS failsafe timeout, s"),
    _p("FENCE_ENABLE", 1, 0, 1, "geofence enabled", is_int=True),
    _p("FENCE_ACTION", 1, 0, 4, "geofence breach action", is_int=True),
    _p("FENCE_ALT_MAX", 120.0, 10.0, 1000.0, "max altitude above home, m"),
    _p("FENCE_RADIUS", 0.0, 0.0, 10000.0, "max distance from home, m (0 off)"),
    _p("FENCE_MARGIN", 2.0, 1.0, 10.0, "fence margin, m"),
    _p("BATT_MONITOR", 4, 3, 4, "3 voltage only, 4 voltage and current", is_int=True),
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
    _p("RTL_ALT", 1500.0, 30.0, 300000.0, "RTL altitude, cm"),
    _p("RTL_CLIMB_MIN", 0.0, 0.0, 3000.0, "RTL minimum climb, cm"),
    _p("RTL_CONE_SLOPE", 3.0, 0.0, 10.0, "RTL cone slope (0: no cone)"),
    _p("RTL_SPEED", 0.0, 0.0, 2000.0, "RTL horizontal speed, cm/s (0: WPNAV_SPEED)"),
    _p("RTL_LOIT_TIME", 5000, 0, 60000, "RTL loiter time above home, ms", is_int=True),
    _p("VSIM_EKF_ORIG_S", 20.0, 0.0, 600.0, "simulator: EKF origin set after, s"),
    _p("VSIM_HOME_S", 20.0, 0.0, 600.0, "simulator: home first set after, s"),
    _p("VSIM_EKF_GPS_S", 41.5, 0.0, 600.0, "simulator: EKF uses GPS after, s"),
    _p("VSIM_PREARM_S", 23.6, 0.0, 600.0, "simulator: non-GPS pre-arm checks pass after, s"),
    _p("VSIM_BAT_DRAIN", 1.0, 0.0, 1000.0, "simulator: battery drain multiplier"),
    _p("VSIM_ARM_DENY", 0, 0, 1, "simulator: 1 refuses every arm request", is_int=True),
]


class ArduPilotAutopilot(Autopilot):
    name = "ardupilot"
    mav_autopilot = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    param_bytewise = False
    setpoints_lift_off = False
    # libraries/GCS_MAVLink/GCS_Common.cpp GCS_MAVLINK::handle_command_component_arm_disarm:
    # a refused arm or disarm is MAV_RESULT_FAILED
    arm_refused_result = FAILED
    force_magics = FORCE_ARM_MAGICS

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._prearm_display_s = 0.0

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
            land_speed_mps=p["LAND_SPEED"] / 100,
            fence_action=(action_from(FENCE_ACTIONS, p["FENCE_ACTION"])
                          if p["FENCE_ENABLE"] else Action.NONE),
            fence_alt_max_m=p["FENCE_ALT_MAX"], fence_radius_m=p["FENCE_RADIUS"],
            battery_action=action_from(BATTERY_ACTIONS, p["BATT_FS_LOW_ACT"]),
            battery_low_fraction=p["BATT_LOW_MAH"] / cap,
            gcs_loss_action=action_from(GCS_ACTIONS, p["FS_GCS_ENABLE"]),
            gcs_loss_timeout_s=p["FS_GCS_TIMEOUT"],
            disarm_after_land_s=1.0, disarm_preflight_s=p["DISARM_DELAY"],
            # ArduCopter/mode_rtl.cpp: LOITER_AT_HOME lasts RTL_LOIT_TIME; RTL_SPEED 0 is
            # WPNAV_SPEED (AC_WPNav)
            rtl_loiter_s=p["RTL_LOIT_TIME"] / 1000.0,
            rtl_speed_mps=(p["RTL_SPEED"] / 100) if p["RTL_SPEED"] > 0 else None,
        )

    def encode_mode(self) -> int:
        return MODE_NUMBERS.get(self.mode, 0)

    def decode_mode(self, base_mode: float, main: float, sub: float) -> Mode | None:
        if not int(base_mode) & 1:
            return None
        return _BY_NUMBER.get(int(main))

    def decode_custom_mode(self, base_mode: int, custom_mode: int) -> Mode | None:
        return self.decode_mode(base_mode, custom_mode, 0)

    # ----- arming -----------------------------------------------------------------
    def fence_requires_gps(self) -> bool:
        """ArduCopter/AP_Arming_Copter.cpp mandatory_gps_checks: a circle or polygon
        fence needs a position estimate in any mode."""
        p = self.params
        return bool(p["FENCE_ENABLE"]) and (self.fence_polygon is not None
                                            or p["FENCE_RADIUS"] > 0)

    def prearm_failure(self, t_s: float) -> str | None:
        """ArduCopter/AP_Arming_Copter.cpp AP_Arming_Copter::run_pre_arm_checks /
        mandatory_gps_checks. The checks that do not need a position pass after
        ``VSIM_PREARM_S`` (measured 23.6 s on SITL; AP_AHRS::pre_arm_check's
        "Not healthy" stands for whatever fails before); a mode that requires_GPS(),
        or a circle/polygon fence, also needs the position estimate ("Need Position
        Estimate", measured 41.6 s in GUIDED)."""
        if t_s < self.params["VSIM_PREARM_S"]:
            return "AHRS: Not healthy"
        if not self.position_valid:
            if _REQUIRES_GPS.get(self.mode, True):
                return "Need Position Estimate"
            if self.fence_requires_gps():
                return "Fence enabled, need position estimate"
        return None

    def on_prearm_update(self, t_s: float, failure: str | None) -> None:
        """libraries/AP_Arming/AP_Arming.cpp AP_Arming::update: a failing check is shown
        as "PreArm: ..." once every PREARM_DISPLAY_PERIOD (30 s) from boot."""
        if failure is None or self.armed:
            return
        if t_s - self._prearm_display_s > PREARM_DISPLAY_PERIOD_S:
            self._prearm_display_s = t_s
            self.note(SEV_CRITICAL, f"PreArm: {failure}")

    def arm_check_failure(self, t_s: float, force: bool) -> str | None:
        """AP_Arming_Copter::arm: the pre-arm checks run again ("Arm: ..." texts),
        skipped with a force magic (GCS_Common.cpp handle_command_component_arm_disarm,
        do_arming_checks); allows_arming() is checked even when forced
        (AP_Arming_Copter::arm_checks)."""
        if not _ALLOWS_ARMING.get(self.mode, False):
            return f"Arm: {_MODE_NAMES.get(self.mode, '?')} mode not armable"
        refusal = super().arm_check_failure(t_s, force)
        if refusal is not None:
            return f"Arm: {refusal}"
        if force:
            return None
        failure = self.prearm_failure(t_s)
        return None if failure is None else f"Arm: {failure}"

    def on_armed(self, t_s: float) -> None:
        """AP_Arming_Copter::arm: "Arming motors" (SITL builds), and home is re-set to the
        current location unless locked (copter.set_home_to_current_location(false))."""
        self.note(SEV_INFO, "Arming motors")
        if self.home_ned_m is not None:
            self.set_home(self._measure())

    def disarm_denied_text(self) -> str | None:
        # AP_Arming_Copter::disarm refuses a MAVLink disarm in flight without a text
        return None

    def on_origin_set(self) -> None:
        # libraries/AP_NavEKF3/AP_NavEKF3_Control.cpp: "EKF3 IMU%u origin set"
        self.note(SEV_INFO, "EKF3 IMU0 origin set")

    def on_position_valid(self) -> None:
        # libraries/AP_NavEKF3/AP_NavEKF3_Control.cpp: "EKF3 IMU%u is using GPS"
        self.note(SEV_INFO, "EKF3 IMU0 is using GPS")

    def mode_refusal(self, t_s: float, mode: Mode) -> str | None:
        if mode is Mode.TAKEOFF or mode is Mode.POSCTL:
            return "no such mode"
        return None

    # ----- RTL ---------------------------------------------------------------------
    def rtl_return_alt_m(self, dist_m: float, alt_m: float) -> float:
        """ArduCopter/mode_rtl.cpp ModeRTL::compute_return_target (alt above home):
        min_rtl_alt = max(RTL_ALT_MIN, curr + max(0, RTL_CLIMB_MIN)); target =
        max(RTL_ALT, min_rtl_alt); with RTL_CONE_SLOPE >= 0.5 at most
        max(dist * slope, min_rtl_alt); at most the fence's safe altitude
        (FENCE_ALT_MAX - FENCE_MARGIN, AC_Fence::get_safe_alt_max); never below now."""
        p = self.params
        curr = alt_m * 100.0
        min_rtl = max(RTL_ALT_MIN_CM, curr + max(0.0, p["RTL_CLIMB_MIN"]))
        target = max(p["RTL_ALT"], min_rtl)
        if p["RTL_CONE_SLOPE"] >= RTL_MIN_CONE_SLOPE:
            target = min(target, max(dist_m * 100.0 * p["RTL_CONE_SLOPE"], min_rtl))
        if p["FENCE_ENABLE"]:
            target = min(target, (p["FENCE_ALT_MAX"] - p["FENCE_MARGIN"]) * 100.0)
        return max(target, curr) / 100.0

    # ----- guided targets ------------------------------------------------------------
    def accept_target(self, raw: RawTarget) -> RawTarget | None:
        """ArduCopter/GCS_MAVLink_Copter.cpp handle_message_set_position_target_local_ned:
        a group is ignored if any of its bits is set; position+acceleration without
        velocity, and no group at all, are refused (mode_guided.cpp init(true): stop)."""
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
        """ArduCopter/GCS_MAVLink_Copter.cpp handle_MAV_CMD_NAV_TAKEOFF: param7 is the
        altitude above home; Mode::do_user_takeoff (takeoff.cpp) fails unless armed,
        landed, in a mode that has user takeoff (GUIDED here): MAV_RESULT_FAILED."""
        if self.mode is not Mode.OFFBOARD or not self.armed or not self.body.on_ground:
            self.note(4, "Takeoff failed: needs GUIDED, armed, landed")
            return FAILED
        alt = alt_param if math.isfinite(alt_param) else 0.0
        if relative is False:
            alt -= self.start_amsl_m - self.home_or_start[2]
        if not 0.5 <= alt <= 500.0:
            return FAILED
        self.start_takeoff(self.home_or_start[2] - alt)
        return ACCEPTED

    def profile_failsafes(self, t_s: float) -> None:
        """ArduCopter/mode_guided.cpp: velocity/acceleration targets older than
        GUID_TIMEOUT stop the vehicle (ModeGuided::velaccel_control_run)."""
        t = self.target
        if self.mode is not Mode.OFFBOARD or t is None or self._goal is not None or t.has_pos:
            return
        if t_s - self.target_t_s > self.params["GUID_TIMEOUT"]:
            x, y, z = self.body.pos
            self._goal = Setpoint(pos_ned_m=(x, y, z))
            self.note(5, "Guided: velocity target timed out")
