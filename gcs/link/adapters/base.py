"""What every autopilot adapter offers the agent, and what they share.

The agent calls, in order: :meth:`preflight`, :meth:`takeoff` (mode, arm, climb to the
search altitude), :meth:`start_offboard` while it already streams setpoints with
:meth:`send_setpoint`, then :meth:`go_home` and :meth:`wait_landed_disarmed`. All
positions are the vehicle's local NED frame (its EKF origin); altitudes are metres
above home, which the autopilot sets again when it arms.

Preflight, as a real vehicle needs it: the autopilot component's heartbeat, of the
autopilot the mission names (``mav_autopilot``) and a multirotor; the telemetry streams
requested (gcs.link.streams); a valid position, which a real autopilot reports only once
its estimator uses GPS (ArduCopter about 41 s after boot); home and its place in the
local frame; the battery (a reading of -1 is unknown, not empty). Arming waits for the
autopilot's pre-arm checks and tries again while they refuse, up to ``arm_timeout_s``.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Sequence

from gcs.link.codec import M
from gcs.link.commands import RESULT_NAMES, CommandError, CommandRejected
from gcs.link.params import ParamError
from gcs.link.streams import request_streams
from gcs.link.telemetry import VehicleTelemetry
from gcs.link.vehicle import LinkTimeout, VehicleLink

log = logging.getLogger("gcs.link")

AUTOPILOT_NAMES = {M.MAV_AUTOPILOT_PX4: "PX4", M.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot",
                   M.MAV_AUTOPILOT_GENERIC: "a generic autopilot"}
#: MAV_TYPEs this service flies: multirotors and helicopters (they hover)
ROTORCRAFT = frozenset({M.MAV_TYPE_QUADROTOR, M.MAV_TYPE_COAXIAL, M.MAV_TYPE_HELICOPTER,
                        M.MAV_TYPE_HEXAROTOR, M.MAV_TYPE_OCTOROTOR, M.MAV_TYPE_TRICOPTER,
                        M.MAV_TYPE_DODECAROTOR, M.MAV_TYPE_DECAROTOR})
#: how often a refused arm is tried again, and a missing message requested again (s)
ARM_RETRY_S = 3.0
NUDGE_S = 2.0
#: how long to wait for the home the autopilot sets at arming before flying on the old
HOME_AFTER_ARM_S = 5.0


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


def frame_known(s: VehicleTelemetry) -> bool:
    """Home is known, with its place in the local frame."""
    return s.home_wgs84 is not None and s.home_local_m is not None


class Autopilot:
    name = "base"
    #: the HEARTBEAT.autopilot this adapter flies (None: any)
    mav_autopilot: int | None = None
    #: the parameter bounding how long the autopilot flies on without a new setpoint,
    #: and its default in s (gcs.deadlines)
    setpoint_loss: tuple[str, float] = ("none", float("inf"))

    def __init__(self, link: VehicleLink, *, min_battery: float = 0.3,
                 timeout_s: float = 30.0, ready_timeout_s: float = 180.0,
                 arm_timeout_s: float = 60.0) -> None:
        self.link = link
        self.min_battery = min_battery
        self.timeout_s = timeout_s
        #: GPS fix and estimator: a real autopilot needs tens of seconds after boot
        self.ready_timeout_s = ready_timeout_s
        self.arm_timeout_s = arm_timeout_s
        #: arm requests the autopilot refused before one was accepted
        self.arm_refusals = 0
        #: warnings for the report (battery unknown, home not renewed at arming, ...)
        self.notes: list[str] = []

    @property
    def state(self) -> VehicleTelemetry:
        return self.link.state

    async def start(self) -> None:
        """Open whatever the adapter needs beyond the link (MAVSDK: its own client)."""

    async def close(self) -> None:
        """Release what :meth:`start` opened."""

    # ----- preflight -----------------------------------------------------------------
    async def connect(self) -> VehicleTelemetry:
        """The autopilot's heartbeat, checked, and the streams requested."""
        link = self.link
        s = await link.wait_for("heartbeat", lambda s: s.heartbeat_t_s is not None,
                                self.timeout_s)
        self.check_identity(s)
        await request_streams(link)
        return link.state

    def check_identity(self, s: VehicleTelemetry) -> None:
        """The autopilot and the vehicle type the mission expects, or PreflightError."""
        want = self.mav_autopilot
        if want is not None and s.autopilot != want:
            got = AUTOPILOT_NAMES.get(s.autopilot, "an unknown autopilot")
            raise PreflightError(self.link.sysid, (
                f"its HEARTBEAT says {got} (MAV_AUTOPILOT {s.autopilot}), the mission says "
                f"autopilot = \"{self.name}\" ({AUTOPILOT_NAMES[want]}): set the vehicle's "
                "autopilot in the mission file to match"))
        if s.vehicle_type not in ROTORCRAFT:
            enum = M.enums["MAV_TYPE"].get(s.vehicle_type)
            raise PreflightError(self.link.sysid, (
                f"its HEARTBEAT says type {enum.name if enum else s.vehicle_type}; this "
                "service flies multirotors only"))

    async def preflight(self) -> VehicleTelemetry:
        """Connect; then a valid position, home in the local frame, the battery."""
        link = self.link
        await self.connect()
        await link.wait_for("valid position (GPS fix and estimator)",
                            lambda s: s.position_valid, self.ready_timeout_s)
        await self.wait_home(self.timeout_s)
        s = await link.wait_for("battery status (SYS_STATUS)",
                                lambda s: s.sys_status_t_s is not None, self.timeout_s)
        if s.battery_fraction is None:
            self.note("battery charge unknown: the autopilot reports -1 (no current sensor?)")
        elif s.battery_fraction < self.min_battery:
            raise PreflightError(link.sysid, f"battery {s.battery_fraction:.0%} is below "
                                             f"{self.min_battery:.0%}")
        if s.armed:
            raise PreflightError(link.sysid, "already armed")
        return s

    def note(self, text: str) -> None:
        self.notes.append(text)
        log.warning("vehicle %d: %s", self.link.sysid, text)

    async def wait_home(self, timeout_s: float, *, after_s: float | None = None
                        ) -> VehicleTelemetry:
        """Home and its place in the local frame (received after ``after_s``, clock time,
        if given), asking for HOME_POSITION (and GPS_GLOBAL_ORIGIN where home has no
        local position) again every NUDGE_S: PX4 sends the origin only when it changes,
        ArduPilot home only when it is set or at the requested rate."""
        def ready(s: VehicleTelemetry) -> bool:
            fresh = after_s is None or (s.home_t_s is not None and s.home_t_s >= after_s)
            return fresh and frame_known(s)

        ids = [M.MAVLINK_MSG_ID_HOME_POSITION]
        what = "home position" if after_s is None else "home position set at arming"
        return await self.wait_nudged(what, ready, timeout_s, lambda: ids + (
            [M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN] if self.state.home_ned_m is None else []))

    async def wait_nudged(self, what: str, pred: Callable[[VehicleTelemetry], bool],
                          timeout_s: float, ids: Callable[[], list[int]]
                          ) -> VehicleTelemetry:
        """Wait for ``pred``, requesting the messages ``ids()`` every NUDGE_S meanwhile."""
        link = self.link
        deadline = link.clock.now() + timeout_s
        while True:
            left = deadline - link.clock.now()
            try:
                return await link.wait_for(what, pred, max(0.0, min(NUDGE_S, left)))
            except LinkTimeout as e:
                if left <= NUDGE_S:
                    raise LinkTimeout(link.sysid, what, timeout_s, e.hint) from None
            for msg_id in ids():
                with contextlib.suppress(CommandError):
                    await link.command(M.MAV_CMD_REQUEST_MESSAGE, (msg_id,), timeout_s=0.5,
                                       attempts=1)

    async def set_return_altitude(self, alt_m: float) -> None:
        """The vehicle's RTL altitude (metres above home: ArduPilot RTL_ALT in cm, PX4
        RTL_RETURN_ALT), so vehicles returning at once do not share an altitude, and its
        altitude cone off (gcs.link.params.RTL_CONE: with the cone a return that starts
        near home stays lower, at an altitude another vehicle may share); a vehicle that
        does not take both is not flown (PreflightError)."""
        try:
            await self.link.params.set_rtl_altitude_m(alt_m)
            await self.link.params.set_rtl_cone_off()
        except ParamError as e:
            raise PreflightError(self.link.sysid, f"return altitude {alt_m:g} m not set: "
                                                  f"{e.name}: {e.reason}") from None

    # ----- arming ---------------------------------------------------------------------
    async def arm_once(self) -> None:
        """One arm request (CommandRejected or AdapterError when refused)."""
        await self.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,))

    async def arm_when_ready(self) -> float:
        """Arm once the pre-arm checks pass, trying again every ARM_RETRY_S while the
        autopilot refuses (PX4 TEMPORARILY_REJECTED, ArduPilot FAILED), up to
        ``arm_timeout_s``; returns the clock time of the accepted arm. A check that
        never reports the pre-arm bit does not block: the arm is tried anyway."""
        link, clock = self.link, self.link.clock
        deadline = clock.now() + self.arm_timeout_s
        while True:
            with contextlib.suppress(LinkTimeout):
                await link.wait_for("pre-arm checks", lambda s: s.prearm_ok,
                                    max(0.0, min(ARM_RETRY_S, deadline - clock.now())))
            try:
                await self.arm_once()
                return clock.now()
            except (CommandRejected, AdapterError) as e:
                self.arm_refusals += 1
                if clock.now() + ARM_RETRY_S > deadline:
                    raise PreflightError(link.sysid, (
                        f"not ready to arm within {self.arm_timeout_s:g} s "
                        f"(run.arm_timeout_s): {_refusal(e)}")) from None
                log.info("vehicle %d: arm refused (%s), trying again", link.sysid,
                         _refusal(e))
            await clock.sleep_until(clock.now() + ARM_RETRY_S)

    async def home_after_arming(self, armed_at_s: float) -> None:
        """The home the autopilot set at arming (PX4 Commander::arm, ArduPilot
        AP_Arming_Copter::arm); a vehicle that does not send it in time flies on the old
        one (noted)."""
        try:
            await self.wait_home(HOME_AFTER_ARM_S, after_s=armed_at_s)
        except LinkTimeout:
            self.note(f"no HOME_POSITION within {HOME_AFTER_ARM_S:g} s of arming: "
                      "altitudes are above the home set before arming")

    # ----- flight -----------------------------------------------------------------------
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

    async def wait_altitude(self, alt_m: float, timeout_s: float, tol_m: float = 0.3) -> None:
        """Until the vehicle is within ``tol_m`` of ``alt_m`` above home, or higher."""
        def high_enough(s: VehicleTelemetry) -> bool:
            alt = s.alt_above_home_m
            return alt is not None and alt >= alt_m - tol_m

        await self.link.wait_for(f"climb to {alt_m:.1f} m above home", high_enough, timeout_s)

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


def _refusal(e: Exception) -> str:
    if isinstance(e, CommandRejected):
        return RESULT_NAMES.get(e.result, str(e.result))
    return str(e)
