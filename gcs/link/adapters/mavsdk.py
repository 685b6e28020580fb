"""MAVSDK: a second, independent flight path for field autopilots (PX4-style offboard).

The vehicle is flown by MAVSDK's action plugin (takeoff altitude, arm, takeoff, return
to launch or land, disarm) and offboard plugin (a first setpoint streamed for more than
1 s, ``start()``, then position + velocity + acceleration setpoints at the agent's
rate), and the adapter's own decisions (in control? flight mode, landed, armed) come
from MAVSDK's telemetry plugin. The planner's position state still comes from our link,
which sees the same frames: positions are converted in one tested place (gcs.geo).

MAVSDK runs inside our link (:mod:`gcs.link.adapters.mavsdk_bridge`), so the tlog holds
every frame both clients sent and received, and camera detections are recovered by
our link. MAVSDK's results are raised as :class:`AdapterError` (``arm failed:
COMMAND_DENIED``). Its own timers (command retries, discovery) run on the wall clock;
the adapter's waits run on the injected clock.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

from mavsdk.exceptions import MavsdkError
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import (
    AccelerationNed,
    Offboard,
    OffboardError,
    OffboardResult,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry

from gcs.clock import with_deadline
from gcs.link.adapters.base import AdapterError, Autopilot
from gcs.link.adapters.mavsdk_bridge import MavsdkBridge
from gcs.link.adapters.px4 import Px4Adapter, px4_takeoff_over
from gcs.link.codec import M
from gcs.link.telemetry import VehicleTelemetry
from gcs.link.vehicle import LinkTimeout, VehicleLink

#: PX4 refuses OFFBOARD without a live stream; mission seconds of stream before start()
STREAM_BEFORE_OFFBOARD_S = 1.2
#: offboard start() results worth another try (the stream may not have been seen yet)
RETRY_OFFBOARD = (OffboardResult.COMMAND_DENIED, OffboardResult.BUSY, OffboardResult.TIMEOUT)
OFFBOARD_ATTEMPTS = 5


@dataclass(frozen=True, kw_only=True)
class MavsdkView:
    """The vehicle as MAVSDK's telemetry plugin reports it (None: not heard yet)."""

    armed: bool | None = None
    flight_mode: FlightMode | None = None
    landed_state: LandedState | None = None


def adapter_error(action: str, e: Exception) -> AdapterError:
    """A MAVSDK error as ours: the action we attempted and MAVSDK's result name."""
    result = getattr(e, "result", None)
    name = getattr(result, "name", None)
    return AdapterError(action, name if name is not None else (str(e) or type(e).__name__))


