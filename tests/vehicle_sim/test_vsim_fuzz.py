"""Property-based fuzzing of vehicle_sim's MAVLink input path (hypothesis), without sockets.

Datagrams go in where the socket delivers them (``UdpLink.datagram_received``), through
the decoder and the routing by ``target_system`` to the endpoints and the profiles; the
physics then runs on. Frames are built with pymavlink's own MAVLink 2 encoder. Checked:
nothing raises (no handler or telemetry errors either), malformed datagrams are counted,
absurd setpoints are refused and counted and never reach the dynamics, the vehicle's
state stays finite, and a vehicle never acts on a message addressed to another system.

``tests/vehicle_sim/test_vsim_robustness.py`` sends 10,000 bad datagrams over a real
socket; this file explores the message contents. Example counts are bounded and the
search is derandomized, so the file runs in seconds and the same way every time.
"""

from __future__ import annotations

import copy
import math
from functools import cache

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vsim_helpers import READY

from vehicle_sim.endpoint import VehicleEndpoint
from vehicle_sim.profiles.base import Mode
from vehicle_sim.setpoints import MAX_ACC_MPS2, MAX_POS_M, MAX_VEL_MPS
from vehicle_sim.transport import ConnSpec, UdpLink, decode_datagram
from vehicle_sim.vehicle import SimVehicle, VehicleConfig

M = mavlink
DT = 0.02
FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
GCS = (255, 190)

# ----- a link with two flying vehicles, no socket ---------------------------------------


@cache
def _flying(profile: str, sysid: int) -> SimVehicle:
    """A vehicle of ``profile`` hovering at 5 m in OFFBOARD (PX4) / GUIDED (ArduPilot)."""
    v = SimVehicle(VehicleConfig(sysid=sysid, profile=profile, start_xy_m=(10.0 * sysid, 0.0),
                                 params=dict(READY)))
    v.step(0.0, 0.0)
    ap, t = v.autopilot, 0.0
    hold = mavlink.MAVLink_set_position_target_local_ned_message(
        0, sysid, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
    from vehicle_sim.setpoints import target_from_local

    if profile == "ardupilot":
        assert ap.set_mode(t, Mode.OFFBOARD) == 0
    assert ap.arm(t, True, False) == 0 and ap.takeoff(t, 5.0 if profile == "ardupilot"
                                                       else float("nan"), None) == 0
    for _ in range(300):
        t += DT
        if profile == "px4" and t > 4.0:
            assert ap.on_target(t, target_from_local(hold, v.body.pos))
        v.step(t, DT)
    if profile == "px4":
        assert ap.set_mode(t, Mode.OFFBOARD) == 0
    assert ap.mode is Mode.OFFBOARD and ap.armed and not v.body.on_ground
    return v


class Sim:
    """Two vehicles (sysids 1 and 2) of one profile sharing one in-memory link."""

    def __init__(self, profile: str) -> None:
        self.t = 6.0
        self.link = UdpLink(ConnSpec(mode="udpin", host="127.0.0.1", port=0), lambda: self.t)
        self.sent: list[bytes] = []
        self.vehicles = [copy.deepcopy(_flying(profile, s)) for s in (1, 2)]
        self.eps = [VehicleEndpoint(v, self.sent.append, link_stats=self.link.stats)
                    for v in self.vehicles]
        for ep in self.eps:
            self.link.endpoints[ep.sysid] = ep

    def receive(self, data: bytes) -> None:
        self.link.datagram_received(data, ("127.0.0.1", 14550))

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / DT))):
            self.t += DT
            for v in self.vehicles:
                v.step(self.t, DT)
            for ep in self.eps:
                ep.tick(self.t)

    def assert_sane(self) -> None:
        assert self.link.handler_errors == 0
        for v, ep in zip(self.vehicles, self.eps, strict=True):
            assert ep.telemetry_errors == 0
            b = v.body
            for x in (*b.pos, *b.vel, *b.acc, b.yaw, b.yaw_rate, v.battery.remaining_mah):
                assert math.isfinite(x)
            assert b.pos[2] <= 0.0
            target = v.autopilot.target
            if target is not None:
                _assert_plausible_target(target)
            for name, value in v.autopilot.params.values.items():
                d = v.autopilot.params.defs[name]
                assert math.isfinite(value) and d.min <= value <= d.max, name
            assert all(math.isfinite(s) and s >= 0 for s in ep.intervals_s.values())
            assert len(ep.commands._last) <= ep.commands.max_entries


