"""PX4 behaviour, after PX4's offboard-mode and parameter documentation.

- ``custom_mode = main << 16 | sub << 24``. Main modes used: POSCTL 3, AUTO 4,
  OFFBOARD 6; AUTO sub modes: TAKEOFF 2, LOITER 3, RTL 5, LAND 6.
- OFFBOARD is refused unless setpoints have streamed for more than 1 s at 2 Hz or
  faster (gaps of at most 0.5 s). Any type_mask combination is accepted, per axis, as
  long as something is set. If the stream stops for ``COM_OF_LOSS_T`` seconds in
  OFFBOARD, ``COM_OBL_RC_ACT`` is applied.
- ``NAV_TAKEOFF`` (armed) enters AUTO.TAKEOFF to ``param7`` (AMSL; NaN means
  ``MIS_TAKEOFF_ALT`` above home) and switches to AUTO.LOITER at the top.
- Integer parameters are encoded bytewise.
"""

from __future__ import annotations

import math

from vehicle_sim.dynamics import Limits
from vehicle_sim.params import ParamDef
from vehicle_sim.profiles.base import (
    ACCEPTED,
    DENIED,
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
    Mode.TAKEOFF: (MAIN_AUTO, SUB_TAKEOFF),
    Mode.HOLD: (MAIN_AUTO, SUB_LOITER),
    Mode.RTL: (MAIN_AUTO, SUB_RTL),
    Mode.LAND: (MAIN_AUTO, SUB_LAND),
    Mode.OFFBOARD: (MAIN_OFFBOARD, 0),
}
# COM_OBL_RC_ACT: 0 position, 1 altitude, 2 manual (no RC here: all hold), 3 return,
# 4 land, 5 hold
OFFBOARD_LOSS_ACTIONS = {0: Action.HOLD, 1: Action.HOLD, 2: Action.HOLD, 3: Action.RTL,
                         4: Action.LAND, 5: Action.HOLD}
# GF_ACTION: 0 none, 1 warning, 2 hold, 3 return, 5 land (4 terminate is not simulated)
FENCE_ACTIONS = {0: Action.NONE, 1: Action.WARN, 2: Action.HOLD, 3: Action.RTL, 5: Action.LAND}
# COM_LOW_BAT_ACT (simplified): 0 warning, 1 return, 2 land
BATTERY_ACTIONS = {0: Action.WARN, 1: Action.RTL, 2: Action.LAND}
# NAV_DLL_ACT: 0 disabled, 1 hold, 2 return, 3 land
DLL_ACTIONS = {0: Action.NONE, 1: Action.HOLD, 2: Action.RTL, 3: Action.LAND}

STREAM_GAP_MAX_S = 0.5  # 2 Hz or faster
STREAM_MIN_S = 1.0


def _p(name: str, default: float, lo: float, hi: float, doc: str, *, is_int: bool = False):
    return ParamDef(name=name, default=default, min=lo, max=hi, is_int=is_int, doc=doc)


