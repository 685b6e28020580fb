"""Reporting detected targets as CAMERA_TRACKING_GEO_STATUS (276, common.xml).

The one standard message that says "an object is at this WGS84 position" and that no
autopilot acts on: LANDING_TARGET, FOLLOW_TARGET, ADSB_VEHICLE and TARGET_ABSOLUTE /
TARGET_RELATIVE are consumed by PX4 or ArduPilot (precision landing, follow, avoidance),
and CAMERA_IMAGE_CAPTURED means a photo was taken. It has no target_system, so both
autopilots forward it as a broadcast (ArduPilot MAVLink_routing.cpp check_and_forward;
PX4 mavlink_main.cpp Mavlink::forward_message).

Fields: ``tracking_status`` CAMERA_TRACKING_STATUS_FLAGS_ACTIVE (1); ``lat``/``lon``
(degE7) and ``alt`` (m AMSL) of the tracked object; ``h_acc``/``v_acc`` the detector's
position uncertainty (m); ``vel_n``/``vel_e``/``vel_d`` 0 (static objects); ``vel_acc``,
``hdg``, ``hdg_acc`` NaN; ``dist`` the slant range camera to object (m) at the time of
the report; ``camera_device_id`` 0.

Sending rule ("sent while in active tracking"): a newly detected target is reported at
once; the camera then keeps tracking it and re-sends its status at ``TRACK_HZ`` (4 Hz)
until ``TRACK_HOLD_S`` (3 s) after its last sighting, so that a report survives a short
link loss. With nothing tracked it sends tracking_status IDLE (0) at ``IDLE_HZ`` (1 Hz),
lat/lon 0 and NaN elsewhere. The built-in camera (``camera_link``) and the standalone
detector (``detector``) share this class, so the same trajectory gives the same reports.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.geo import GeoOrigin

M = mavlink
TRACK_HZ = 4.0
TRACK_HOLD_S = 3.0
IDLE_HZ = 1.0
NAN = float("nan")


@dataclass(frozen=True, kw_only=True)
class Target:
    """A true target: its index in the scene and its position (scene ENU metres)."""

    index: int
    x_m: float
    y_m: float
    z_m: float


@dataclass
class _Track:
    target: Target
    last_seen_s: float
    next_send_s: float


class DetectionReporter:
    """Turns camera frames (the targets in view) into CAMERA_TRACKING_GEO_STATUS messages.

    ``send`` takes a message; ``camera_enu`` gives the camera's position now (scene ENU
    metres), for ``dist``. ``p_detect`` < 1 misses a target in view with probability
    1 - p_detect in each frame (seeded by ``seed``).
    """

    def __init__(self, send: Callable[[mavlink.MAVLink_message], None], geo: GeoOrigin,
                 camera_enu: Callable[[], tuple[float, float, float]], *,
                 h_acc_m: float = 0.5, v_acc_m: float = 0.5, p_detect: float = 1.0,
                 seed: int = 0) -> None:
        self._send = send
        self.geo = geo
        self._camera_enu = camera_enu
        self.h_acc_m = h_acc_m
        self.v_acc_m = v_acc_m
        self.p_detect = p_detect
        self._rng = random.Random(seed)
        self._tracks: dict[int, _Track] = {}
        #: the scene indices of the targets reported, in the order first detected
        self.reported: list[int] = []
        self.reports_sent = 0
        self._next_idle_s = 0.0

    def frame(self, t_s: float, in_view: Iterable[Target]) -> list[Target]:
        """One camera frame: the targets in view. New ones are reported at once; returns
        them."""
        new: list[Target] = []
        for target in in_view:
            if self.p_detect < 1.0 and self._rng.random() >= self.p_detect:
                continue
            track = self._tracks.get(target.index)
            if track is not None:
                track.last_seen_s = t_s
                continue
            self._tracks[target.index] = _Track(target=target, last_seen_s=t_s,
                                                next_send_s=t_s + 1.0 / TRACK_HZ)
            if target.index not in self.reported:
                self.reported.append(target.index)
                new.append(target)
            self._send(self.status(target))
        return new

    def tick(self, t_s: float) -> None:
        """Re-send the tracked targets that are due; IDLE when there are none."""
        for index in list(self._tracks):
            track = self._tracks[index]
            if t_s - track.last_seen_s > TRACK_HOLD_S:
                del self._tracks[index]
                continue
            if t_s + 1e-9 >= track.next_send_s:
                track.next_send_s = max(track.next_send_s + 1.0 / TRACK_HZ, t_s)
                self._send(self.status(track.target))
        if not self._tracks and t_s + 1e-9 >= self._next_idle_s:
            self._next_idle_s = t_s + 1.0 / IDLE_HZ
            self._send(idle_status())

    @property
    def tracking(self) -> list[int]:
        return sorted(self._tracks)

    def status(self, target: Target) -> mavlink.MAVLink_message:
        lat, lon, alt = self.geo.enu_to_wgs84(target.x_m, target.y_m, target.z_m)
        cx, cy, cz = self._camera_enu()
        dist = math.dist((cx, cy, cz), (target.x_m, target.y_m, target.z_m))
        self.reports_sent += 1
        return M.MAVLink_camera_tracking_geo_status_message(
            M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, int(round(lat * 1e7)), int(round(lon * 1e7)),
            float(alt), float(self.h_acc_m), float(self.v_acc_m), 0.0, 0.0, 0.0, NAN, float(dist),
            NAN, NAN, 0)


def idle_status() -> mavlink.MAVLink_message:
    return M.MAVLink_camera_tracking_geo_status_message(
        M.CAMERA_TRACKING_STATUS_FLAGS_IDLE, 0, 0, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN,
        NAN, 0)