def _assert_plausible_target(target) -> None:
    for values, limit in ((target.pos_ned_m, MAX_POS_M), (target.vel_ned_mps, MAX_VEL_MPS),
                          (target.acc_ned_mps2, MAX_ACC_MPS2)):
        for x in values:
            assert x is None or (math.isfinite(x) and abs(x) <= limit)
    for x in (target.yaw_rad, target.yaw_rate_radps):
        assert x is None or math.isfinite(x)


def snapshot(v: SimVehicle, ep: VehicleEndpoint) -> tuple:
    """Everything a message could change about a vehicle, to compare before and after."""
    ap = v.autopilot
    return (ap.mode, ap.armed, ap.target, ap.target_t_s, ap._goal, dict(ap.params.values),
            dict(ep.intervals_s), ep.commands_executed, ep.setpoints_rejected,
            tuple(v.body.pos), tuple(v.body.vel))


class _Out:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, b: bytes) -> None:
        self.frames.append(bytes(b))


def encode(msg, sysid: int = GCS[0], compid: int = GCS[1]) -> bytes:
    """``msg`` as one MAVLink 2 frame from (sysid, compid), by pymavlink's encoder."""
    out = _Out()
    mavlink.MAVLink(out, srcSystem=sysid, srcComponent=compid).send(msg)
    return out.frames[-1]


# ----- strategies -----------------------------------------------------------------------

SYS1 = st.just(1)
f32 = st.floats(width=32)  # every float32: NaN, +-inf, huge, tiny, -0.0
PLAUSIBLE = st.floats(-50, 50, width=32)
ABSURD = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -1.5e6, 2e3]), f32)


@st.composite
def floats(draw, n: int) -> list[float]:
    """``n`` float32 fields: plausible ones with up to three replaced by absurd values, so
    that a message with one bad field among good ones is common; or all drawn freely."""
    if draw(st.booleans()):
        return [draw(f32) for _ in range(n)]
    values = [draw(PLAUSIBLE) for _ in range(n)]
    for k in draw(st.lists(st.integers(0, n - 1), max_size=3)):
        values[k] = draw(ABSURD)
    return values
u8, u16 = st.integers(0, 255), st.integers(0, 0xFFFF)
u32, i32 = st.integers(0, 0xFFFFFFFF), st.integers(-(2**31), 2**31 - 1)
#: half the time a frame the message supports, else any number
LOCAL_FRAMES = st.one_of(st.sampled_from([M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED]),
                         u8)
GLOBAL_FRAMES = st.one_of(st.sampled_from([M.MAV_FRAME_GLOBAL_INT,
                                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT]), u8)
FRAMES = st.one_of(LOCAL_FRAMES, GLOBAL_FRAMES)
MASKS = st.one_of(st.sampled_from([0, 0b110111111000, 0b110111000111, 0b110000000000,
                                   0b111111111111, 0b110111000000]), u16)


@st.composite
def local_targets(draw, target_system=SYS1):
    return mavlink.MAVLink_set_position_target_local_ned_message(
        draw(u32), draw(target_system), draw(st.sampled_from([0, 1])), draw(LOCAL_FRAMES),
        draw(MASKS), *draw(floats(11)))


@st.composite
def global_targets(draw, target_system=SYS1):
    return mavlink.MAVLink_set_position_target_global_int_message(
        draw(u32), draw(target_system), draw(st.sampled_from([0, 1])), draw(GLOBAL_FRAMES),
        draw(MASKS), draw(i32), draw(i32), *draw(floats(9)))


COMMANDS = st.one_of(st.sampled_from([400, 22, 21, 20, 176, 510, 511, 512, 520, 2520, 31000]),
                     u16)


@st.composite
def commands(draw, target_system=SYS1):
    return mavlink.MAVLink_command_long_message(
        draw(target_system), draw(st.sampled_from([0, 1, 100, 77])), draw(COMMANDS), draw(u8),
        *draw(floats(7)))


@st.composite
def command_ints(draw, target_system=SYS1):
    return mavlink.MAVLink_command_int_message(
        draw(target_system), draw(st.sampled_from([0, 1, 100])), draw(FRAMES), draw(COMMANDS),
        draw(st.integers(0, 1)), draw(st.integers(0, 1)), *draw(floats(4)),
        draw(i32), draw(i32), draw(f32))


PARAM_NAMES = st.one_of(st.sampled_from(["COM_OF_LOSS_T", "MPC_XY_VEL_MAX", "NAV_DLL_ACT",
                                         "GF_ACTION", "WPNAV_SPEED", "VSIM_BAT_DRAIN",
                                         "FENCE_ENABLE", "NOPE"]),
                        st.text("ABCDEFGHIJKLMNOPQRSTUVWXYZ_", max_size=16))


