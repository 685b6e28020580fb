"""The parameter protocol (gcs.link.params) against real ``python -m vehicle_sim`` processes
(px4 and ardupilot profiles) on loopback UDP: floats, integers bytewise (PX4) and C-cast
(ArduPilot), a refused value, an unknown name; and, on a manual clock without sockets,
the retry pacing and how the integer encoding is chosen."""

from __future__ import annotations

import asyncio
import os
import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from link_helpers import from_vehicle, settle

import vehicle_sim
from gcs.clock import ManualClock, WallClock
from gcs.link.codec import M
from gcs.link.connection import MavConnection
from gcs.link.params import BYTEWISE, C_CAST, ParamClient, ParamError
from gcs.link.vehicle import VehicleLink

INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32


class ParamLink(VehicleLink):
    """A VehicleLink with its PARAM_VALUEs routed to a ParamClient (the one line
    VehicleLink.handle is to get), and every message it sends kept."""

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.params = ParamClient.for_link(self)
        self.sent_msgs: list = []

    def send(self, msg) -> None:
        self.sent_msgs.append(msg)
        super().send(msg)

    def handle(self, msg) -> None:
        super().handle(msg)
        if msg.get_type() == "PARAM_VALUE":
            self.params.on_param_value(msg)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_sim(profile: str):
    """A vehicle_sim process listening on a loopback port; yields the port."""
    port = free_udp_port()
    root = str(Path(vehicle_sim.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "vehicle_sim", "--sysid", "1", "--profile",
                             profile, "--connect", f"udpin:127.0.0.1:{port}"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    yield port
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


@pytest.fixture(scope="module")
def px4_port():
    yield from start_sim("px4")


@pytest.fixture(scope="module")
def ardupilot_port():
    yield from start_sim("ardupilot")


BOTH = pytest.mark.parametrize("profile", ["px4", "ardupilot"])


async def connect(port: int, **kw) -> ParamLink:
    """A ground link to the simulator, once its heartbeat has arrived (it answers only
    peers that have sent it something: our GCS heartbeat)."""
    conn = await MavConnection(f"udpout:127.0.0.1:{port}").open()
    link = ParamLink(conn=conn, sysid=1, clock=WallClock(), **kw)
    link.beat = asyncio.ensure_future(link.heartbeat_loop())
    await link.wait_for("heartbeat", lambda s: s.heartbeat_t_s is not None, 20.0)
    return link


async def close(link: ParamLink) -> None:
    link.beat.cancel()
    link.close()
    link.conn.close()


def run(coro_fn, port: int):
    async def main():
        link = await connect(port)
        try:
            return await coro_fn(link)
        finally:
            await close(link)
    return asyncio.run(main())


def param_sets(link: ParamLink) -> list:
    return [m for m in link.sent_msgs if m.get_type() == "PARAM_SET"]


def test_px4_float_and_rtl_altitude(px4_port):
    port = px4_port

    async def body(link):
        p = link.params
        assert p.encoding == BYTEWISE  # HEARTBEAT autopilot 12
        assert await p.set_param("RTL_RETURN_ALT", 45.5) == 45.5
        assert await p.get_param("RTL_RETURN_ALT") == 45.5
        assert p.types["RTL_RETURN_ALT"] == REAL32
        assert await p.set_rtl_altitude_m(37.0) == 37.0
        assert param_sets(link)[-1].param_id == "RTL_RETURN_ALT"

    run(body, port)


def test_px4_integers_travel_bytewise(px4_port):
    port = px4_port

    async def body(link):
        p = link.params
        assert await p.set_param("NAV_DLL_ACT", 2) == 2.0
        (sent,) = param_sets(link)
        assert sent.param_type == INT32
        assert struct.pack("<f", sent.param_value) == struct.pack("<i", 2)  # not 2.0
        assert await p.get_param("NAV_DLL_ACT") == 2.0
        # the same value sent C-cast means 0x40000000 to PX4: out of range, refused
        wrong = ParamClient(target_system=1, clock=link.clock, send=link.send, encoding=C_CAST)
        wrong.types["NAV_DLL_ACT"] = INT32
        link.params = wrong
        with pytest.raises(ParamError, match="NAV_DLL_ACT: refused: value in force is"):
            await wrong.set_param("NAV_DLL_ACT", 3)

    run(body, port)


def test_ardupilot_rtl_alt_in_centimetres_and_integers_c_cast(ardupilot_port):
    port = ardupilot_port

    async def body(link):
        p = link.params
        assert p.encoding == C_CAST  # HEARTBEAT autopilot 3
        assert await p.set_param("RTL_ALT", 2500) == 2500.0
        assert await p.set_rtl_altitude_m(30.0) == 30.0
        assert param_sets(link)[-1].param_value == 3000.0
        assert await p.get_param("RTL_ALT") == 3000.0
        assert await p.set_param("FS_GCS_ENABLE", 1) == 1.0
        sent = param_sets(link)[-1]
        assert (sent.param_type, sent.param_value) == (INT32, 1.0)

    run(body, port)


@BOTH
def test_an_out_of_range_value_is_refused_with_the_value_in_force(profile, request):
    port = request.getfixturevalue(f"{profile}_port")
    name, bad = ("RTL_RETURN_ALT", 500.0) if profile == "px4" else ("RTL_ALT", 10.0)

    async def body(link):
        before = await link.params.get_param(name)
        with pytest.raises(ParamError) as info:
            await link.params.set_param(name, bad)
        assert str(info.value) == (f"vehicle 1: parameter {name}: refused: value in force is "
                                   f"{before:g} (asked for {bad:g})")
        assert await link.params.get_param(name) == before

    run(body, port)


@BOTH
def test_an_unknown_name_is_not_answered_and_fails_after_the_retries(profile, request):
    port = request.getfixturevalue(f"{profile}_port")

    async def body(link):
        with pytest.raises(ParamError) as info:
            await link.params.set_param("NO_SUCH_PARAM", 1.0, timeout_s=0.2, attempts=3)
        assert str(info.value) == "vehicle 1: parameter NO_SUCH_PARAM: not answered after 3 tries"
        reads = [m for m in link.sent_msgs if m.get_type() == "PARAM_REQUEST_READ"]
        assert len(reads) == 3 and all(m.param_index == -1 for m in reads)
        assert not param_sets(link)  # the type was never learnt: nothing set blindly

    run(body, port)


def test_values_the_type_cannot_hold_are_refused_before_anything_is_sent(px4_port):
    port = px4_port

    async def body(link):
        p = link.params
        await p.get_param("NAV_DLL_ACT")
        n = len(link.sent_msgs)
        for value, expected in ((1.5, "expected a whole number"),
                                (2 ** 31, "expected a whole number -2147483648..2147483647"),
                                (float("nan"), "expected a finite number")):
            with pytest.raises(ParamError, match=expected):
                await p.set_param("NAV_DLL_ACT", value)
        with pytest.raises(ParamError, match="expected a name of 1..16 ASCII characters"):
            await p.get_param("A_NAME_LONGER_THAN_16")
        assert len(link.sent_msgs) == n

    run(body, port)


# ----- without sockets --------------------------------------------------------------------
def value_msg(name: str, value: float, kind: int = REAL32, comp: int = 1):
    return from_vehicle(M.MAVLink_param_value_message(name.encode(), value, kind, 10, 3),
                        compid=comp)


def test_retries_follow_the_injected_clock_and_a_late_answer_is_taken():
    async def main():
        clock = ManualClock()
        sent: list = []
        p = ParamClient(target_system=2, clock=clock, send=sent.append)
        task = asyncio.ensure_future(p.get_param("MPC_XY_VEL_MAX", timeout_s=1.0, attempts=3))
        await settle()
        clock.advance(0.9)
        await settle()
        assert len(sent) == 1  # no retry before the timeout
        clock.advance(0.2)
        await settle()
        assert len(sent) == 2 and p.retries == 1
        assert not p.on_param_value(value_msg("MPC_XY_VEL_MAX", 7.0, comp=100))  # a camera
        assert not p.on_param_value(value_msg("OTHER", 1.0))
        assert p.on_param_value(value_msg("MPC_XY_VEL_MAX", 7.0))
        assert await task == 7.0 and p.unmatched == 2

    asyncio.run(main())


def test_the_integer_encoding_comes_from_capabilities_then_the_heartbeat():
    autopilot: list[int | None] = [None]
    p = ParamClient(target_system=1, clock=ManualClock(), send=lambda m: None,
                    autopilot=lambda: autopilot[0])
    assert p.encoding is None
    autopilot[0] = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert p.encoding == C_CAST
    caps = M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    p.on_autopilot_version(from_vehicle(M.MAVLink_autopilot_version_message(
        caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)))
    assert p.encoding == BYTEWISE
    assert ParamClient(target_system=1, clock=ManualClock(), send=lambda m: None,
                       encoding=C_CAST).encoding == C_CAST


def test_an_integer_cannot_be_read_before_the_autopilot_is_known():
    async def main():
        p = ParamClient(target_system=4, clock=ManualClock(), send=lambda m: None)
        task = asyncio.ensure_future(p.get_param("NAV_DLL_ACT"))
        await settle()
        p.on_param_value(value_msg("NAV_DLL_ACT", 0.0, INT32))
        with pytest.raises(ParamError) as info:
            await task
        assert str(info.value).startswith("vehicle 4: parameter NAV_DLL_ACT: INT32 values are "
                                          "carried bytewise (PX4) or C-cast (ArduPilot)")

    asyncio.run(main())
