"""PX4 behaviour (PX4 main 02e73e3b, 2026-03-02).

Every rule names its firmware source; docs/vehicle_sim_fidelity.md has the table.

- ``custom_mode = main << 16 | sub << 24`` (src/modules/commander/px4_custom_mode.h):
  main modes POSCTL 3, AUTO 4, OFFBOARD 6; AUTO sub modes TAKEOFF 2, LOITER 3, RTL 5,
  LAND 6. Boots in AUTO.LOITER.
- Mode changes while disarmed are always accepted; armed, the mode must be able to run
  (src/modules/commander/UserModeIntention.cpp UserModeIntention::change): OFFBOARD
  needs a setpoint newer than ``COM_OF_LOSS_T``, POSCTL needs RC (never here).
- Offboard loss: ``COM_OBL_RC_ACT``, with 0-2 replaced by ``NAV_RCL_ACT`` since there
  is no RC; the vehicle returns to OFFBOARD by itself when setpoints resume.
- ``NAV_TAKEOFF`` (armed) enters AUTO.TAKEOFF to ``param7`` (AMSL; NaN means
  ``MIS_TAKEOFF_ALT`` above home) and switches to AUTO.LOITER at the top.
- A refused arm or disarm returns TEMPORARILY_REJECTED.
- Integer parameters are encoded bytewise.
"""

from __future__ import annotations

import math

from vehicle_sim.dynamics import Limits
from vehicle_sim.params import ParamDef
from vehicle_sim.profiles.base import (
    ACCEPTED,
    DENIED,
    SEV_CRITICAL,
    SEV_INFO,
    TEMPORARILY_REJECTED,
    Action,
    Autopilot,
    FlightConfig,
    Mode,
    RawTarget,
    action_from,
)

MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 3, 4, 6
SUB_TAKEOFF, SUB_LOITER, SUB_RTL, SUB_LAND = 2, 3, 5, 6
_MODE_CODES = {
    Mode.POSCTL: (MAIN_POSCTL, 0),
    Mode.TAKEOFF: (MAIN_AUTO, SUB_TAKEOFF),
    Mode.HOLD: (MAIN_AUTO, SUB_LOITER),
    Mode.RTL: (MAIN_AUTO, SUB_RTL),
    Mode.LAND: (MAIN_AUTO, SUB_LAND),
    Mode.OFFBOARD: (MAIN_OFFBOARD, 0),
}
# COM_OBL_RC_ACT (failsafe/failsafe.cpp Failsafe::fromOffboardLossActParam): 0 position,
# 1 altitude, 2 stabilized (all three need RC: replaced by NAV_RCL_ACT, see
# Failsafe::checkModeFallback), 3 return, 4 land, 5 hold
OFFBOARD_LOSS_ACTIONS = {3: Action.RTL, 4: Action.LAND, 5: Action.HOLD}
OFFBOARD_LOSS_NEEDS_RC = (0, 1, 2)
# NAV_RCL_ACT / NAV_DLL_ACT (Failsafe::fromNavDllOrRclActParam): 1 hold, 2 return, 3 land
RCL_ACTIONS = {1: Action.HOLD, 2: Action.RTL, 3: Action.LAND}
# GF_ACTION: 0 none, 1 warning, 2 hold, 3 return, 5 land (4 terminate is not simulated)
FENCE_ACTIONS = {0: Action.NONE, 1: Action.WARN, 2: Action.HOLD, 3: Action.RTL, 5: Action.LAND}
# COM_LOW_BAT_ACT at the critical level (its values in the tested build's parameters.json:
# 0 warning, 2 land, 3 return at critical, land at emergency; the emergency level is not
# simulated, so 3 returns). Default 3: the SITL's etc/init.d-posix/rcS sets it.
BATTERY_ACTIONS = {0: Action.WARN, 2: Action.LAND, 3: Action.RTL}
# NAV_DLL_ACT: 0 disabled, 1 hold, 2 return, 3 land
DLL_ACTIONS = {0: Action.NONE, 1: Action.HOLD, 2: Action.RTL, 3: Action.LAND}
#: modes that prevent arming (ModeUtil/mode_requirements.cpp mode_req_prevent_arming)
_NOT_ARMABLE = (Mode.RTL, Mode.LAND)


