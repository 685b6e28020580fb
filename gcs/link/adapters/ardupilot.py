"""ArduPilot Copter: GUIDED, arm once the pre-arm checks pass, then NAV_TAKEOFF (metres
above home: ArduCopter/GCS_MAVLink_Copter.cpp ``handle_MAV_CMD_NAV_TAKEOFF``). GUIDED
flies SET_POSITION_TARGET_LOCAL_NED directly, so no extra mode switch is needed to
search. The takeoff is sent at once after arming: ArduCopter disarms a vehicle that has
not taken off within DISARM_DELAY (10 s; ArduCopter/motors.cpp ``auto_disarm_check``)."""

from __future__ import annotations

from gcs.link.adapters.base import Autopilot
from gcs.link.codec import M
from gcs.link.telemetry import VehicleTelemetry

COPTER_MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
                9: "LAND", 16: "POSHOLD"}
GUIDED = 4


class ArduPilotAdapter(Autopilot):
    name = "ardupilot"
    mav_autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    setpoint_loss = ("GUID_TIMEOUT", 3.0)  # ArduCopter/mode_guided.cpp, get_timeout_ms

    async def set_guided(self) -> None:
        link = self.link
        if self.state.custom_mode != GUIDED:
            await link.command(M.MAV_CMD_DO_SET_MODE,
                               (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED))
        await link.wait_for("GUIDED mode", lambda s: s.custom_mode == GUIDED, 5.0)

    async def takeoff(self, alt_m: float) -> None:
        # GUIDED first: ArduCopter's pre-arm checks depend on the mode (GUIDED needs a
        # position estimate: AP_Arming_Copter::mandatory_gps_checks)
        await self.set_guided()
        armed_at = await self.arm_when_ready()
        await self.link.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt_m))
        await self.home_after_arming(armed_at)
        await self.wait_altitude(alt_m, max(self.timeout_s, 20.0 + alt_m))

    async def start_offboard(self) -> None:
        """Already in GUIDED: setpoints are flown as they arrive."""

    async def resume_control(self) -> None:
        """GUIDED again if a failsafe (or a pilot) changed the mode while we were away."""
        await self.set_guided()

    def in_control(self, s: VehicleTelemetry) -> bool:
        return s.armed and s.custom_mode == GUIDED

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        mode = (s or self.state).custom_mode
        return COPTER_MODES.get(mode, str(mode))
