"""One MAVLink channel of one vehicle: its streams, commands, parameters, setpoints.

A vehicle has one channel per link it is on (the ground link, a companion link), as an
autopilot has one GCS_MAVLINK / Mavlink instance per port. The endpoint owns no socket:
a link (``transport``) hands it decoded messages addressed to this system, and it
writes encoded bytes through ``send``. Stream rates are per channel
(``vehicle_sim.streams``); vehicle-wide one-shot messages (status texts, "home was
set", parameter changes) come from the autopilot's ``outbox``, which every channel
reads. The autopilot is component 1; the simulated camera (``camera_link``), when
given, is component 100.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim import streams, telemetry
from vehicle_sim.commands import CommandCache
from vehicle_sim.profiles.base import ACCEPTED, DENIED, UNSUPPORTED, RawTarget
from vehicle_sim.setpoints import target_from_global, target_from_local
from vehicle_sim.vehicle import SimVehicle

M = mavlink
log = logging.getLogger("vehicle_sim")
AUTOPILOT_COMP = M.MAV_COMP_ID_AUTOPILOT1
_GLOBAL_AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
_GLOBAL_REL_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
#: GCS_Common.cpp packetReceived: these do not make a channel active
_NOT_ACTIVATING = ("RADIO", "RADIO_STATUS")
#: queries: always answered again (the repeat rule of ``commands`` is for actions)
_QUERIES = (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_GET_MESSAGE_INTERVAL,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)


class _Writer:
    def __init__(self, send: Callable[[bytes], None]) -> None:
        self._send = send

    def write(self, buf: bytes) -> None:
        self._send(bytes(buf))


class VehicleEndpoint:
    def __init__(self, vehicle: SimVehicle, send: Callable[[bytes], None], *,
                 link_stats: Callable[[], tuple[int, int]] = lambda: (0, 0),
                 index: int = 0, mavlink_mode: str = "normal", camera=None,
                 on_setup_signing: Callable[[bytes, int], None] | None = None) -> None:
        self.vehicle = vehicle
        self.sysid = vehicle.sysid
        #: the channel number (0: the first --connect link, SERIAL0 / MAV1_*)
        self.index = index
        #: PX4: the channel's mavlink mode (normal or onboard)
        self.mavlink_mode = mavlink_mode
        self.mav = M.MAVLink(_Writer(send), srcSystem=self.sysid, srcComponent=AUTOPILOT_COMP)
        self.camera = camera
        self.on_setup_signing = on_setup_signing
        self.link_stats = link_stats
        self.policy = streams.policy_for(vehicle.autopilot.name)
        #: ArduPilot stream-group rates of a channel without MAV<n>_ parameters
        self.group_rates: dict[str, int] = {}
        #: this channel has received something (GCS_Common.cpp packetReceived)
        self.active = False
        self.timesync_sent_s = 0.0
        self.origin_sent = False
        self.intervals_s = self.policy.initial_intervals(self)
        self._due_s: dict[int, float] = {}
        vehicle.autopilot.outbox.subscribe(id(self))
        self.commands = CommandCache()
        self.commands_executed = 0
        self.setpoints_rejected = 0
        self.telemetry_errors = 0

    # ----- outgoing ---------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)

    def build(self, msg_id: int, t_s: float) -> mavlink.MAVLink_message | None:
        datagrams, malformed = self.link_stats()
        drop = int(10000 * malformed / datagrams) if datagrams else 0
        return telemetry.build(msg_id, self.vehicle, t_s, errors_comm=malformed,
                               drop_rate_cpct=drop)

    def set_interval_s(self, msg_id: int, interval_s: float) -> None:
        self.intervals_s[msg_id] = interval_s
        self._due_s.pop(msg_id, None)

    def tick(self, t_s: float) -> None:
        """Send every stream that is due, then the vehicle's one-shot messages."""
        for msg_id, interval in list(self.intervals_s.items()):
            if interval <= 0:
                continue
            due = self._due_s.get(msg_id, t_s)
            if t_s + 1e-9 < due:
                continue
            try:
                msg = self.policy.due_message(self, msg_id, t_s)
            except Exception:  # a telemetry bug must not stop the vehicle
                self.telemetry_errors += 1
                log.exception("error building message %d", msg_id)
                msg = streams.SKIP
            if msg is None and self.policy.retry_unsent:
                continue  # PX4: nothing to send yet, try again at the next tick
            if msg:
                self.send(msg)
            due += interval
            self._due_s[msg_id] = due if due > t_s else t_s + interval
        for m in self.policy.periodic(self, t_s):
            self.send(m)
        for item in self.vehicle.autopilot.outbox.read(id(self)):
            self._one_shot(item, t_s)

    def _one_shot(self, item: tuple, t_s: float) -> None:
        kind = item[0]
        if kind == "text":
            if self.active or not self.policy.statustext_needs_active:
                self.send(M.MAVLink_statustext_message(item[1], item[2].encode()))
        elif kind == "param":
            # ArduPilot: GCS::send_parameter_value goes to active channels only
            if self.active or not self.policy.statustext_needs_active:
                self._send_param(item[1])
        else:
            for m in self.policy.on_event(self, item, t_s):
                self.send(m)

    # ----- incoming ---------------------------------------------------------------
    def handle(self, msg: mavlink.MAVLink_message, t_s: float) -> None:
        """A message for this system (target_system is ours or broadcast)."""
        if msg.get_type() not in _NOT_ACTIVATING:
            self.active = True
        comp = getattr(msg, "target_component", 0)
        if comp == M.MAV_COMP_ID_CAMERA:
            if self.camera is not None:
                self.camera.handle(msg, t_s, self)
            return
        if comp not in (0, AUTOPILOT_COMP):
            return
        handler = self._HANDLERS.get(msg.get_type())
        if handler is not None:
            handler(self, msg, t_s)

    def _on_heartbeat(self, msg, t_s: float) -> None:
        """Which heartbeats are the GCS's: ArduPilot (GCS_Common.cpp
        GCS_MAVLINK::handle_heartbeat) any whose sysid is MAV_GCS_SYSID; PX4
        (mavlink_receiver.cpp MavlinkReceiver::handle_message_heartbeat) any of type
        MAV_TYPE_GCS."""
        ap = self.vehicle.autopilot
        if ap.name == "ardupilot":
            if msg.get_srcSystem() == int(ap.params["MAV_GCS_SYSID"]):
                ap.on_gcs_heartbeat(t_s)
        elif msg.type == M.MAV_TYPE_GCS:
            ap.on_gcs_heartbeat(t_s)

    def _on_command_long(self, msg, t_s: float) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg, t_s, p, msg.confirmation, relative=None)

    def _on_command_int(self, msg, t_s: float) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        relative = True if msg.frame in _GLOBAL_REL_FRAMES else (
            False if msg.frame in _GLOBAL_AMSL_FRAMES else None)
        self._command(msg, t_s, p, 0, relative=relative)

    def _command(self, msg, t_s: float, p: tuple[float, ...], confirmation: int, *,
                 relative: bool | None) -> None:
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        key = self.commands.key_params(p)
        result = (None if msg.command in _QUERIES else
                  self.commands.repeat_result(sender, msg.command, key, confirmation, t_s))
        before: list[mavlink.MAVLink_message] = []
        after: list[mavlink.MAVLink_message] = []
        if result is None:
            result, before, after = self._execute(msg.command, p, t_s, relative)
            self.commands.store(sender, msg.command, key, confirmation, result, t_s)
            self.commands_executed += 1
        for m in before:
            self.send(m)
        self.send(M.MAVLink_command_ack_message(msg.command, result, 0, 0, sender[0], sender[1]))
        for m in after:
            self.send(m)

    def _execute(self, command: int, p: tuple[float, ...], t_s: float,
                 relative: bool | None) -> tuple[int, list, list]:
        ap = self.vehicle.autopilot
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return (UNSUPPORTED if ap.name == "ardupilot" else DENIED), [], []
            return ap.arm(t_s, p[0] == 1.0, force=p[1] in ap.force_magics), [], []
        if command == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(t_s, p[6], relative), [], []
        if command == M.MAV_CMD_NAV_LAND:
            return ap.land(t_s), [], []
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch(t_s), [], []
        if command == M.MAV_CMD_DO_SET_MODE:
            mode = ap.decode_mode(p[0], p[1], p[2]) if all(map(math.isfinite, p[:3])) else None
            return (DENIED if mode is None else ap.set_mode(t_s, mode)), [], []
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.policy.set_interval(self, p), [], []
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self.policy.get_interval(self, p[0])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self.policy.request_message(self, p, t_s)
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED, [], [telemetry.autopilot_version(self.vehicle)]
        log.debug("system %d: unsupported command %d", self.sysid, command)
        return UNSUPPORTED, [], []

    def _on_set_mode(self, msg, t_s: float) -> None:
        ap = self.vehicle.autopilot
        mode = ap.decode_custom_mode(msg.base_mode, msg.custom_mode)
        result = DENIED if mode is None else ap.set_mode(t_s, mode)
        self.send(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_setpoint(self, target: RawTarget | None, t_s: float) -> None:
        if target is None or not self.vehicle.autopilot.on_target(t_s, target):
            self.setpoints_rejected += 1

    def _on_local_target(self, msg, t_s: float) -> None:
        ap = self.vehicle.autopilot
        self._on_setpoint(target_from_local(msg, self.vehicle.body.pos, ap.origin_ned_m), t_s)

    def _on_global_target(self, msg, t_s: float) -> None:
        ap = self.vehicle.autopilot
        home_amsl = ap.start_amsl_m - ap.home_or_start[2]
        self._on_setpoint(target_from_global(msg, self.vehicle.frame, home_amsl), t_s)

    def _on_request_data_stream(self, msg, t_s: float) -> None:
        self.policy.request_data_stream(self, msg)

    def _on_setup_signing(self, msg, t_s: float) -> None:
        """ArduPilot (GCS_Signing.cpp GCS_MAVLINK::handle_setup_signing): refused while
        armed, otherwise the key goes to every link; no ACK. PX4 at this commit has no
        SETUP_SIGNING handler: ignored."""
        ap = self.vehicle.autopilot
        if ap.name != "ardupilot" or self.on_setup_signing is None:
            return
        if ap.armed:
            ap.note(4, "ERROR: Won't setup signing when armed")
            return
        self.on_setup_signing(bytes(msg.secret_key), int(msg.initial_timestamp))

    def _on_param_request_list(self, msg, t_s: float) -> None:
        for name in self.vehicle.autopilot.params.names:
            self._send_param(name)

    def _on_param_request_read(self, msg, t_s: float) -> None:
        params = self.vehicle.autopilot.params
        name = _param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(params.names):
                self._send_param(params.names[msg.param_index])
        elif name in params.values:
            self._send_param(name)

    def _on_param_set(self, msg, t_s: float) -> None:
        """The value now in force (unchanged if refused) goes to every channel (ArduPilot:
        GCS::send_parameter_value to the active ones; PX4: the parameter update is sent on
        every instance). Unknown names get no answer."""
        params = self.vehicle.autopilot.params
        name = _param_name(msg.param_id)
        if name not in params.values:
            return
        params.set(name, params.decode(name, msg.param_value, msg.param_type))
        self.vehicle.autopilot.outbox.post(("param", name))

    def _send_param(self, name: str) -> None:
        p = self.vehicle.autopilot.params
        self.send(M.MAVLink_param_value_message(name.encode(), p.encode(name), p.wire_type(name),
                                                len(p.names), p.index(name)))

    def _on_timesync(self, msg, t_s: float) -> None:
        if msg.tc1 == 0:
            self.send(M.MAVLink_timesync_message(int(t_s * 1e9), msg.ts1))

    def _on_mission_request_list(self, msg, t_s: float) -> None:
        self.send(M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                  msg.mission_type))

    _HANDLERS: dict[str, Callable] = {
        "HEARTBEAT": _on_heartbeat,
        "COMMAND_LONG": _on_command_long,
        "COMMAND_INT": _on_command_int,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_local_target,
        "SET_POSITION_TARGET_GLOBAL_INT": _on_global_target,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "SETUP_SIGNING": _on_setup_signing,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "TIMESYNC": _on_timesync,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
    }


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]
