"""The simulated camera as its own MAVLink component (MAV_COMP_ID_CAMERA, 100).

- HEARTBEAT at 1 Hz (MAV_TYPE_CAMERA, MAV_AUTOPILOT_INVALID).
- Detections: CAMERA_TRACKING_GEO_STATUS (276), by ``detection.DetectionReporter`` (the
  rule there), from the camera frames of ``SimVehicle`` (10 Hz, true position). The
  reported uncertainty ``h_acc``/``v_acc`` is 0.5 m or the GPS noise sd if larger.
- Photos (``--photo-interval S``): every S simulated seconds while airborne, a photo is
  taken and announced with CAMERA_IMAGE_CAPTURED (263), as the MAVLink camera protocol
  has it: ``time_boot_ms``, ``time_utc`` (the simulated GPS clock), the vehicle's
  position as the autopilot estimates it (``lat``/``lon``/``alt`` AMSL, ``relative_alt``
  above home), ``q`` its attitude (yaw), ``image_index`` 0, 1, ..., ``capture_result``
  1, ``file_url`` ``photo_{index:04d}.jpg``. Photos are not detections.
  CAMERA_CAPTURE_STATUS (262) at 1 Hz counts them (``image_count``);
  MAV_CMD_REQUEST_MESSAGE(263, index) to this component re-sends photo ``index`` (-1:
  the latest), DENIED for one that was not taken.
- MAV_CMD_REQUEST_CAMERA_INFORMATION and REQUEST_MESSAGE of CAMERA_INFORMATION (259)
  and CAMERA_CAPTURE_STATUS (262).

The component sends on every link of its vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.detection import DetectionReporter
from vehicle_sim.profiles.base import ACCEPTED, DENIED, UNSUPPORTED
from vehicle_sim.telemetry import boot_ms
from vehicle_sim.vehicle import SimVehicle

M = mavlink
CAMERA_COMP = M.MAV_COMP_ID_CAMERA
#: the smallest position uncertainty reported (m)
MIN_ACC_M = 0.5


class _Writer:
    def __init__(self, send: Callable[[bytes], None]) -> None:
        self._send = send

    def write(self, buf: bytes) -> None:
        self._send(bytes(buf))


@dataclass(frozen=True, kw_only=True)
class Photo:
    index: int
    t_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    yaw_rad: float


class CameraComponent:
    def __init__(self, vehicle: SimVehicle, send: Callable[[bytes], None]) -> None:
        self.vehicle = vehicle
        self._sends: list[Callable[[bytes], None]] = [send]
        self.mav = M.MAVLink(_Writer(self._send_all), srcSystem=vehicle.sysid,
                             srcComponent=CAMERA_COMP)
        acc = max(MIN_ACC_M, vehicle.cfg.gps_noise_m)
        self.reporter = DetectionReporter(self.mav.send, vehicle.frame.geo,
                                          vehicle.scene_position, h_acc_m=acc, v_acc_m=acc)
        self.photo_interval_s = vehicle.cfg.photo_interval_s
        self.photos: list[Photo] = []
        self._next_photo_s: float | None = None
        self._next_s = 0.0

    def add_link(self, send: Callable[[bytes], None]) -> None:
        self._sends.append(send)

    def _send_all(self, buf: bytes) -> None:
        for send in self._sends:
            send(buf)

    def tick(self, t_s: float) -> None:
        for t_frame, in_view in self.vehicle.take_frames():
            self.reporter.frame(t_frame, in_view)
        self.reporter.tick(t_s)
        self._photo(t_s)
        if t_s >= self._next_s:
            self._next_s = t_s + 1.0
            self.mav.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID,
                                                      0, 0, M.MAV_STATE_ACTIVE, 3))
            self.mav.send(self.status(t_s))

    def _photo(self, t_s: float) -> None:
        if self.photo_interval_s is None:
            return
        if self.vehicle.state().on_ground:
            self._next_photo_s = None
            return
        if self._next_photo_s is None:
            self._next_photo_s = t_s
        if t_s + 1e-9 < self._next_photo_s:
            return
        self._next_photo_s += self.photo_interval_s
        v = self.vehicle
        m = v.measured_pos_ned_m()
        lat, lon, alt = v.frame.ned_to_wgs84(*m)
        photo = Photo(index=len(self.photos), t_s=t_s, lat_deg=lat, lon_deg=lon, alt_m=alt,
                      relative_alt_m=v.autopilot.home_or_start[2] - m[2], yaw_rad=v.body.yaw)
        self.photos.append(photo)
        self.mav.send(self.captured(photo))

    def status(self, t_s: float) -> mavlink.MAVLink_message:
        interval = self.photo_interval_s or 0.0
        # image_status: 0 idle, 2 interval set but idle (landed), 3 interval capturing
        image_status = 0 if not interval else 2 if self._next_photo_s is None else 3
        return M.MAVLink_camera_capture_status_message(boot_ms(t_s), image_status, 0, interval,
                                                       0, 0.0, len(self.photos), 0)

    def captured(self, p: Photo) -> mavlink.MAVLink_message:
        q = [math.cos(p.yaw_rad / 2), 0.0, 0.0, math.sin(p.yaw_rad / 2)]
        utc_us = int((self.vehicle.unix_start_s + p.t_s) * 1e6)
        return M.MAVLink_camera_image_captured_message(
            boot_ms(p.t_s), utc_us, 0, int(round(p.lat_deg * 1e7)), int(round(p.lon_deg * 1e7)),
            int(round(p.alt_m * 1000)), int(round(p.relative_alt_m * 1000)), q, p.index, 1,
            f"photo_{p.index:04d}.jpg".encode())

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
            photos = self.photos
            if not math.isfinite(arg) or arg != int(arg) or not photos \
                    or not -1 <= arg < len(photos):
                return DENIED, []
            return ACCEPTED, [self.captured(photos[int(arg)])]
        return DENIED, []
