"""One vehicle's link: GCS heartbeat, typed telemetry, commands, detections, tlog.

Several :class:`VehicleLink` may share one :class:`MavConnection` (one port): each
registers for its own sysid. Waiting is event-driven: every telemetry update wakes
the waiters of :meth:`wait_for`, whose deadlines run on the injected clock.

Only the autopilot component (1) sets the vehicle's state (gcs.link.telemetry). The
system's other components (a detector, a companion computer, a camera, Remote ID) are
listed by their heartbeats in ``components``; their CAMERA_TRACKING_GEO_STATUS reports
are the detections (gcs.link.detections). COMMAND_ACKs from any component resolve the
commands sent to it.

With signing on (the connection's signer), frames are signed by the connection as they
leave and checked before they arrive here; the tlog and the frame hooks (MAVSDK) get
every frame without its signature block, as the signing spec asks of logs.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from gcs.clock import Clock, next_deadline, with_deadline
from gcs.link.codec import Codec, M
from gcs.link.commands import CommandSender
from gcs.link.connection import MavConnection
from gcs.link.detections import Detection, DetectorStats, parse_detection
from gcs.link.params import ParamClient
from gcs.link.signing import strip_signature
from gcs.link.telemetry import AUTOPILOT_COMPONENT, VehicleTelemetry, plausible, update
from gcs.link.tlog import TlogWriter

HEARTBEAT_PERIOD_S = 1.0
#: type_mask: use position, velocity and acceleration; ignore yaw rate (yaw is flown)
PVA_TYPE_MASK = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


class LinkTimeout(Exception):
    """The vehicle did not reach the awaited state in time."""

    def __init__(self, sysid: int, what: str, timeout_s: float, hint: str | None = None) -> None:
        super().__init__(sysid, what, timeout_s, hint)
        self.sysid, self.what, self.timeout_s, self.hint = sysid, what, timeout_s, hint

    def __str__(self) -> str:
        text = f"vehicle {self.sysid}: {self.what}: not within {self.timeout_s:g} s"
        return text if self.hint is None else f"{text} ({self.hint})"


@dataclass
class VehicleLinkStats:
    rx_messages: int = 0
    tx_messages: int = 0
    setpoints_sent: int = 0
    heartbeats_sent: int = 0
    #: messages dropped for impossible values (telemetry.plausible)
    rx_rejected: int = 0
    #: messages from the vehicle's other components (not the autopilot)
    rx_components: int = 0


class VehicleLink:
    def __init__(self, *, conn: MavConnection, sysid: int, clock: Clock,
                 gcs_sysid: int = 255, tlog: TlogWriter | None = None) -> None:
        self.conn = conn
        self.sysid = sysid
        self.clock = clock
        self.codec = Codec(sysid=gcs_sysid)
        self.tlog = tlog
        self.state = VehicleTelemetry(sysid=sysid)
        self.stats = VehicleLinkStats()
        self.commands = CommandSender(target_system=sysid, own_system=gcs_sysid, clock=clock,
                                      send=self.send)
        self.params = ParamClient.for_link(self)
        self.detector = DetectorStats()
        self.detections: asyncio.Queue[Detection] = asyncio.Queue()
        #: the system's other components heard: component id -> (MAV_TYPE, MAV_AUTOPILOT)
        self.components: dict[int, tuple[int, int]] = {}
        #: stream requests and their results (gcs.link.streams)
        self.stream_results: dict[str, str] = {}
        #: UNREAD message name -> the answer to switching it off (gcs.link.streams)
        self.streams_off: dict[str, str] = {}
        self.frame_hooks: list[Callable[[bytes], None]] = []
        self._changed = asyncio.Event()
        conn.register(sysid, self.handle)

    # ----- outgoing ---------------------------------------------------------------
    def send(self, msg: M.MAVLink_message) -> None:
        frame = self.codec.encode(msg)
        self.send_frame(frame)

    def send_frame(self, frame: bytes) -> None:
        """A raw frame to the vehicle (also used to relay another client's frames); one
        the connection could not sign is neither sent nor logged."""
        if self.conn.send(frame) is False:
            return
        self.stats.tx_messages += 1
        if self.tlog is not None:
            self.tlog.write(frame)

    async def heartbeat_loop(self) -> None:
        next_t = self.clock.now()
        while True:
            self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                  M.MAV_STATE_ACTIVE, 3))
            self.stats.heartbeats_sent += 1
            next_t = next_deadline(next_t, HEARTBEAT_PERIOD_S, self.clock.now())
            await self.clock.sleep_until(next_t)

    async def command(self, command: int, params: Sequence[float] = (), **kw) -> None:
        await self.commands.send(command, params, **kw)

    def send_setpoint(self, p_ned: Sequence[float], v_ned: Sequence[float],
                      a_ned: Sequence[float], yaw_rad: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with position, velocity and acceleration."""
        t_ms = int(self.clock.now() * 1000) & 0xFFFFFFFF
        self.send(M.MAVLink_set_position_target_local_ned_message(
            t_ms, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, PVA_TYPE_MASK,
            *map(float, p_ned), *map(float, v_ned), *map(float, a_ned), float(yaw_rad), 0.0))
        self.stats.setpoints_sent += 1

    # ----- incoming ---------------------------------------------------------------
    def handle(self, msg: M.MAVLink_message) -> None:
        self.stats.rx_messages += 1
        frame = strip_signature(bytes(msg.get_msgbuf()))
        if self.tlog is not None:
            self.tlog.write(frame)
        for hook in self.frame_hooks:
            hook(frame)
        if not plausible(msg):
            self.stats.rx_rejected += 1
            return
        kind = msg.get_type()
        if kind == "COMMAND_ACK":
            self.commands.on_ack(msg)
        elif kind == "PARAM_VALUE":
            self.params.on_param_value(msg)
        elif msg.get_srcComponent() == AUTOPILOT_COMPONENT:
            self.state = update(self.state, msg, self.clock.now())
            self._changed.set()
        else:
            self._on_component(kind, msg)

    def _on_component(self, kind: str, msg: M.MAVLink_message) -> None:
        """A message from another component of the vehicle's system."""
        self.stats.rx_components += 1
        if kind == "HEARTBEAT":
            self.components[msg.get_srcComponent()] = (int(msg.type), int(msg.autopilot))
        elif kind == "CAMERA_TRACKING_GEO_STATUS":
            det = parse_detection(msg, self.detector)
            if det is not None:
                self.detections.put_nowait(det)
        elif kind == "CAMERA_IMAGE_CAPTURED":
            self.detector.photos += 1

    async def wait_for(self, what: str, pred: Callable[[VehicleTelemetry], bool],
                       timeout_s: float) -> VehicleTelemetry:
        """Wait until ``pred(state)`` holds; LinkTimeout after ``timeout_s`` (clock time)."""
        deadline = self.clock.now() + timeout_s
        while not pred(self.state):
            self._changed.clear()
            try:
                await with_deadline(self.clock, self._changed.wait(), deadline)
            except TimeoutError:
                signer = self.conn.signer
                hint = None if signer is None else signer.hint(self.sysid)
                raise LinkTimeout(self.sysid, what, timeout_s, hint) from None
        return self.state

    def close(self) -> None:
        self.conn.unregister(self.sysid)
