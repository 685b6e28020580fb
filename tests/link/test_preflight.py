"""The adapters' preflight and takeoff against a scripted vehicle (no sockets): what real
firmware needs of a ground station, item by item.

The vehicle here answers commands as the firmware does (ACK results from a policy the
test sets) and sends only what the test pushes; the clock is manual and is moved on by
a ticker, so timeouts and retries run in simulated time.
"""

from __future__ import annotations

import asyncio
import contextlib

import pytest
from link_helpers import settle

from gcs.clock import ManualClock
from gcs.link.adapters import PreflightError, make_adapter
from gcs.link.codec import Codec, M, decode_datagram
from gcs.link.connection import MavConnection
from gcs.link.streams import REQUESTED_HZ, UNREAD
from gcs.link.vehicle import LinkTimeout, VehicleLink

LAT, LON = 473977420, 85455940


class ScriptedVehicle(MavConnection):
    """A connection whose far end is a pretend autopilot: every COMMAND_LONG is answered
    at once with ``policy(command, params)``; PARAM_SET is echoed."""

    def __init__(self, autopilot: int = M.MAV_AUTOPILOT_PX4,
                 vehicle_type: int = M.MAV_TYPE_QUADROTOR) -> None:
        super().__init__("udpin:127.0.0.1:0")
        self.autopilot, self.vehicle_type = autopilot, vehicle_type
        self.codec = Codec(sysid=1, compid=1)
        self.commands: list[tuple[int, tuple[float, ...]]] = []
        self.policy = lambda command, params: M.MAV_RESULT_ACCEPTED
        self.on_command = lambda command, params: None
        self.base_mode = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.custom_mode = 4 << 16 | 3 << 24 if autopilot == M.MAV_AUTOPILOT_PX4 else 0

    def push(self, msg, comp: int = 1) -> None:
        self.receive(Codec(sysid=1, compid=comp).encode(msg))

    def heartbeat(self) -> None:
        self.push(M.MAVLink_heartbeat_message(self.vehicle_type, self.autopilot, self.base_mode,
                                              self.custom_mode, 4, 3))

    def send(self, frame: bytes) -> bool:
        for msg in decode_datagram(frame)[0]:
            kind = msg.get_type()
            if kind == "COMMAND_LONG":
                p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                     msg.param7)
                self.commands.append((msg.command, p))
                result = self.policy(msg.command, p)
                asyncio.get_running_loop().call_soon(
                    self.push, M.MAVLink_command_ack_message(msg.command, result, 0, 0, 255, 190))
                if result == M.MAV_RESULT_ACCEPTED:
                    self.on_command(msg.command, p)
            elif kind in ("PARAM_SET", "PARAM_REQUEST_READ"):
                value = getattr(msg, "param_value", 30.0)
                name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
                asyncio.get_running_loop().call_soon(self.push, M.MAVLink_param_value_message(
                    name.encode(), value, M.MAV_PARAM_TYPE_REAL32, 100, 7))
        return True

    def sent(self, command: int) -> list[tuple[float, ...]]:
        return [p for c, p in self.commands if c == command]

    def position(self, z: float = 0.0, home_z: float = 0.0, home_alt_mm: int = 490495,
                 battery: int = 90) -> None:
        self.push(M.MAVLink_local_position_ned_message(1000, 0.0, 0.0, z, 0, 0, 0))
        self.push(M.MAVLink_global_position_int_message(1000, LAT, LON, home_alt_mm, 0, 0, 0,
                                                        0, 0))
        self.push(M.MAVLink_home_position_message(LAT, LON, home_alt_mm, 0.0, 0.0, home_z,
                                                  [1, 0, 0, 0], 0, 0, 0))
        self.push(M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_ON_GROUND))
        health = M.MAV_SYS_STATUS_PREARM_CHECK
        self.push(M.MAVLink_sys_status_message(0, 0, health, 0, 16000, -1, battery, 0, 0, 0,
                                               0, 0, 0))


async def ticker(clock: ManualClock) -> None:
    while True:
        clock.advance(0.05)
        await settle(5)


def fly(body, autopilot: int = M.MAV_AUTOPILOT_PX4, vehicle_type: int = M.MAV_TYPE_QUADROTOR,
        adapter: str = "px4", **kw):
    async def main():
        clock = ManualClock(1.0)
        conn = ScriptedVehicle(autopilot, vehicle_type)
        link = VehicleLink(conn=conn, sysid=1, clock=clock)
        ap = make_adapter(adapter, link, **kw)
        tick = asyncio.ensure_future(ticker(clock))
        try:
            return await asyncio.wait_for(body(conn, link, ap, clock), 20.0)
        finally:
            tick.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await tick
            link.close()

    return asyncio.run(main())


