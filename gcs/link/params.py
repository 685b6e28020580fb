"""The MAVLink parameter protocol for one vehicle (https://mavlink.io/en/services/parameter.html).

- :meth:`ParamClient.get_param` sends PARAM_REQUEST_READ by name (``param_index`` -1);
  :meth:`ParamClient.set_param` sends PARAM_SET. Either is answered by a PARAM_VALUE with
  that name from the target component; without one, the request is sent again after
  ``timeout_s`` (injected clock), up to ``attempts`` times, then :class:`ParamError`.
- A set takes the parameter's type from the PARAM_VALUE seen for it, reading the
  parameter first if none was, so the value is encoded as the vehicle expects. The echo
  carries the value now in force: it is returned, or, if it is not the value asked for
  (a vehicle that refused it keeps the old one), ``ParamError(..., "refused: value in
  force is X (asked for Y)")``.
- Integer types travel in PARAM_VALUE/PARAM_SET's float field in one of two ways:
  *bytewise* (PX4, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE: the float's four bytes
  are the integer's little-endian bytes) or *C cast* (ArduPilot: the float is the
  integer's value). The encoding is the one given to the client, else the one
  AUTOPILOT_VERSION's capabilities name (if the link hands it to
  :meth:`~ParamClient.on_autopilot_version`), else the HEARTBEAT's autopilot: 12 (PX4)
  bytewise, 3 (ArduPilot) C cast. REAL32 parameters are the same either way; 64-bit
  types cannot be carried in the float and are refused.
- One request per parameter name is in flight at a time; others wait their turn.

Every :class:`~gcs.link.vehicle.VehicleLink` owns one (``link.params``) and hands it
every PARAM_VALUE of its vehicle; PARAM_VALUEs from other components are counted in
``unmatched`` and change nothing.
"""

from __future__ import annotations

import asyncio
import math
import struct
from collections.abc import Callable
from typing import Any, Protocol

from gcs.clock import Clock, with_deadline
from gcs.link.codec import M

BYTEWISE = "bytewise"
C_CAST = "c_cast"
#: MAV_PARAM_TYPE -> (name, struct format, smallest, largest); REAL32 has no format
INT_TYPES: dict[int, tuple[str, str, int, int]] = {
    M.MAV_PARAM_TYPE_UINT8: ("UINT8", "<B", 0, 0xFF),
    M.MAV_PARAM_TYPE_INT8: ("INT8", "<b", -0x80, 0x7F),
    M.MAV_PARAM_TYPE_UINT16: ("UINT16", "<H", 0, 0xFFFF),
    M.MAV_PARAM_TYPE_INT16: ("INT16", "<h", -0x8000, 0x7FFF),
    M.MAV_PARAM_TYPE_UINT32: ("UINT32", "<I", 0, 0xFFFFFFFF),
    M.MAV_PARAM_TYPE_INT32: ("INT32", "<i", -0x80000000, 0x7FFFFFFF),
}
REAL32 = M.MAV_PARAM_TYPE_REAL32
AUTOPILOT_ENCODING = {M.MAV_AUTOPILOT_PX4: BYTEWISE, M.MAV_AUTOPILOT_ARDUPILOTMEGA: C_CAST}
#: the RTL altitude parameter of each autopilot, and its units per metre
RTL_ALTITUDE = {M.MAV_AUTOPILOT_ARDUPILOTMEGA: ("RTL_ALT", 100.0),  # cm
                M.MAV_AUTOPILOT_PX4: ("RTL_RETURN_ALT", 1.0)}  # m
#: the parameter whose 0 turns the return's altitude cone off, so that the return climbs
#: to the RTL altitude wherever it starts (ArduCopter mode_rtl.cpp compute_return_target:
#: RTL_CONE_SLOPE below 0.5 is no cone; PX4 parameters.json RTL_CONE_ANG 0: "No cone,
#: always climb to RTL_RETURN_ALT above destination")
RTL_CONE = {M.MAV_AUTOPILOT_ARDUPILOTMEGA: "RTL_CONE_SLOPE", M.MAV_AUTOPILOT_PX4: "RTL_CONE_ANG"}
NAME_CHARS = 16


class ParamError(Exception):
    """A parameter that could not be read or set: ``vehicle N: parameter NAME: reason``."""

    def __init__(self, sysid: int, name: str, reason: str) -> None:
        super().__init__(sysid, name, reason)
        self.sysid, self.name, self.reason = sysid, name, reason

    def __str__(self) -> str:
        return f"vehicle {self.sysid}: parameter {self.name}: {self.reason}"


