"""MAVSDK inside our link: a ``raw://`` connection fed with the link's frames.

MAVSDK (the C++ library, loaded by the ``mavsdk`` package) gets no socket of its own.
Every frame our :class:`VehicleLink` receives from its vehicle is passed to MAVSDK,
and every frame MAVSDK wants to send goes out through :meth:`VehicleLink.send_frame`.
So there is one connection per vehicle (a serial radio cannot be opened twice), the
tlog holds what both clients sent and received, and the camera detections, with their
gap recovery, stay on our side.

Signing: MAVSDK does not sign (not in the 4.1 we use; mavlink/MAVSDK#1060), so with a
mission signing key *our link* signs for it: every frame MAVSDK hands us goes out
through the link's connection, which signs it with the mission key, MAVSDK's own
sysid and the connection's link id; a frame that cannot be signed (MAVLink 1, or a
message our dialect does not know) is dropped and counted (``link.signing`` in
report.json), never sent unsigned. MAVSDK only ever sees frames our link has already
found correctly signed, with the signature block removed.

MAVSDK sends its frames from its own threads; they are handed to the event loop with
``call_soon_threadsafe``. Frames addressed to another system (MAVSDK talks to every
system it knows) are dropped here, so on a shared port it only reaches its vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from dataclasses import dataclass

from mavsdk.component_type import ComponentType
from mavsdk.logging import LogLevel, log_subscribe
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.system import System

from gcs.link.codec import decode_datagram
from gcs.link.vehicle import VehicleLink

log = logging.getLogger("gcs.mavsdk")
SETPOINT_MSG = "SET_POSITION_TARGET_LOCAL_NED"
#: MAVSDK's own system id as a ground station (ours is the link's, 255 by default)
MAVSDK_SYSID = 245


@dataclass
class BridgeCounters:
    to_mavsdk: int = 0
    from_mavsdk: int = 0
    #: frames MAVSDK addressed to some other system, not sent
    other_target: int = 0
    #: frames MAVSDK sent that our codec cannot decode (passed on as they are)
    undecoded: int = 0


def _route_logs() -> None:
    """MAVSDK's console output goes to the ``gcs.mavsdk`` logger instead of stdout."""

    def handler(level: LogLevel, message: str, _file: str | None, _line: int) -> bool:
        log.log(logging.WARNING if level >= LogLevel.ERROR else logging.DEBUG, "%s", message)
        return True

    log_subscribe(handler)


class MavsdkBridge:
    def __init__(self, link: VehicleLink, *, sysid: int = MAVSDK_SYSID) -> None:
        self.link = link
        self.sysid = sysid
        self.counters = BridgeCounters()
        self.mavsdk: Mavsdk | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._out_handle = None

    def open(self) -> None:
        _route_logs()
        self._loop = asyncio.get_running_loop()
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        config.system_id = self.sysid
        self.mavsdk = Mavsdk(config)
        self.mavsdk.add_any_connection_with_handle("raw://")
        self._out_handle = self.mavsdk.subscribe_raw_bytes_to_be_sent(self._from_thread)
        self.link.frame_hooks.append(self._to_mavsdk)

    async def first_autopilot(self, timeout_s: float) -> System | None:
        """The vehicle as MAVSDK sees it, or None after ``timeout_s`` (wall seconds:
        MAVSDK's own timers run on the wall clock)."""
        assert self.mavsdk is not None and self._loop is not None
        fut = self._loop.create_future()

        def done(system: System | None) -> None:
            with contextlib.suppress(RuntimeError):  # the loop is gone
                self._loop.call_soon_threadsafe(_settle, fut, system)

        handle = self.mavsdk.first_autopilot_async(timeout_s, done)
        try:
            return await fut
        finally:
            self.mavsdk.cancel_first_autopilot(handle)

    # ----- vehicle -> MAVSDK ---------------------------------------------------------
    def _to_mavsdk(self, frame: bytes) -> None:
        if self.mavsdk is not None:
            self.counters.to_mavsdk += 1
            self.mavsdk.pass_received_raw_bytes(frame)

    # ----- MAVSDK -> vehicle ---------------------------------------------------------
    def _from_thread(self, data: bytes) -> None:  # on a MAVSDK thread
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self.send, data)

    def send(self, data: bytes) -> None:
        """Frames from MAVSDK to the vehicle, one tlog entry per frame."""
        msgs, bad = decode_datagram(data)
        if bad and not msgs:
            self.counters.undecoded += 1
            self.counters.from_mavsdk += 1
            self.link.send_frame(data)
            return
        for msg in msgs:
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.link.sysid):
                self.counters.other_target += 1
                continue
            self.counters.from_mavsdk += 1
            if msg.get_type() == SETPOINT_MSG:
                self.link.stats.setpoints_sent += 1
            self.link.send_frame(bytes(msg.get_msgbuf()))

    def close(self) -> None:
        with contextlib.suppress(ValueError):
            self.link.frame_hooks.remove(self._to_mavsdk)
        m, self.mavsdk = self.mavsdk, None
        if m is not None:
            m.destroy()
        self._loop = None


def _settle(fut: asyncio.Future, value: object) -> None:
    if not fut.done():
        fut.set_result(value)
