"""What every autopilot adapter offers the agent, and what they share.

The agent calls, in order: :meth:`preflight`, :meth:`takeoff` (mode, arm, climb to the
search altitude), :meth:`start_offboard` while it already streams setpoints with
:meth:`send_setpoint`, then :meth:`go_home` and :meth:`wait_landed_disarmed`. All
positions are the vehicle's local NED frame; altitudes are metres above home.
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs.link.codec import M
from gcs.link.telemetry import VehicleTelemetry
from gcs.link.vehicle import VehicleLink


class PreflightError(Exception):
    """A vehicle that is not ready to fly; the text says why."""

    def __init__(self, sysid: int, reason: str) -> None:
        super().__init__(sysid, reason)
        self.sysid, self.reason = sysid, reason

    def __str__(self) -> str:
        return f"vehicle {self.sysid}: preflight: {self.reason}"


class AdapterError(Exception):
    """An autopilot library refused or failed an action (MAVSDK: its result enum name)."""

    def __init__(self, action: str, result: str) -> None:
        super().__init__(action, result)
        self.action, self.result = action, result

    def __str__(self) -> str:
        return f"{self.action} failed: {self.result}"


class Autopilot:
    name = "base"

    def __init__(self, link: VehicleLink, *, min_battery: float = 0.3,
                 timeout_s: float = 30.0) -> None:
        self.link = link
        self.min_battery = min_battery
        self.timeout_s = timeout_s

    @property
    def state(self) -> VehicleTelemetry:
        return self.link.state

    async def start(self) -> None:
        """Open whatever the adapter needs beyond the link (MAVSDK: its own client)."""

    async def close(self) -> None:
        """Release what :meth:`start` opened."""

    async def preflight(self) -> VehicleTelemetry:
        """Heartbeat, a valid position, home and the local origin set, enough battery."""
        link = self.link
        await link.wait_for("heartbeat", lambda s: s.heartbeat_t_s is not None, self.timeout_s)
        await link.wait_for("valid position", lambda s: s.position_valid, self.timeout_s)
        s = await link.wait_for("home position and local origin",
                                lambda s: s.home_wgs84 is not None and s.origin_wgs84 is not None,
                                self.timeout_s)
        s = await link.wait_for("battery status", lambda s: s.battery_fraction is not None,
                                self.timeout_s)
        if s.battery_fraction < self.min_battery:
            raise PreflightError(link.sysid, f"battery {s.battery_fraction:.0%} is below "
                                             f"{self.min_battery:.0%}")
        if s.armed:
            raise PreflightError(link.sysid, "already armed")
        return s

    async def takeoff(self, alt_m: float) -> None:
        raise NotImplementedError

    async def start_offboard(self) -> None:
        """Hand control to the setpoint stream (which must already be running)."""
        raise NotImplementedError

    async def resume_control(self) -> None:
        """Take control back of a vehicle already flying (a resumed ground service), with
        the setpoint stream running; default: as :meth:`start_offboard`."""
        await self.start_offboard()

    def send_setpoint(self, p_ned: Sequence[float], v_ned: Sequence[float],
                      a_ned: Sequence[float]) -> None:
        self.link.send_setpoint(p_ned, v_ned, a_ned)

    async def go_home(self, action: str = "rtl") -> None:
        """``rtl``: return and land at home; ``land``: land where the vehicle is."""
        cmd = M.MAV_CMD_NAV_RETURN_TO_LAUNCH if action == "rtl" else M.MAV_CMD_NAV_LAND
        await self.link.command(cmd, (), timeout_s=1.0, attempts=5)

    async def wait_landed_disarmed(self, timeout_s: float) -> VehicleTelemetry:
        s = await self.link.wait_for("landed", lambda s: s.on_ground, timeout_s)
        if s.armed:
            try:
                return await self.link.wait_for("disarmed", lambda s: not s.armed, 5.0)
            except Exception:  # noqa: BLE001 - then disarm it ourselves
                await self.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (0,))
        return await self.link.wait_for("disarmed", lambda s: not s.armed, 5.0)

    async def wait_altitude(self, alt_m: float, timeout_s: float, tol_m: float = 0.15) -> None:
        await self.link.wait_for(
            f"climb to {alt_m:.1f} m",
            lambda s: s.pos_ned_m is not None and -s.pos_ned_m[2] >= alt_m - tol_m, timeout_s)

    def in_control(self, s: VehicleTelemetry) -> bool:
        """Is the vehicle armed and flying our setpoints (OFFBOARD, GUIDED)?"""
        raise NotImplementedError

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        return str((s or self.state).custom_mode)

    def stats(self) -> dict[str, int]:
        """Counters of the adapter's own (report.json ``link.adapter``)."""
        return {}

    def home_amsl_m(self) -> float:
        home = self.state.home_wgs84
        return home[2] if home is not None else 0.0