def test_preflight_asks_for_every_stream_and_waits_for_position_home_and_battery():
    """ArduCopter streams nothing until asked and PX4's Normal link sends its local position
    at 1 Hz: the ground asks for each message it reads, and switches off what PX4 streams
    unasked that it does not read; the position comes tens of seconds after boot on real
    firmware, so preflight waits for it; battery -1 is unknown."""
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        task = asyncio.ensure_future(ap.preflight())
        await clock.sleep_until(clock.now() + 10.0)  # no position yet: still waiting
        assert not task.done()
        asked = {int(p[0]): p[1] for p in conn.sent(M.MAV_CMD_SET_MESSAGE_INTERVAL)}
        assert asked == {**{i: pytest.approx(1e6 / hz) for i, hz in REQUESTED_HZ.items()},
                         **{i: -1.0 for i in UNREAD}}  # what it does not read: off
        assert set(link.stream_results.values()) == {"ACCEPTED"}
        assert set(link.streams_off) == {M.mavlink_map[i].msgname for i in UNREAD}
        conn.position(battery=-1)
        s = await task
        assert s.position_valid and s.battery_fraction is None
        assert any("battery charge unknown" in n for n in ap.notes)

    fly(body)


def test_home_is_requested_again_until_it_comes():
    """PX4 sends GPS_GLOBAL_ORIGIN only when it changes and ArduPilot HOME_POSITION only
    when home is set: a ground that joins later asks with REQUEST_MESSAGE."""
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        conn.push(M.MAVLink_local_position_ned_message(1000, 0.0, 0.0, 0.0, 0, 0, 0))
        conn.push(M.MAVLink_global_position_int_message(1000, LAT, LON, 490000, 0, 0, 0, 0, 0))
        task = asyncio.ensure_future(ap.preflight())
        await clock.sleep_until(clock.now() + 7.0)
        asked = [int(p[0]) for p in conn.sent(M.MAV_CMD_REQUEST_MESSAGE)]
        assert asked.count(M.MAVLINK_MSG_ID_HOME_POSITION) >= 2
        conn.position()
        await task

    fly(body)


@pytest.mark.parametrize("adapter, autopilot, fragment", [
    ("px4", M.MAV_AUTOPILOT_ARDUPILOTMEGA, 'says ArduPilot (MAV_AUTOPILOT 3), the mission says '
                                           'autopilot = "px4" (PX4)'),
    ("ardupilot", M.MAV_AUTOPILOT_PX4, 'says PX4 (MAV_AUTOPILOT 12), the mission says '
                                       'autopilot = "ardupilot" (ArduPilot)'),
])
def test_an_autopilot_other_than_the_missions_is_a_one_line_error(adapter, autopilot, fragment):
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        with pytest.raises(PreflightError) as info:
            await ap.preflight()
        return str(info.value)

    text = fly(body, autopilot=autopilot, adapter=adapter)
    assert fragment in text and text.startswith("vehicle 1: preflight: its HEARTBEAT")
    assert "\n" not in text


def test_a_fixed_wing_is_refused():
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        with pytest.raises(PreflightError) as info:
            await ap.preflight()
        return str(info.value)

    text = fly(body, vehicle_type=M.MAV_TYPE_FIXED_WING)
    assert "type MAV_TYPE_FIXED_WING; this service flies multirotors only" in text


def test_a_refused_arm_is_tried_again_until_the_prearm_checks_pass():
    """Real firmware refuses to arm for a while after boot (PX4 TEMPORARILY_REJECTED,
    ArduPilot FAILED); the ground tries again rather than giving up on the first one."""
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        conn.position()
        await ap.preflight()
        refusals = iter([M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_FAILED])

        def policy(command, p):
            if command == M.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 1:
                return next(refusals, M.MAV_RESULT_ACCEPTED)
            return M.MAV_RESULT_ACCEPTED

        conn.policy = policy
        t0 = clock.now()
        armed_at = await ap.arm_when_ready()
        assert ap.arm_refusals == 2 and len(conn.sent(M.MAV_CMD_COMPONENT_ARM_DISARM)) == 3
        assert armed_at - t0 >= 6.0  # 3 s between tries

    fly(body)


def test_arming_that_never_passes_ends_in_one_line_after_the_timeout():
    async def body(conn, link, ap, clock):
        conn.heartbeat()
        conn.position()
        await ap.preflight()
        conn.policy = lambda c, p: (M.MAV_RESULT_TEMPORARILY_REJECTED
                                    if c == M.MAV_CMD_COMPONENT_ARM_DISARM else 0)
        with pytest.raises(PreflightError) as info:
            await ap.arm_when_ready()
        return str(info.value), ap.arm_refusals

    text, refusals = fly(body, arm_timeout_s=10.0)
    assert text == ("vehicle 1: preflight: not ready to arm within 10 s (run.arm_timeout_s): "
                    "TEMPORARILY_REJECTED") and refusals >= 3


def arm_and_set_home(conn, home_alt_mm: int, home_z: float):
    """PX4 Commander::arm: armed, and home set again where the vehicle stands."""
    conn.base_mode |= M.MAV_MODE_FLAG_SAFETY_ARMED
    asyncio.get_running_loop().call_soon(conn.push, M.MAVLink_home_position_message(
        LAT, LON, home_alt_mm, 0.0, 0.0, home_z, [1, 0, 0, 0], 0, 0, 0))