def _p(name: str, default: float, lo: float, hi: float, doc: str, *, is_int: bool = False):
    return ParamDef(name=name, default=default, min=lo, max=hi, is_int=is_int, doc=doc)


PX4_PARAMS = [
    _p("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "offboard setpoint loss timeout, s"),
    _p("COM_OBL_RC_ACT", 0, 0, 5, "offboard loss action", is_int=True),
    _p("NAV_RCL_ACT", 2, 1, 3, "RC loss action (1 hold, 2 return, 3 land)", is_int=True),
    _p("COM_FAIL_ACT_T", 5.0, 0.0, 25.0, "failsafe hold delay before RTL/land, s"),
    _p("COM_DL_LOSS_T", 10.0, 5.0, 300.0, "GCS data link loss timeout, s"),
    _p("NAV_DLL_ACT", 0, 0, 3, "data link loss action", is_int=True),
    _p("COM_DISARM_LAND", 2.0, -1.0, 20.0, "disarm after landing, s"),
    _p("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "disarm if no takeoff after arming, s"),
    _p("COM_HOME_EN", 1, 0, 1, "set home at arming", is_int=True),
    _p("GF_ACTION", 2, 0, 5, "geofence breach action", is_int=True),
    _p("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "max distance from home, m (0 off)"),
    _p("GF_MAX_VER_DIST", 120.0, 0.0, 10000.0, "max altitude above home, m (0 off)"),
    _p("BAT_LOW_THR", 0.15, 0.12, 0.5, "low battery warning level"),
    _p("BAT_CRIT_THR", 0.07, 0.05, 0.25, "critical level: COM_LOW_BAT_ACT"),
    _p("COM_LOW_BAT_ACT", 3, 0, 3, "battery failsafe action", is_int=True),
    _p("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "takeoff altitude, m"),
    _p("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "takeoff climb speed, m/s"),
    _p("MPC_LAND_SPEED", 0.7, 0.6, 2.0, "landing descent speed, m/s"),
    _p("MPC_XY_VEL_MAX", 5.0, 0.0, 20.0, "max horizontal speed, m/s"),
    _p("MPC_ACC_HOR", 3.0, 2.0, 15.0, "max horizontal acceleration, m/s^2"),
    _p("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "max climb speed, m/s"),
    _p("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "max descent speed, m/s"),
    _p("RTL_RETURN_ALT", 30.0, 0.0, 150.0, "RTL altitude above home, m"),
    _p("RTL_DESCEND_ALT", 10.0, 0.0, 100.0, "RTL loiter altitude, m (unused: no loiter)"),
    _p("RTL_MIN_DIST", 10.0, 0.0, 100.0, "RTL cone: full altitude beyond, m"),
    _p("RTL_CONE_ANG", 45, 0, 90, "RTL cone half angle, degrees (0: no cone)", is_int=True),
    _p("RTL_LAND_DELAY", 0.0, 0.0, 300.0, "RTL wait above home before landing, s"),
    _p("NAV_ACC_RAD", 2.0, 0.05, 200.0, "acceptance radius, m"),
    _p("VSIM_EKF_ORIG_S", 1.3, 0.0, 600.0, "simulator: EKF origin set after, s"),
    _p("VSIM_HOME_S", 2.3, 0.0, 600.0, "simulator: home first set after, s"),
    _p("VSIM_EKF_GPS_S", 3.3, 0.0, 600.0, "simulator: global position valid after, s"),
    _p("VSIM_PREARM_S", 6.5, 0.0, 600.0, "simulator: pre-arm checks pass after, s"),
    _p("VSIM_BAT_DRAIN", 1.0, 0.0, 1000.0, "simulator: battery drain multiplier"),
    _p("VSIM_ARM_DENY", 0, 0, 1, "simulator: 1 refuses every arm request", is_int=True),
]


class Px4Autopilot(Autopilot):
    name = "px4"
    mav_autopilot = 12  # MAV_AUTOPILOT_PX4
    param_bytewise = True
    setpoints_lift_off = True
    # src/modules/commander/Commander.cpp handle_command VEHICLE_CMD_COMPONENT_ARM_DISARM:
    # TRANSITION_DENIED is VEHICLE_CMD_RESULT_TEMPORARILY_REJECTED
    arm_refused_result = TEMPORARILY_REJECTED

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._stream_last_s = -math.inf
        #: the user's intended mode while a failsafe holds the vehicle in another one
        self._offboard_fallback = False
        #: a failsafe action waiting out COM_FAIL_ACT_T in Hold: (due time, action)
        self._delayed: tuple[float, Action] | None = None

    def param_defs(self) -> list[ParamDef]:
        return PX4_PARAMS

    def initial_mode(self) -> Mode:
        return Mode.HOLD

    def config(self) -> FlightConfig:
        p = self.params
        return FlightConfig(
            limits=Limits(vmax_xy_mps=p["MPC_XY_VEL_MAX"], vmax_up_mps=p["MPC_Z_VEL_MAX_UP"],
                          vmax_down_mps=p["MPC_Z_VEL_MAX_DN"], amax_xy_mps2=p["MPC_ACC_HOR"]),
            takeoff_alt_m=p["MIS_TAKEOFF_ALT"], takeoff_speed_mps=p["MPC_TKO_SPEED"],
            land_speed_mps=p["MPC_LAND_SPEED"],
            fence_action=action_from(FENCE_ACTIONS, p["GF_ACTION"]),
            fence_alt_max_m=p["GF_MAX_VER_DIST"], fence_radius_m=p["GF_MAX_HOR_DIST"],
            battery_action=action_from(BATTERY_ACTIONS, p["COM_LOW_BAT_ACT"]),
            battery_low_fraction=p["BAT_CRIT_THR"],
            gcs_loss_action=action_from(DLL_ACTIONS, p["NAV_DLL_ACT"]),
            gcs_loss_timeout_s=p["COM_DL_LOSS_T"],
            disarm_after_land_s=max(p["COM_DISARM_LAND"], 0.0),
            disarm_preflight_s=max(p["COM_DISARM_PRFLT"], 0.0),
            # navigator/rtl_direct.cpp RtlDirect::_updateRtlState: RTL_LAND_DELAY 0 lands
            # as soon as it is above home
            rtl_loiter_s=p["RTL_LAND_DELAY"],
        )

    def encode_mode(self) -> int:
        main, sub = _MODE_CODES.get(self.mode, (MAIN_POSCTL, 0))
        return main << 16 | sub << 24

    def decode_mode(self, base_mode: float, main: float, sub: float) -> Mode | None:
        if not int(base_mode) & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return None
        for mode, code in _MODE_CODES.items():
            if code == (int(main), int(sub)) or (code[0] == int(main) in (MAIN_OFFBOARD,
                                                                          MAIN_POSCTL)):
                return mode
        return None

    def decode_custom_mode(self, base_mode: int, custom_mode: int) -> Mode | None:
        return self.decode_mode(base_mode, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    # ----- offboard signal ---------------------------------------------------------
    def offboard_signal(self, t_s: float) -> bool:
        """HealthAndArmingChecks/checks/offboardCheck.cpp OffboardChecks::checkAndReport:
        a setpoint newer than COM_OF_LOSS_T (and, for a position setpoint, a valid local
        position)."""
        recent = t_s < self._stream_last_s + self.params["COM_OF_LOSS_T"]
        if self.target is not None and self.target.has_pos and not self.origin_valid:
            return False
        return recent

    def stream_ok(self, t_s: float) -> bool:
        return self.offboard_signal(t_s)

    def accept_target(self, raw: RawTarget) -> RawTarget | None:
        """mavlink_receiver.cpp handle_message_set_position_target_local_ned: any per-axis
        mix is used, as long as something is set."""
        if not (raw.has_pos or raw.has_vel or raw.has_acc):
            return None
        return raw

    def on_target(self, t_s: float, raw: RawTarget) -> bool:
        ok = super().on_target(t_s, raw)
        if ok:
            self._stream_last_s = t_s
        return ok

    # ----- modes and arming ----------------------------------------------------------
    def mode_refusal(self, t_s: float, mode: Mode) -> str | None:
        """UserModeIntention::change: always_allow while disarmed; armed, the mode must be
        able to run (modeCheck.cpp: OFFBOARD without offboard signal, POSCTL without
        manual control cannot)."""
        if not self.armed:
            return None
        if mode is Mode.OFFBOARD and not self.offboard_signal(t_s):
            return "no offboard signal"
        if mode is Mode.POSCTL:
            return "no manual control input"
        return None

    def set_mode(self, t_s: float, mode: Mode, *, why: str = "commanded") -> int:
        result = super().set_mode(t_s, mode, why=why)
        if result == ACCEPTED:
            self._offboard_fallback = False
            self._delayed = None  # the user took over
            if mode is Mode.TAKEOFF and self.armed and self.body.on_ground:
                self._takeoff_to_mis_alt()
        return result

    def prearm_failure(self, t_s: float) -> str | None:
        """The mode-dependent arming checks (HealthAndArmingChecks: can_arm_mode_flags for
        the current nav_state). Before ``VSIM_PREARM_S`` (measured 6.5 s on SIH, "Ready
        for takeoff!") the estimator check fails ("heading estimate not stable",
        estimatorCheck.cpp, measured at 2.7 s)."""
        if t_s < self.params["VSIM_PREARM_S"] or not self.position_valid:
            return "heading estimate not stable"
        if self.mode in _NOT_ARMABLE:
            return "mode not armable"
        if self.mode is Mode.POSCTL:
            return "No manual control input"  # modeCheck.cpp: no RC, clearArmingBits
        if self.mode is Mode.OFFBOARD and not self.offboard_signal(t_s):
            return "No offboard signal"  # modeCheck.cpp check_modes_offboard_signal
        return None

    def arm_check_failure(self, t_s: float, force: bool) -> str | None:
        """Commander::arm: preflight checks run for every external command (force magic
        21196 does not skip them: run_preflight_checks = from_external || !forced);
        "Arming denied: Resolve system health failures first"."""
        if self.params["VSIM_ARM_DENY"] >= 1:
            return "Arming denied: refused (VSIM_ARM_DENY)"
        if self.prearm_failure(t_s) is not None:
            return "Arming denied: Resolve system health failures first"
        return None

    def on_armed(self, t_s: float) -> None:
        """Commander::arm: "Armed by external command"; with COM_HOME_EN home is re-set
        (HomePosition::setHomePosition)."""
        self.note(SEV_INFO, "Armed by external command")
        if self.params["COM_HOME_EN"] and self.origin_valid:
            self.set_home(self._measure())
        if self.mode is Mode.TAKEOFF:
            self._takeoff_to_mis_alt()

    def disarm_denied_text(self) -> str:
        return "Disarming denied: not landed"  # Commander::disarm

    # ----- takeoff --------------------------------------------------------------------
    def _takeoff_to_mis_alt(self) -> None:
        self.start_takeoff(self.home_or_start[2] - self.params["MIS_TAKEOFF_ALT"])

    def takeoff(self, t_s: float, alt_param: float, relative: bool | None) -> int:
        """navigator/takeoff.cpp Takeoff::set_takeoff_position: param7 is AMSL; NaN is
        the current altitude + MIS_TAKEOFF_ALT; then AUTO.LOITER at the top
        (Commander: takeoff done -> loiter)."""
        if not self.armed:
            self.note(4, "Takeoff denied: disarmed")
            return DENIED
        if math.isfinite(alt_param):
            z_goal = -(alt_param - self.start_amsl_m) if not relative else \
                self.home_or_start[2] - alt_param
        else:
            z_goal = self.body.pos[2] - self.params["MIS_TAKEOFF_ALT"]
        alt = self.home_or_start[2] - z_goal
        if not 0.5 <= alt <= 500.0:
            return DENIED
        self._enter(Mode.TAKEOFF)
        self._offboard_fallback = False
        self.start_takeoff(z_goal)
        return ACCEPTED

    def takeoff_done(self) -> None:
        super().takeoff_done()
        self.mode = Mode.HOLD  # keep the goal: loiter at the top

    # ----- RTL ---------------------------------------------------------------------
    def rtl_return_alt_m(self, dist_m: float, alt_m: float) -> float:
        """navigator/rtl.cpp RTL::computeReturnAltitude (rotary wing, heights above home):
        with RTL_CONE_ANG > 0, d <= NAV_ACC_RAD: 2d; d <= RTL_MIN_DIST:
        min(d / tan(cone), RTL_RETURN_ALT); then at least 2 NAV_ACC_RAD; finally
        math::constrain(ret, current, RTL_RETURN_ALT) (which is the current altitude when
        above RTL_RETURN_ALT: it never descends before returning)."""
        p = self.params
        max_alt = p["RTL_RETURN_ALT"]
        acc = p["NAV_ACC_RAD"]
        if p["RTL_CONE_ANG"] > 0:
            ret = max_alt
            if dist_m <= acc:
                ret = 2.0 * dist_m
            else:
                if dist_m <= p["RTL_MIN_DIST"]:
                    cone = math.radians(min(max(p["RTL_CONE_ANG"], 1.0), 89.0))
                    ret = min(dist_m / math.tan(cone), ret)
                ret = max(ret, 2.0 * acc)
            return alt_m if ret < alt_m else min(ret, max_alt)
        return max(alt_m, max_alt)

    # ----- failsafes -----------------------------------------------------------------
    def failsafe_text(self, why: str, mode: Mode) -> str:
        return "Failsafe activated"  # failsafe/framework.cpp FailsafeBase::notifyUser

    def profile_failsafes(self, t_s: float) -> None:
        if self._delayed is not None:
            due, action = self._delayed
            if t_s >= due:
                self._delayed = None
                super().failsafe(t_s, action, "delayed")
            return
        self._offboard_loss(t_s)

    def _offboard_loss(self, t_s: float) -> None:
        """Offboard loss (failsafe.cpp Failsafe::checkModeFallback): no setpoint newer than
        COM_OF_LOSS_T while the user wants OFFBOARD -> COM_OBL_RC_ACT, 0-2 replaced by
        NAV_RCL_ACT without RC; at once (cannotBeDeferred); cleared when the signal is
        back: the vehicle returns to OFFBOARD (the user intention)."""
        signal = self.offboard_signal(t_s)
        if self._offboard_fallback:
            if signal:
                self._offboard_fallback = False
                self._enter(Mode.OFFBOARD)
            return
        if self.mode is not Mode.OFFBOARD or signal:
            return
        value = int(self.params["COM_OBL_RC_ACT"])
        if value in OFFBOARD_LOSS_NEEDS_RC:
            action = action_from(RCL_ACTIONS, self.params["NAV_RCL_ACT"])
        else:
            action = action_from(OFFBOARD_LOSS_ACTIONS, value)
        mode = {Action.HOLD: Mode.HOLD, Action.RTL: Mode.RTL, Action.LAND: Mode.LAND}[action]
        self._enter(mode)
        self._offboard_fallback = True
        self.note(SEV_CRITICAL, "Failsafe activated")

    def failsafe(self, t_s: float, action: Action, why: str) -> None:
        """Geofence, battery and data-link failsafes (failsafe/failsafe.cpp
        Failsafe::checkStateAndMode, UserTakeoverAllowed::Auto): with COM_FAIL_ACT_T >
        0.1 s an RTL or land first holds that long ("Failsafe activated: entering Hold
        for N seconds", framework.cpp FailsafeBase::notifyUser); a mode change by the
        user meanwhile cancels it."""
        self._offboard_fallback = False
        delay = self.params["COM_FAIL_ACT_T"]
        if action in (Action.RTL, Action.LAND) and delay > 0.1 and self._delayed is None \
                and self.mode not in (Mode.RTL, Mode.LAND):
            self._enter(Mode.HOLD)
            self._delayed = (t_s + delay, action)
            self.note(SEV_CRITICAL, f"Failsafe activated: entering Hold for "
                                    f"{int(delay + 0.5)} seconds")
            return
        super().failsafe(t_s, action, why)
