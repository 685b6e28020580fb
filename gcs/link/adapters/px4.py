"""PX4: arm, NAV_TAKEOFF to an AMSL altitude, then OFFBOARD once setpoints have
streamed for more than one second (PX4 refuses OFFBOARD without a live stream).

custom_mode = main << 16 | sub << 24 (main 3 POSCTL, 4 AUTO, 6 OFFBOARD; AUTO sub
2 TAKEOFF, 3 LOITER, 4 MISSION, 5 RTL, 6 LAND).
"""

from __future__ import annotations

from gcs.link.adapters.base import Autopilot
from gcs.link.codec import M
from gcs.link.commands import CommandRejected
from gcs.link.telemetry import VehicleTelemetry

MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
              7: "STABILIZED"}
AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
MAIN_OFFBOARD = 6
STREAM_BEFORE_OFFBOARD_S = 1.2


def px4_mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = MAIN_NAMES.get(main, str(main))
    return f"{name}.{AUTO_NAMES.get(sub, sub)}" if main == 4 else name


class Px4Adapter(Autopilot):
    name = "px4"

    async def takeoff(self, alt_m: float) -> None:
        link = self.link
        await link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        await link.command(M.MAV_CMD_NAV_TAKEOFF,
                           (-1, 0, 0, float("nan"), float("nan"), float("nan"),
                            self.home_amsl_m() + alt_m))
        await self.wait_altitude(alt_m, self.timeout_s)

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
                            lambda s: (s.custom_mode >> 16) & 0xFF == MAIN_OFFBOARD, 5.0)

    def in_control(self, s: VehicleTelemetry) -> bool:
        return s.armed and (s.custom_mode >> 16) & 0xFF == MAIN_OFFBOARD

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        return px4_mode_name((s or self.state).custom_mode)
