"""The simulated camera as its own MAVLink component (MAV_COMP_ID_CAMERA, 100).

Detection report: the standard CAMERA_IMAGE_CAPTURED (263), one per detected target,
sent at the moment of detection:

- ``time_boot_ms``: the detection time (simulated, ms since boot); ``time_utc`` 0
  (unknown: the simulator keeps no calendar);
- ``lat``, ``lon`` (degE7), ``alt`` (mm AMSL): the detected target's true position, and
  ``relative_alt``: its height above home in mm (a deviation from the message's
  "where the image was taken": here it is what was seen);
- ``image_index``: the detection's sequence number, 0, 1, 2, ... per vehicle;
- ``capture_result`` 1; ``file_url``: ``vsim:target=K``, the target's index in the
  scene (for scoring only; a real camera would not know it);
- ``q``: the vehicle's attitude at detection (yaw only).

Robust to loss the way the MAVLink camera protocol recovers lost captures:
CAMERA_CAPTURE_STATUS (262) streams at 1 Hz with ``image_count`` = detections so far,
so a ground station sees a gap, and MAV_CMD_REQUEST_MESSAGE(263, index) to this
component re-sends detection ``index`` (-1: the latest).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.camera import Detection
from vehicle_sim.profiles.base import ACCEPTED, DENIED, UNSUPPORTED
from vehicle_sim.telemetry import boot_ms
from vehicle_sim.vehicle import SimVehicle

M = mavlink
CAMERA_COMP = M.MAV_COMP_ID_CAMERA


class _Writer:
    def __init__(self, send: Callable[[bytes], None]) -> None:
        self._send = send

    def write(self, buf: bytes) -> None:
        self._send(bytes(buf))


class CameraComponent:
    def __init__(self, vehicle: SimVehicle, send: Callable[[bytes], None]) -> None:
        self.vehicle = vehicle
        self.mav = M.MAVLink(_Writer(send), srcSystem=vehicle.sysid, srcComponent=CAMERA_COMP)
        self._yaw_at: dict[int, float] = {}
        self._next_s = 0.0

    def tick(self, t_s: float) -> None:
        for d in self.vehicle.take_detections():
            self._yaw_at[d.index] = self.vehicle.body.yaw
            self.mav.send(self.captured(d))
        if t_s >= self._next_s:
            self._next_s = t_s + 1.0
            self.mav.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID,
                                                      0, 0, M.MAV_STATE_ACTIVE, 3))
            self.mav.send(self.status(t_s))

    def status(self, t_s: float) -> mavlink.MAVLink_message:
        cam = self.vehicle.camera
        count = len(cam.detections) if cam else 0
        return M.MAVLink_camera_capture_status_message(boot_ms(t_s), 0, 0, 0.0, 0, 0.0, count, 0)

    def captured(self, d: Detection) -> mavlink.MAVLink_message:
        frame = self.vehicle.frame
        lat, lon, alt = frame.geo.enu_to_wgs84(d.x_m, d.y_m, d.z_m)
        yaw = self._yaw_at.get(d.index, 0.0)
        q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        rel_mm = int(round((d.z_m - frame.home_u_m) * 1000))
        return M.MAVLink_camera_image_captured_message(
            boot_ms(d.t_s), 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), rel_mm, q, d.index, 1, f"vsim:target={d.target}".encode())

    def information(self, t_s: float) -> mavlink.MAVLink_message:
        return M.MAVLink_camera_information_message(
            boot_ms(t_s), b"vehicle_sim".ljust(32, b"\0"), b"footprint".ljust(32, b"\0"), 0,
            float("nan"), float("nan"), float("nan"), 0, 0, 0, 0, 0, b"")

    def handle(self, msg, t_s: float, channel=None) -> None:
        if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
            return
        result, out = self._command(msg, t_s)
        self.mav.send(M.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                    msg.get_srcSystem(), msg.get_srcComponent()))
        for m in out:
            self.mav.send(m)

    def _command(self, msg, t_s: float) -> tuple[int, list]:
        if msg.command == M.MAV_CMD_REQUEST_CAMERA_INFORMATION:
            return ACCEPTED, [self.information(t_s)]
        if msg.command != M.MAV_CMD_REQUEST_MESSAGE:
            return UNSUPPORTED, []
        which, arg = msg.param1, msg.param2
        if which == M.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return ACCEPTED, [self.information(t_s)]
        if which == M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS:
            return ACCEPTED, [self.status(t_s)]
        if which == M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED:
            dets = self.vehicle.camera.detections if self.vehicle.camera else []
            if not math.isfinite(arg) or arg != int(arg) or not -1 <= arg < len(dets) or not dets:
                return DENIED, []
            return ACCEPTED, [self.captured(dets[int(arg)])]
        return DENIED, []