class _Link(Protocol):
    sysid: int
    clock: Clock
    state: Any  # gcs.link.telemetry.VehicleTelemetry

    def send(self, msg: M.MAVLink_message) -> None: ...


def _f32(value: float) -> float:
    """``value`` as the float32 the wire carries."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def _show(value: float) -> str:
    return str(int(value)) if value == int(value) else f"{value:g}"


class ParamClient:
    """Parameters of one vehicle (``target_system``, component ``target_component``)."""

    def __init__(self, *, target_system: int, clock: Clock,
                 send: Callable[[M.MAVLink_message], None],
                 autopilot: Callable[[], int | None] = lambda: None,
                 target_component: int = 1, encoding: str | None = None) -> None:
        if encoding not in (None, BYTEWISE, C_CAST):
            raise ValueError(f"encoding must be {BYTEWISE!r} or {C_CAST!r}, got {encoding!r}")
        self.target_system = target_system
        self.target_component = target_component
        self.clock = clock
        self._send = send
        self._autopilot = autopilot
        self._encoding = encoding
        #: AUTOPILOT_VERSION.capabilities, once seen
        self.capabilities: int | None = None
        #: MAV_PARAM_TYPE of every parameter a PARAM_VALUE was seen for
        self.types: dict[str, int] = {}
        self._waiting: dict[str, asyncio.Future] = {}
        self._locks: dict[str, asyncio.Lock] = {}
        self.sent = 0
        self.retries = 0
        #: PARAM_VALUEs nobody was waiting for (another GCS's, late echoes)
        self.unmatched = 0

    @classmethod
    def for_link(cls, link: _Link, **kw) -> ParamClient:
        """The client of a :class:`~gcs.link.vehicle.VehicleLink`: its vehicle, clock and
        sender, the autopilot from its telemetry."""
        return cls(target_system=link.sysid, clock=link.clock, send=link.send,
                   autopilot=lambda: link.state.autopilot, **kw)

    # ----- incoming ---------------------------------------------------------------
    def on_param_value(self, msg: M.MAVLink_message) -> bool:
        """Note a PARAM_VALUE and answer the request waiting for it; False if none was."""
        if msg.get_srcComponent() != self.target_component:
            self.unmatched += 1
            return False
        name = _name(msg.param_id)
        self.types[name] = msg.param_type
        fut = self._waiting.get(name)
        if fut is None or fut.done():
            self.unmatched += 1
            return False
        fut.set_result(msg)
        return True

    def on_autopilot_version(self, msg: M.MAVLink_message) -> None:
        if msg.get_srcComponent() == self.target_component:
            self.capabilities = int(msg.capabilities)

    @property
    def encoding(self) -> str | None:
        """How integers are carried (see the module docstring); None while unknown."""
        if self._encoding is not None:
            return self._encoding
        if self.capabilities is not None:
            if self.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
                return BYTEWISE
            if self.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
                return C_CAST
        return AUTOPILOT_ENCODING.get(self._autopilot())

    # ----- requests ---------------------------------------------------------------
    async def get_param(self, name: str, *, timeout_s: float = 1.0, attempts: int = 5) -> float:
        """The parameter's value (PARAM_REQUEST_READ by name)."""
        raw = self._check_name(name)
        msg = await self._request(name, lambda: M.MAVLink_param_request_read_message(
            self.target_system, self.target_component, raw, -1), timeout_s, attempts)
        return self._decode(name, msg)

    async def set_param(self, name: str, value: float, *, timeout_s: float = 1.0,
                        attempts: int = 5) -> float:
        """Set the parameter and return the value now in force (the PARAM_VALUE echo);
        ParamError if the vehicle kept another value."""
        raw = self._check_name(name)
        if name not in self.types:
            await self.get_param(name, timeout_s=timeout_s, attempts=attempts)
        kind = self.types[name]
        wire = self._encode(name, kind, value)
        msg = await self._request(name, lambda: M.MAVLink_param_set_message(
            self.target_system, self.target_component, raw, wire, kind), timeout_s, attempts)
        in_force = self._decode(name, msg)
        wanted = float(value) if kind in INT_TYPES else _f32(value)
        if in_force != wanted:
            raise ParamError(self.target_system, name, f"refused: value in force is "
                             f"{_show(in_force)} (asked for {_show(wanted)})")
        return in_force

    async def set_rtl_altitude_m(self, alt_m: float, **kw) -> float:
        """Set the RTL altitude in metres (ArduPilot RTL_ALT in cm, PX4 RTL_RETURN_ALT in
        m); returns the altitude now in force, in metres."""
        autopilot = self._autopilot()
        if autopilot not in RTL_ALTITUDE:
            raise ParamError(self.target_system, "RTL altitude", "expected a PX4 or ArduPilot "
                             f"vehicle (HEARTBEAT autopilot 12 or 3), got {autopilot}")
        name, per_m = RTL_ALTITUDE[autopilot]
        value = round(alt_m * per_m) if per_m != 1 else alt_m
        return await self.set_param(name, value, **kw) / per_m

    async def set_rtl_cone_off(self, **kw) -> float:
        """Turn the return's altitude cone off (RTL_CONE); returns the value in force."""
        autopilot = self._autopilot()
        if autopilot not in RTL_CONE:
            raise ParamError(self.target_system, "RTL cone", "expected a PX4 or ArduPilot "
                             f"vehicle (HEARTBEAT autopilot 12 or 3), got {autopilot}")
        return await self.set_param(RTL_CONE[autopilot], 0, **kw)

    def _check_name(self, name: str) -> bytes:
        raw = name.encode("ascii", errors="replace")
        if not 1 <= len(raw) <= NAME_CHARS or b"\x00" in raw or not name.isascii():
            raise ParamError(self.target_system, name or "''",
                             f"expected a name of 1..{NAME_CHARS} ASCII characters")
        return raw

    async def _request(self, name: str, make: Callable[[], M.MAVLink_message],
                       timeout_s: float, attempts: int) -> M.MAVLink_message:
        if attempts < 1 or not timeout_s > 0:
            raise ValueError("a parameter request needs at least one attempt and a timeout")
        lock = self._locks.setdefault(name, asyncio.Lock())
        async with lock:
            fut = asyncio.get_running_loop().create_future()
            self._waiting[name] = fut
            try:
                for attempt in range(attempts):
                    self.retries += attempt > 0
                    self.sent += 1
                    self._send(make())
                    try:
                        return await with_deadline(self.clock, asyncio.shield(fut),
                                                   self.clock.now() + timeout_s)
                    except TimeoutError:
                        continue
            finally:
                self._waiting.pop(name, None)
        raise ParamError(self.target_system, name, f"not answered after {attempts} "
                         f"tr{'y' if attempts == 1 else 'ies'}")

    def _need_encoding(self, name: str, kind: int) -> str:
        encoding = self.encoding
        if encoding is None:
            raise ParamError(self.target_system, name, f"{INT_TYPES[kind][0]} values are "
                             "carried bytewise (PX4) or C-cast (ArduPilot), and the autopilot "
                             "is not known yet (no HEARTBEAT from it)")
        return encoding

    def _encode(self, name: str, kind: int, value: float) -> float:
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ParamError(self.target_system, name, f"expected a finite number, got {value!r}")
        if kind == REAL32:
            return float(value)
        if kind not in INT_TYPES:
            raise ParamError(self.target_system, name, f"type {kind} (64-bit) cannot be "
                             "carried in PARAM_SET's float; expected an 8..32-bit integer or "
                             "REAL32 parameter")
        type_name, fmt, lo, hi = INT_TYPES[kind]
        if value != int(value) or not lo <= value <= hi:
            raise ParamError(self.target_system, name, f"expected a whole number {lo}..{hi} "
                             f"({type_name}), got {_show(value)}")
        if self._need_encoding(name, kind) == C_CAST:
            return float(int(value))
        wire = struct.unpack("<f", struct.pack(fmt, int(value)).ljust(4, b"\0"))[0]
        if self._bytewise(wire, fmt) != int(value):  # a signalling-NaN bit pattern
            raise ParamError(self.target_system, name, f"{_show(value)} cannot be sent bytewise "
                             "(its bits are a signalling NaN, which float conversion changes)")
        return wire

    @staticmethod
    def _bytewise(wire: float, fmt: str) -> int:
        return struct.unpack(fmt, struct.pack("<f", wire)[:struct.calcsize(fmt)])[0]

    def _decode(self, name: str, msg: M.MAVLink_message) -> float:
        kind = msg.param_type
        if kind not in INT_TYPES:
            return float(msg.param_value)
        if self._need_encoding(name, kind) == C_CAST:
            return float(msg.param_value)
        return float(self._bytewise(msg.param_value, INT_TYPES[kind][1]))
