"""One vehicle's MAVLink 2 endpoint: telemetry streams, commands, parameters, setpoints.

The endpoint owns no socket: a link (``transport.UdpLink``) hands it decoded messages
already addressed to this system, and it writes encoded bytes through ``send``. The
autopilot is component 1; the simulated camera (``camera_link``) is component 100.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim import telemetry
from vehicle_sim.camera_link import CameraComponent
from vehicle_sim.commands import CommandCache
from vehicle_sim.profiles.base import ACCEPTED, DENIED, UNSUPPORTED, RawTarget
from vehicle_sim.setpoints import target_from_global, target_from_local
from vehicle_sim.vehicle import SimVehicle

M = mavlink
log = logging.getLogger("vehicle_sim")
AUTOPILOT_COMP = M.MAV_COMP_ID_AUTOPILOT1
_GLOBAL_AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
_GLOBAL_REL_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


class _Writer:
    def __init__(self, send: Callable[[bytes], None]) -> None:
        self._send = send

    def write(self, buf: bytes) -> None:
        self._send(bytes(buf))


class VehicleEndpoint:
    def __init__(self, vehicle: SimVehicle, send: Callable[[bytes], None], *,
                 link_stats: Callable[[], tuple[int, int]] = lambda: (0, 0)) -> None:
        self.vehicle = vehicle
        self.sysid = vehicle.sysid
        self.mav = M.MAVLink(_Writer(send), srcSystem=self.sysid, srcComponent=AUTOPILOT_COMP)
        self.camera = CameraComponent(vehicle, send) if vehicle.camera is not None else None
        self.link_stats = link_stats
        self.intervals_s = {k: (1.0 / hz if hz > 0 else 0.0)
                            for k, hz in telemetry.DEFAULT_RATES_HZ.items()}
        self._due_s: dict[int, float] = {}
        self.commands = CommandCache()
        self.commands_executed = 0
        self.setpoints_rejected = 0
        self.telemetry_errors = 0

    # ----- outgoing ---------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)

    def tick(self, t_s: float) -> None:
        """Send every stream that is due, then queued status texts and camera reports."""
        for msg_id, interval in self.intervals_s.items():
            if interval <= 0:
                continue
            due = self._due_s.get(msg_id, t_s)
            if t_s + 1e-9 >= due:
                try:
                    self._emit(msg_id, t_s)
                except Exception:  # a telemetry bug must not stop the vehicle
                    self.telemetry_errors += 1
                    log.exception("error building message %d", msg_id)
                due += interval
                self._due_s[msg_id] = due if due > t_s else t_s + interval
        for severity, text in self.vehicle.autopilot.statustexts:
            self.send(M.MAVLink_statustext_message(severity, text.encode()))
        self.vehicle.autopilot.statustexts.clear()
        if self.camera is not None:
            self.camera.tick(t_s)

    def _emit(self, msg_id: int, t_s: float) -> bool:
        datagrams, malformed = self.link_stats()
        drop = int(10000 * malformed / datagrams) if datagrams else 0
        msg = telemetry.build(msg_id, self.vehicle, t_s, errors_comm=malformed,
                              drop_rate_cpct=drop)
        if msg is None:
            return False
        self.send(msg)
        return True

    # ----- incoming ---------------------------------------------------------------
    def handle(self, msg: mavlink.MAVLink_message, t_s: float) -> None:
        """A message for this system (target_system is ours or broadcast)."""
        comp = getattr(msg, "target_component", 0)
        if comp == M.MAV_COMP_ID_CAMERA:
            if self.camera is not None:
                self.camera.handle(msg, t_s)
            return
        if comp not in (0, AUTOPILOT_COMP):
            return
        handler = self._HANDLERS.get(msg.get_type())
        if handler is not None:
            handler(self, msg, t_s)

    def _on_heartbeat(self, msg, t_s: float) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.vehicle.autopilot.on_gcs_heartbeat(t_s)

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
        result = self.commands.repeat_result(sender, msg.command, key, confirmation, t_s)
        follow_ups: list[mavlink.MAVLink_message] = []
        if result is None:
            result, follow_ups = self._execute(msg.command, p, t_s, relative)
            self.commands.store(sender, msg.command, key, confirmation, result, t_s)
            self.commands_executed += 1
        self.send(M.MAVLink_command_ack_message(msg.command, result, 0, 0, sender[0], sender[1]))
        for m in follow_ups:
            self.send(m)

    def _execute(self, command: int, p: tuple[float, ...], t_s: float,
                 relative: bool | None) -> tuple[int, list]:
        ap = self.vehicle.autopilot
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return DENIED, []
            return ap.arm(t_s, p[0] == 1.0, force=p[1] == 21196.0), []
        if command == M.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(t_s, p[6], relative), []
        if command == M.MAV_CMD_NAV_LAND:
            return ap.land(t_s), []
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch(t_s), []
        if command == M.MAV_CMD_DO_SET_MODE:
            mode = ap.decode_mode(p[0], p[1], p[2]) if all(map(math.isfinite, p[:3])) else None
            return (DENIED, []) if mode is None else (ap.set_mode(t_s, mode), [])
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1]), []
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._get_interval(p[0])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0], t_s)
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED, [telemetry.autopilot_version(self.vehicle)]
        log.debug("system %d: unsupported command %d", self.sysid, command)
        return UNSUPPORTED, []

    def _known_id(self, value: float) -> int | None:
        if not math.isfinite(value) or value != int(value):
            return None
        msg_id = int(value)
        return msg_id if msg_id in self.intervals_s else None

    def _set_interval(self, msg_id_f: float, interval_us: float) -> int:
        msg_id = self._known_id(msg_id_f)
        if msg_id is None or msg_id in telemetry.FIXED_RATES or not math.isfinite(interval_us):
            return DENIED
        if interval_us == -1:
            self.intervals_s[msg_id] = 0.0
        elif interval_us == 0:
            hz = telemetry.DEFAULT_RATES_HZ[msg_id]
            self.intervals_s[msg_id] = 1.0 / hz if hz > 0 else 0.0
        elif interval_us > 0:
            self.intervals_s[msg_id] = max(interval_us * 1e-6, telemetry.MIN_INTERVAL_S)
        else:
            return DENIED
        self._due_s.pop(msg_id, None)
        return ACCEPTED

    def _get_interval(self, msg_id_f: float) -> tuple[int, list]:
        msg_id = self._known_id(msg_id_f)
        if msg_id is None:
            return DENIED, []
        s = self.intervals_s[msg_id]
        return ACCEPTED, [M.MAVLink_message_interval_message(msg_id, int(s * 1e6) if s else -1)]

    def _request_message(self, msg_id_f: float, t_s: float) -> tuple[int, list]:
        msg_id = self._known_id(msg_id_f)
        if msg_id is None:
            return DENIED, []
        msg = telemetry.build(msg_id, self.vehicle, t_s)
        return (ACCEPTED, [msg]) if msg is not None else (DENIED, [])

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
        self._on_setpoint(target_from_local(msg, self.vehicle.body.pos), t_s)

    def _on_global_target(self, msg, t_s: float) -> None:
        self._on_setpoint(target_from_global(msg, self.vehicle.frame), t_s)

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
        params = self.vehicle.autopilot.params
        name = _param_name(msg.param_id)
        if name not in params.values:
            return  # unknown names get no answer, as on PX4
        params.set(name, params.decode(name, msg.param_value, msg.param_type))
        self._send_param(name)  # the value now in force (unchanged if refused)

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
