"""Detections from the vehicle's camera component (100), with gap recovery.

A detection arrives as CAMERA_IMAGE_CAPTURED (263) with ``image_index`` 0, 1, 2, ...;
CAMERA_CAPTURE_STATUS (262) streams ``image_count``. Any index below the count that has
not arrived is missing: it is requested again with MAV_CMD_REQUEST_MESSAGE(263, index)
until it arrives, so no detection is lost. Re-sent and duplicated reports are dropped
by index.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.link.codec import M

CAMERA_COMPONENT = M.MAV_COMP_ID_CAMERA
#: the most missing indices one status report asks for again (the lowest first): an
#: image_count of 2**31 - 1 must not become two billion requests
MAX_MISSING = 16


@dataclass(frozen=True, kw_only=True)
class CameraDetection:
    sysid: int
    index: int
    #: vehicle time of the detection (time_boot_ms), seconds
    boot_t_s: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    #: what the camera says it saw (vehicle_sim: ``vsim:target=K``), may be empty
    label: str


class CameraTracker:
    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.seen: set[int] = set()
        self.count = 0
        self.duplicates = 0
        self.recovered = 0
        self._requested: set[int] = set()

    def on_captured(self, msg: M.MAVLink_message) -> CameraDetection | None:
        """A new detection, or None for a duplicate or a failed capture."""
        index = int(msg.image_index)
        if index < 0 or msg.capture_result != 1:
            return None
        if index in self.seen:
            self.duplicates += 1
            return None
        self.seen.add(index)
        if index in self._requested:
            self.recovered += 1
        self.count = max(self.count, index + 1)
        url = msg.file_url
        label = url.decode("utf-8", "replace") if isinstance(url, bytes) else str(url)
        return CameraDetection(
            sysid=self.sysid, index=index, boot_t_s=msg.time_boot_ms * 1e-3,
            lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7, alt_amsl_m=msg.alt * 1e-3,
            label=label.rstrip("\x00"))

    def on_status(self, msg: M.MAVLink_message) -> list[int]:
        """The indices still missing after this status report."""
        self.count = max(self.count, int(msg.image_count))
        return self.missing()

    def missing(self, limit: int = MAX_MISSING) -> list[int]:
        """The lowest ``limit`` indices below the count that have not arrived."""
        out: list[int] = []
        for k in range(self.count):  # at most len(seen) + limit steps
            if k not in self.seen:
                out.append(k)
                if len(out) >= limit:
                    break
        return out

    def requested(self, index: int) -> None:
        self._requested.add(index)