@st.composite
def others(draw, target_system=SYS1):
    """The other handled messages with a target_system, every field drawn."""
    ts = draw(target_system)
    kind = draw(st.sampled_from(["set_mode", "param_set", "param_read", "param_list",
                                 "mission_list"]))
    if kind == "set_mode":
        return mavlink.MAVLink_set_mode_message(ts, draw(u8), draw(u32))
    if kind == "param_set":
        return mavlink.MAVLink_param_set_message(ts, draw(st.sampled_from([0, 1])),
                                                 draw(PARAM_NAMES).encode(), draw(f32), draw(u8))
    if kind == "param_read":
        return mavlink.MAVLink_param_request_read_message(ts, 1, draw(PARAM_NAMES).encode(),
                                                          draw(st.integers(-32768, 32767)))
    if kind == "param_list":
        return mavlink.MAVLink_param_request_list_message(ts, 1)
    return mavlink.MAVLink_mission_request_list_message(ts, 1, draw(u8))


def addressed(target_system) -> st.SearchStrategy:
    return st.one_of(local_targets(target_system), global_targets(target_system),
                     commands(target_system), command_ints(target_system), others(target_system))


PROFILE = st.sampled_from(["px4", "ardupilot"])


@st.composite
def bad_datagrams(draw):
    """(datagram, certainly malformed?): junk, a truncated frame or one bit flipped."""
    frame = encode(draw(addressed(st.just(1))))
    kind = draw(st.sampled_from(["junk", "truncated", "flipped", "two-with-junk"]))
    if kind == "junk":
        return draw(st.binary(max_size=300)), False
    if kind == "truncated":
        return frame[: draw(st.integers(0, len(frame) - 1))], True
    if kind == "flipped":  # CRC-16 catches every single-bit error
        k, bit = draw(st.integers(0, len(frame) - 1)), draw(st.integers(0, 7))
        flipped = bytearray(frame)
        flipped[k] ^= 1 << bit
        return bytes(flipped), True
    return frame + draw(st.binary(min_size=1, max_size=20)) + frame, None


# ----- properties -----------------------------------------------------------------------


@FUZZ
@given(profile=PROFILE, datagrams=st.lists(bad_datagrams(), min_size=1, max_size=20))
def test_garbage_is_counted_and_never_acted_on(profile, datagrams):
    sim = Sim(profile)
    before = [snapshot(v, ep) for v, ep in zip(sim.vehicles, sim.eps, strict=True)]
    certain = 0
    for data, malformed in datagrams:
        if malformed is True:
            certain += 1
            assert decode_datagram(data) == ([], True)
        if malformed is not False:  # junk may by chance hold a message: not compared
            sim.receive(data)
    assert sim.link.malformed >= certain
    assert sim.link.malformed <= sim.link.datagrams
    if all(m is True for _, m in datagrams):  # nothing valid came in: nothing changed
        assert sim.link.messages == 0
        assert [snapshot(v, ep) for v, ep in zip(sim.vehicles, sim.eps, strict=True)] == before
    sim.run(0.2)
    sim.assert_sane()


def _acceptable_local(msg, pos_now) -> bool:
    """Would a sane autopilot take this local setpoint's numbers (ignoring the profile's
    own type_mask rules)? Enabled fields that are inf or beyond the limits: never."""
    if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
        return False
    values = [(msg.x, MAX_POS_M), (msg.y, MAX_POS_M), (msg.z, MAX_POS_M),
              (msg.vx, MAX_VEL_MPS), (msg.vy, MAX_VEL_MPS), (msg.vz, MAX_VEL_MPS),
              (msg.afx, MAX_ACC_MPS2), (msg.afy, MAX_ACC_MPS2), (msg.afz, MAX_ACC_MPS2)]
    for bit, (x, limit) in enumerate(values):
        if msg.type_mask & (1 << bit) or math.isnan(x):
            continue
        if not abs(x) <= limit:
            return False
    return True


def _nan_in_a_used_group(msg) -> bool:
    """ArduPilot uses a group (position, velocity, acceleration) when none of its three
    type_mask bits is set; a NaN in such a group is garbage, not "fly to zero"."""
    groups = ((msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz))
    return any(not msg.type_mask & (0b111 << 3 * g) and any(math.isnan(x) for x in values)
               for g, values in enumerate(groups))


@FUZZ
@given(profile=PROFILE, msgs=st.lists(local_targets(), min_size=1, max_size=8))
def test_absurd_local_setpoints_are_refused_and_counted(profile, msgs):
    sim = Sim(profile)
    v, ep = sim.vehicles[0], sim.eps[0]
    for msg in msgs:
        rejected, target = ep.setpoints_rejected, v.autopilot.target
        pos_now = tuple(v.body.pos)
        sim.receive(encode(msg))
        if not _acceptable_local(msg, pos_now) or (profile == "ardupilot"
                                                   and _nan_in_a_used_group(msg)):
            assert ep.setpoints_rejected == rejected + 1
            assert v.autopilot.target is target  # the last good one stays
        sim.run(0.04)
        sim.assert_sane()
    sim.run(0.5)
    sim.assert_sane()
    assert sim.link.malformed == 0 and sim.link.messages == len(msgs)


