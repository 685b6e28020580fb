"""PX4: Hold (AUTO.LOITER), arm once the pre-arm checks pass, NAV_TAKEOFF to an AMSL
altitude (PX4/PX4-Autopilot src/modules/navigator/navigator_main.cpp: param7 is AMSL),
then OFFBOARD once setpoints have streamed for more than one second.

The takeoff is over when PX4 says so: its navigator ends AUTO.TAKEOFF once the global
altitude is within NAV_MC_ALT_RAD of the takeoff altitude and hands over to AUTO.LOITER
(src/modules/navigator/takeoff.cpp Takeoff::on_active, mode_completed). The ground takes
either sign (:func:`px4_takeoff_over`, also used by the MAVSDK adapter, which flies PX4):
the switch to AUTO.LOITER after AUTO.TAKEOFF, or GLOBAL_POSITION_INT's AMSL altitude
within NAV_MC_ALT_RAD of the target. It does not judge by HOME_POSITION's local
z: in PX4 SIH SITL flights (build 02e73e3b) HOME_POSITION's z and altitude move by up to
2 m in flight, their sum staying put, while the AMSL target PX4 flies to does not move.

Hold first: without RC, Position mode is not armable (commander
HealthAndArmingChecks/checks/modeCheck.cpp) and PX4 answers the arm with
TEMPORARILY_REJECTED. The takeoff altitude is taken from the home PX4 sets at arming
(Commander::arm). PX4 itself accepts OFFBOARD once one setpoint is newer than
COM_OF_LOSS_T (offboardCheck.cpp); the stream runs longer first, as PX4's offboard
documentation asks.

custom_mode = main << 16 | sub << 24 (main 3 POSCTL, 4 AUTO, 6 OFFBOARD; AUTO sub
2 TAKEOFF, 3 LOITER, 4 MISSION, 5 RTL, 6 LAND).
"""

from __future__ import annotations

from collections.abc import Callable

from gcs.link.adapters.base import Autopilot
from gcs.link.codec import M
from gcs.link.commands import CommandRejected
from gcs.link.telemetry import VehicleTelemetry

MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
              7: "STABILIZED"}
AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
MAIN_AUTO, MAIN_OFFBOARD = 4, 6
SUB_TAKEOFF, SUB_LOITER = 2, 3
#: navigator_params.c NAV_MC_ALT_RAD default: the multicopter altitude acceptance radius
NAV_MC_ALT_RAD_M = 0.8
STREAM_BEFORE_OFFBOARD_S = 1.2


def px4_modes(custom_mode: int) -> tuple[int, int]:
    """(main mode, AUTO sub mode) of a PX4 HEARTBEAT's custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_takeoff_over(target_amsl_m: float) -> Callable[[VehicleTelemetry], bool]:
    """A ``wait_for`` predicate: PX4 has ended a takeoff to ``target_amsl_m`` (switched
    AUTO.TAKEOFF to AUTO.LOITER, or the AMSL altitude is within NAV_MC_ALT_RAD of it)."""
    was_taking_off = False

    def over(s: VehicleTelemetry) -> bool:
        nonlocal was_taking_off
        main, sub = px4_modes(s.custom_mode)
        if s.armed and main == MAIN_AUTO and sub == SUB_TAKEOFF:
            was_taking_off = True
        elif was_taking_off and s.armed and main == MAIN_AUTO and sub == SUB_LOITER:
            return True
        return s.alt_amsl_m is not None and s.alt_amsl_m >= target_amsl_m - NAV_MC_ALT_RAD_M

    return over


def px4_mode_name(custom_mode: int) -> str:
    main, sub = px4_modes(custom_mode)
    name = MAIN_NAMES.get(main, str(main))
    return f"{name}.{AUTO_NAMES.get(sub, sub)}" if main == 4 else name


class Px4Adapter(Autopilot):
    name = "px4"
    mav_autopilot = M.MAV_AUTOPILOT_PX4
    setpoint_loss = ("COM_OF_LOSS_T", 1.0)  # commander/.../offboardCheck.cpp

    async def set_hold(self) -> None:
        link = self.link
        hold = MAIN_AUTO << 16 | SUB_LOITER << 24
        if self.state.custom_mode & 0xFFFF0000 != hold:
            await link.command(M.MAV_CMD_DO_SET_MODE,
                               (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_AUTO, SUB_LOITER))

    async def takeoff(self, alt_m: float) -> None:
        link = self.link
        await self.set_hold()
        armed_at = await self.arm_when_ready()
        await self.home_after_arming(armed_at)
        target_amsl_m = self.home_amsl_m() + alt_m
        await link.command(M.MAV_CMD_NAV_TAKEOFF,
                           (-1, 0, 0, float("nan"), float("nan"), float("nan"), target_amsl_m))
        await link.wait_for(f"climb to {alt_m:.1f} m above home",
                            px4_takeoff_over(target_amsl_m), max(self.timeout_s, 20.0 + alt_m))

    async def start_offboard(self) -> None:
        link = self.link
        await link.clock.sleep_until(link.clock.now() + STREAM_BEFORE_OFFBOARD_S)
        for attempt in range(5):
            try:
                await link.command(M.MAV_CMD_DO_SET_MODE,
                                   (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_OFFBOARD, 0))
                break
            except CommandRejected as e:
                if e.result != M.MAV_RESULT_TEMPORARILY_REJECTED or attempt == 4:
                    raise
                await link.clock.sleep_until(link.clock.now() + 0.5)
        await link.wait_for("OFFBOARD mode",
                            lambda s: px4_modes(s.custom_mode)[0] == MAIN_OFFBOARD, 5.0)

    def in_control(self, s: VehicleTelemetry) -> bool:
        return s.armed and px4_modes(s.custom_mode)[0] == MAIN_OFFBOARD

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        return px4_mode_name((s or self.state).custom_mode)