PX4_PARAMS = [
    _p("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "offboard setpoint loss timeout, s"),
    _p("COM_OBL_RC_ACT", 0, 0, 5, "offboard loss action", is_int=True),
    _p("COM_DL_LOSS_T", 10.0, 5.0, 300.0, "GCS data link loss timeout, s"),
    _p("NAV_DLL_ACT", 0, 0, 3, "data link loss action", is_int=True),
    _p("COM_DISARM_LAND", 2.0, -1.0, 20.0, "disarm after landing, s"),
    _p("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "disarm if no takeoff after arming, s"),
    _p("GF_ACTION", 2, 0, 5, "geofence breach action", is_int=True),
    _p("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "max distance from home, m (0 off)"),
    _p("GF_MAX_VER_DIST", 120.0, 0.0, 10000.0, "max altitude above home, m (0 off)"),
    _p("BAT_LOW_THR", 0.15, 0.12, 0.5, "low battery warning level"),
    _p("BAT_CRIT_THR", 0.07, 0.05, 0.25, "critical level: COM_LOW_BAT_ACT"),
    _p("COM_LOW_BAT_ACT", 1, 0, 2, "battery failsafe action", is_int=True),
    _p("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "takeoff altitude, m"),
    _p("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "takeoff climb speed, m/s"),
    _p("MPC_LAND_SPEED", 0.7, 0.6, 2.0, "landing descent speed, m/s"),
    _p("MPC_XY_VEL_MAX", 5.0, 0.0, 20.0, "max horizontal speed, m/s"),
    _p("MPC_ACC_HOR", 3.0, 2.0, 15.0, "max horizontal acceleration, m/s^2"),
    _p("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "max climb speed, m/s"),
    _p("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "max descent speed, m/s"),
    _p("RTL_RETURN_ALT", 30.0, 0.0, 150.0, "RTL altitude above home, m"),
    _p("VSIM_BAT_DRAIN", 1.0, 0.0, 1000.0, "simulator: battery drain multiplier"),
    _p("VSIM_ARM_DENY", 0, 0, 1, "simulator: 1 refuses every arm request", is_int=True),
]


class Px4Autopilot(Autopilot):
    name = "px4"
    mav_autopilot = 12  # MAV_AUTOPILOT_PX4
    param_bytewise = True
    setpoints_lift_off = True

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._stream_start_s = -math.inf
        self._stream_last_s = -math.inf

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
            land_speed_mps=p["MPC_LAND_SPEED"], rtl_alt_m=p["RTL_RETURN_ALT"],
            fence_action=action_from(FENCE_ACTIONS, p["GF_ACTION"]),
            fence_alt_max_m=p["GF_MAX_VER_DIST"], fence_radius_m=p["GF_MAX_HOR_DIST"],
            battery_action=action_from(BATTERY_ACTIONS, p["COM_LOW_BAT_ACT"]),
            battery_low_fraction=p["BAT_CRIT_THR"],
            gcs_loss_action=action_from(DLL_ACTIONS, p["NAV_DLL_ACT"]),
            gcs_loss_timeout_s=p["COM_DL_LOSS_T"],
            disarm_after_land_s=max(p["COM_DISARM_LAND"], 0.0),
            disarm_preflight_s=max(p["COM_DISARM_PRFLT"], 0.0),
        )

    def encode_mode(self) -> int:
        main, sub = _MODE_CODES.get(self.mode, (MAIN_POSCTL, 0))
        return main << 16 | sub << 24

    def decode_mode(self, base_mode: float, main: float, sub: float) -> Mode | None:
        if not int(base_mode) & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return None
        if int(main) == MAIN_POSCTL:
            return Mode.HOLD
        for mode, code in _MODE_CODES.items():
            if code == (int(main), int(sub)) or (code[0] == MAIN_OFFBOARD == int(main)):
                return mode
        return None

    def decode_custom_mode(self, base_mode: int, custom_mode: int) -> Mode | None:
        return self.decode_mode(base_mode, (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def stream_ok(self, t_s: float) -> bool:
        current = t_s - self._stream_last_s <= STREAM_GAP_MAX_S
        return current and self._stream_last_s - self._stream_start_s > STREAM_MIN_S

    def mode_refusal(self, t_s: float, mode: Mode) -> str | None:
        if mode is Mode.OFFBOARD and self.mode is not Mode.OFFBOARD and not self.stream_ok(t_s):
            return "no offboard setpoint stream"
        if mode is Mode.TAKEOFF:
            return "use NAV_TAKEOFF"
        return None

    def accept_target(self, raw: RawTarget) -> RawTarget | None:
        if not (raw.has_pos or raw.has_vel or raw.has_acc):
            return None
        return raw

    def on_target(self, t_s: float, raw: RawTarget) -> bool:
        ok = super().on_target(t_s, raw)
        if ok:
            if t_s - self._stream_last_s > STREAM_GAP_MAX_S:
                self._stream_start_s = t_s
            self._stream_last_s = t_s
        return ok

    def takeoff(self, t_s: float, alt_param: float, relative: bool | None) -> int:
        if not self.armed:
            self.note(4, "Takeoff denied: disarmed")
            return DENIED
        if math.isfinite(alt_param):
            alt = alt_param if relative else alt_param - self.home_amsl_m
        else:
            alt = self.params["MIS_TAKEOFF_ALT"]
        if not 0.5 <= alt <= 500.0:
            return DENIED
        self._enter(Mode.TAKEOFF)
        self.start_takeoff(alt)
        return ACCEPTED

    def takeoff_done(self) -> None:
        super().takeoff_done()
        self.mode = Mode.HOLD  # keep the goal: loiter at the top

    def profile_failsafes(self, t_s: float) -> None:
        if self.mode is not Mode.OFFBOARD:
            return
        lost = t_s - self._stream_last_s > self.params["COM_OF_LOSS_T"]
        action = action_from(OFFBOARD_LOSS_ACTIONS, self.params["COM_OBL_RC_ACT"])
        self._trip(t_s, "offboard", lost, action, "offboard setpoints lost")