def climb(conn, points):
    """Local z and AMSL altitude (mm) pushed in order, as the vehicle climbs."""
    loop = asyncio.get_running_loop()
    for z, alt_mm in points:
        loop.call_soon(conn.push, M.MAVLink_local_position_ned_message(2000, 0.0, 0.0, z,
                                                                        0, 0, 0))
        loop.call_soon(conn.push, M.MAVLink_global_position_int_message(
            2000, LAT, LON, alt_mm, 0, 0, 0, 0, 0))


def test_px4_takeoff_goes_to_the_altitude_above_the_home_set_at_arming():
    """Home is set again at arming, and it is not the EKF origin: the takeoff target is
    home's AMSL altitude plus the search altitude; the climb is over when the AMSL
    altitude is within NAV_MC_ALT_RAD of it (navigator takeoff.cpp)."""
    async def body(conn, link, ap, clock):
        conn.custom_mode = 3 << 16  # in Position mode, which PX4 will not arm without RC
        conn.heartbeat()
        conn.position(home_z=0.0, home_alt_mm=490000)
        await ap.preflight()

        def on_command(command, p):
            if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                arm_and_set_home(conn, 490670, -0.67)
            if command == M.MAV_CMD_NAV_TAKEOFF:
                # climbs to 15.67 m above the origin: 15.0 above home
                climb(conn, [(-5.0, 495000), (-14.0, 504000), (-15.2, 505200),
                             (-15.67, 505670)])

        conn.on_command = on_command
        await ap.takeoff(15.0)
        (tk,) = conn.sent(M.MAV_CMD_NAV_TAKEOFF)
        assert tk[6] == pytest.approx(490.67 + 15.0)
        assert link.state.alt_amsl_m >= 505.67 - 0.8
        assert link.state.alt_above_home_m > 14.0
        (mode,) = conn.sent(M.MAV_CMD_DO_SET_MODE)
        assert mode[1:3] == (4.0, 3.0)  # Hold (AUTO.LOITER) first: armable without RC

    fly(body)


async def take_off_to_10_m(conn, ap, climbs) -> None:
    """Preflight, then a PX4 takeoff to 10 m above a home at 488 m AMSL; ``climbs()`` (a
    coroutine) plays the vehicle once it accepts NAV_TAKEOFF."""
    conn.heartbeat()
    conn.position(home_z=0.0, home_alt_mm=488000)
    await ap.preflight()

    def on_command(command, p):
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            arm_and_set_home(conn, 488000, 0.0)
        if command == M.MAV_CMD_NAV_TAKEOFF:
            asyncio.get_running_loop().create_task(climbs())

    conn.on_command = on_command
    await ap.takeoff(10.0)


def test_px4_takeoff_is_over_when_px4_says_so_though_home_moves_in_flight():
    """On PX4 SIH, HOME_POSITION's altitude and local z move by a metre in flight while
    the vehicle holds the AMSL altitude it was sent to: judged by home_z - z the climb
    would never end. PX4 ends it itself, AUTO.TAKEOFF to AUTO.LOITER, and so does the
    ground, with the AMSL altitude still short of the target's acceptance radius."""
    async def body(conn, link, ap, clock):
        async def px4_climbs():
            conn.custom_mode = 4 << 16 | 2 << 24
            conn.heartbeat()
            await clock.sleep_until(clock.now() + 1.0)
            # home's altitude goes down 1.2 m in flight; the vehicle hovers 9.0 m above
            # the origin, 1.0 m short of the target in AMSL
            conn.push(M.MAVLink_home_position_message(LAT, LON, 486800, 0.0, 0.0, 1.2,
                                                      [1, 0, 0, 0], 0, 0, 0))
            climb(conn, [(-4.0, 492000), (-9.0, 497000)])
            await clock.sleep_until(clock.now() + 1.0)
            conn.custom_mode = 4 << 16 | 3 << 24
            conn.heartbeat()

        await take_off_to_10_m(conn, ap, px4_climbs)
        assert link.state.alt_amsl_m == pytest.approx(497.0)
        assert (link.state.custom_mode >> 24) & 0xFF == 3

    fly(body)


def test_px4_takeoff_short_of_the_target_and_still_taking_off_times_out():
    """A vehicle that stays in AUTO.TAKEOFF below the acceptance radius is not taken to be
    up: the wait ends in a one-line timeout naming the climb."""
    async def body(conn, link, ap, clock):
        async def stays_short():
            conn.custom_mode = 4 << 16 | 2 << 24
            conn.heartbeat()
            climb(conn, [(-4.0, 492000), (-9.0, 497100)])  # 0.9 m short

        with pytest.raises(LinkTimeout) as info:
            await take_off_to_10_m(conn, ap, stays_short)
        return str(info.value)

    text = fly(body)
    assert "climb to 10.0 m above home: not within 30 s" in text