class MavsdkAdapter(Autopilot):
    name = "mavsdk"
    mav_autopilot = M.MAV_AUTOPILOT_PX4
    setpoint_loss = ("COM_OF_LOSS_T", 1.0)  # commander/.../offboardCheck.cpp

    def __init__(self, link: VehicleLink, *, discovery_timeout_s: float = 20.0,
                 **kw: float) -> None:
        super().__init__(link, **kw)
        self.discovery_timeout_s = discovery_timeout_s
        self.bridge = MavsdkBridge(link)
        self.view = MavsdkView()
        self._changed = asyncio.Event()
        self._action: Action | None = None
        self._offboard: Offboard | None = None
        self._telemetry: Telemetry | None = None

    # ----- lifecycle -------------------------------------------------------------
    async def start(self) -> None:
        self.bridge.open()
        system = await self.bridge.first_autopilot(self.discovery_timeout_s)
        if system is None:
            raise AdapterError("discover the autopilot", "NO_SYSTEM")
        self._action, self._offboard = Action(system), Offboard(system)
        self._telemetry = tel = Telemetry(system)
        loop = asyncio.get_running_loop()

        def on(field: str) -> Callable[[Any, Any], None]:
            def callback(value: Any, _user_data: Any) -> None:  # on a MAVSDK thread
                with contextlib.suppress(RuntimeError):  # the loop is gone
                    loop.call_soon_threadsafe(self._update, field, value)
            return callback

        tel.subscribe_armed(on("armed"))
        tel.subscribe_flight_mode(on("flight_mode"))
        tel.subscribe_landed_state(on("landed_state"))

    async def close(self) -> None:
        for plugin in (self._telemetry, self._offboard, self._action):
            if plugin is not None:
                plugin.destroy()
        self._telemetry = self._offboard = self._action = None
        self.bridge.close()

    def _update(self, field: str, value: Any) -> None:
        self.view = replace(self.view, **{field: value})
        self._changed.set()

    async def _call(self, action: str, fn: Callable[..., Any], *args: Any) -> None:
        """A blocking MAVSDK request on a worker thread; its failure as AdapterError."""
        try:
            await asyncio.to_thread(fn, *args)
        except MavsdkError as e:
            raise adapter_error(action, e) from None

    async def wait_view(self, what: str, pred: Callable[[MavsdkView], bool],
                        timeout_s: float) -> MavsdkView:
        """Wait (injected clock) until MAVSDK's telemetry satisfies ``pred``."""
        clock = self.link.clock
        deadline = clock.now() + timeout_s
        while not pred(self.view):
            self._changed.clear()
            try:
                await with_deadline(clock, self._changed.wait(), deadline)
            except TimeoutError:
                raise LinkTimeout(self.link.sysid, f"{what} (MAVSDK)", timeout_s) from None
        return self.view

    # ----- the flight ------------------------------------------------------------
    async def arm_once(self) -> None:
        await self._call("arm", self._action.arm)

    async def takeoff(self, alt_m: float) -> None:
        action = self._action
        await self._call("set takeoff altitude", action.set_takeoff_altitude, float(alt_m))
        await Px4Adapter.set_hold(self)  # armable without RC (see gcs.link.adapters.px4)
        armed_at = await self.arm_when_ready()
        await self.home_after_arming(armed_at)
        await self._call("takeoff", action.takeoff)
        # PX4 climbs to MIS_TAKEOFF_ALT above where it stands: home, set at arming
        await self.link.wait_for(f"climb to {alt_m:.1f} m above home",
                                 px4_takeoff_over(self.home_amsl_m() + alt_m),
                                 max(self.timeout_s, 20.0 + alt_m))

    async def start_offboard(self) -> None:
        clock = self.link.clock
        await clock.sleep_until(clock.now() + STREAM_BEFORE_OFFBOARD_S)
        for attempt in range(OFFBOARD_ATTEMPTS):
            try:
                await self._call("offboard start", self._offboard.start)
                break
            except AdapterError as e:
                if e.result not in {r.name for r in RETRY_OFFBOARD} or \
                        attempt == OFFBOARD_ATTEMPTS - 1:
                    raise
                await clock.sleep_until(clock.now() + 0.5)
        await self.wait_view("OFFBOARD mode", lambda v: v.flight_mode == FlightMode.OFFBOARD, 5.0)

    def send_setpoint(self, p_ned: Sequence[float], v_ned: Sequence[float],
                      a_ned: Sequence[float]) -> None:
        """Position, velocity and acceleration (NED); MAVSDK sends it at once (no wait
        for an answer), so it is called on the event loop at the agent's rate."""
        (pn, pe, pd), (vn, ve, vd), (an, ae, ad) = (map(float, x) for x in (p_ned, v_ned, a_ned))
        try:
            self._offboard.set_position_velocity_acceleration_ned(
                PositionNedYaw(pn, pe, pd, 0.0), VelocityNedYaw(vn, ve, vd, 0.0),
                AccelerationNed(an, ae, ad))
        except OffboardError as e:
            raise adapter_error("offboard setpoint", e) from None

    async def go_home(self, action: str = "rtl") -> None:
        if action == "rtl":
            await self._call("return to launch", self._action.return_to_launch)
        else:
            await self._call("land", self._action.land)

    async def wait_landed_disarmed(self, timeout_s: float) -> VehicleTelemetry:
        await self.wait_view("landed", lambda v: v.landed_state == LandedState.ON_GROUND,
                             timeout_s)
        try:
            await self.wait_view("disarmed", lambda v: v.armed is False, 5.0)
        except LinkTimeout:  # then disarm it ourselves
            await self._call("disarm", self._action.disarm)
            await self.wait_view("disarmed", lambda v: v.armed is False, 5.0)
        return await self.link.wait_for("disarmed", lambda s: not s.armed and s.on_ground, 5.0)

    def stats(self) -> dict[str, int]:
        return asdict(self.bridge.counters)

    def in_control(self, s: VehicleTelemetry) -> bool:
        v = self.view
        return bool(v.armed) and v.flight_mode == FlightMode.OFFBOARD

    def mode_name(self, s: VehicleTelemetry | None = None) -> str:
        mode = self.view.flight_mode
        return mode.name if mode is not None else "UNKNOWN"