@FUZZ
@given(profile=PROFILE, msgs=st.lists(global_targets(), min_size=1, max_size=8))
def test_absurd_global_setpoints_never_reach_the_dynamics(profile, msgs):
    sim = Sim(profile)
    v, ep = sim.vehicles[0], sim.eps[0]
    for msg in msgs:
        rejected, target = ep.setpoints_rejected, v.autopilot.target
        sim.receive(encode(msg))
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not msg.type_mask & 0b111 and not (abs(lat) <= 90 and abs(lon) <= 180):
            assert ep.setpoints_rejected == rejected + 1 and v.autopilot.target is target
        sim.run(0.04)
        sim.assert_sane()


@FUZZ
@given(profile=PROFILE, msgs=st.lists(st.one_of(commands(), command_ints(), others()),
                                      min_size=1, max_size=10))
def test_absurd_commands_and_enums_are_answered_and_harmless(profile, msgs):
    sim = Sim(profile)
    for msg in msgs:
        n_sent = len(sim.sent)
        sim.receive(encode(msg))
        if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT") and msg.target_component in (0, 1):
            acks = [m for d in sim.sent[n_sent:] for m in decode_datagram(d)[0]
                    if m.get_type() == "COMMAND_ACK"]
            assert [(a.command, a.target_system) for a in acks] == [(msg.command, GCS[0])]
        sim.run(0.04)
        sim.assert_sane()
    sim.run(0.5)
    sim.assert_sane()


@FUZZ
@given(profile=PROFILE, target=st.integers(3, 255),
       msgs=st.lists(addressed(st.just(0)), min_size=1, max_size=10), data=st.data())
def test_a_vehicle_never_acts_on_messages_for_another_system(profile, target, msgs, data):
    """Messages for system 2 leave vehicle 1 alone; for system 3..255, both alone."""
    sim = Sim(profile)
    for msg in msgs:
        other = data.draw(st.sampled_from([2, target]))
        msg.target_system = other
        untouched = [k for k, ep in enumerate(sim.eps) if ep.sysid != other]
        before = {k: snapshot(sim.vehicles[k], sim.eps[k]) for k in untouched}
        not_for_us, n_sent = sim.link.not_for_us, len(sim.sent)
        sim.receive(encode(msg))
        for k in untouched:
            assert snapshot(sim.vehicles[k], sim.eps[k]) == before[k]
        replies = [m for d in sim.sent[n_sent:] for m in decode_datagram(d)[0]]
        assert all(m.get_srcSystem() == other for m in replies)
        if other == target:
            assert sim.link.not_for_us == not_for_us + 1 and not replies
    sim.assert_sane()


def test_a_flood_of_valid_and_absurd_messages_leaves_the_vehicle_flying():
    """5,000 setpoints (a third absurd) and 1,000 commands in one burst, then flight goes on."""
    sim = Sim("px4")
    v, ep = sim.vehicles[0], sim.eps[0]
    good = encode(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 3, 4, -5, 0, 0, 0, 0, 0, 0, 0, 0))
    absurd = [encode(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0, x, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0))
        for x in (math.inf, -math.inf, 3e38)]
    for k in range(5000):
        sim.receive(absurd[k // 3 % 3] if k % 3 == 0 else good)
    for k in range(1000):
        sim.receive(encode(mavlink.MAVLink_command_long_message(
            1, 1, 511, k % 256, float(k), 1e6, 0, 0, 0, 0, 0), compid=k % 250 + 1))
    assert ep.setpoints_rejected == 1667
    for _ in range(80):  # the stream goes on (PX4 would leave OFFBOARD without it)
        sim.receive(good)
        sim.run(0.1)
    sim.assert_sane()
    assert v.autopilot.mode is Mode.OFFBOARD
    assert math.hypot(v.body.pos[0] - 3, v.body.pos[1] - 4) < 0.5
    beats = [m for d in sim.sent[-200:] for m in decode_datagram(d)[0]
             if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert beats


def test_an_unknown_message_id_is_malformed_not_a_message():
    frame = bytearray(encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))
    frame[7:10] = (0xFFFFFF).to_bytes(3, "little")  # an id pymavlink cannot CRC-check
    sim = Sim("px4")
    sim.receive(bytes(frame))
    assert sim.link.malformed == 1 and sim.link.messages == 0
