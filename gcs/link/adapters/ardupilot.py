"""ArduPilot Copter: GUIDED, arm, then NAV_TAKEOFF (altitude above home). GUIDED takes
SET_POSITION_TARGET_LOCAL_NED directly, so no extra mode switch is needed to search."""

from __future__ import annotations

from gcs.link.adapters.base import Autopilot
from gcs.link.codec import M
from gcs.link.telemetry import VehicleTelemetry

COPTER_MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                9: "LAND", 16: "POSHOLD"}
GUIDED = 4


class ArduPilotAdapter(Autopilot):
    name = "ardupilot"

    async def takeoff(self, alt_m: float) -> None:
        link = self.link
        await link.command(M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED))
        await link.wait_for("GUIDED mode", lambda s: s.custom_mode == GUIDED, 5.0)
        await link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        await link.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt_m))
        await self.wait_altitude(alt_m, self.timeout_s)

    async def start_offboard(self) -> None:
        """Already in GUIDED: setpoints are flown as they arrive."""

    async def resume_control(self) -> None:
        """GUIDED again if a failsafe (or a pilot) changed the mode while we were away."""
        if self.state.custom_mode != GUIDED:
            await self.link.command(M.MAV_CMD_DO_SET_MODE,
                                    (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED))
            await self.link.wait_for("GUIDED mode", lambda s: s.custom_mode == GUIDED, 5.0)

    def in_control(self, s: VehicleTelemetry) -> bool:
        return s.armed and s.custom_mode == GUIDED

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        mode = (s or self.state).custom_mode
        return COPTER_MODES.get(mode, str(mode))
