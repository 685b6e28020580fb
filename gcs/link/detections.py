"""Detections: "an object is here" reports from the vehicle's detector.

A detector (a smart camera, or a companion computer running a detector) is a MAVLink
component of the vehicle's own system, other than the autopilot. It reports each object
it finds with CAMERA_TRACKING_GEO_STATUS (276, common.xml: "Camera tracking status,
sent while in active tracking"), whose ``lat``/``lon``/``alt`` are the tracked object's
WGS84 position. That message is chosen because it is the one standard message meaning
"an object is at this position" that no autopilot acts on (LANDING_TARGET, FOLLOW_TARGET
and ADSB_VEHICLE feed precision landing, follow-me and avoidance), and it has no target
field, so PX4 and ArduPilot forward it from a companion's port to the ground's.

Only reports with ``tracking_status`` ACTIVE and a position on the globe count. The
detector re-sends a report while it tracks the object, so repeats are normal; the agent
keeps each object once. A photo (CAMERA_IMAGE_CAPTURED: an image was taken) is never a
detection: a camera taking interval photos must not create objects. Photos are counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.link.codec import M

ACTIVE = M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE


@dataclass(frozen=True, kw_only=True)
class Detection:
    """One report of an object, from one component of the vehicle's system."""

    sysid: int
    component: int
    lat_deg: float
    lon_deg: float
    #: AMSL; None when the detector does not say
    alt_amsl_m: float | None
    #: the detector's horizontal position uncertainty (None: not given)
    h_acc_m: float | None


@dataclass
class DetectorStats:
    """What the vehicle's other components sent that bears on detections."""

    reports: int = 0
    #: tracking status reports that were not ACTIVE (the detector tracks nothing)
    idle: int = 0
    #: ACTIVE reports without a usable position
    rejected: int = 0
    #: CAMERA_IMAGE_CAPTURED: photos, not detections
    photos: int = 0


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def parse_detection(msg: M.MAVLink_message, stats: DetectorStats) -> Detection | None:
    """The detection in a CAMERA_TRACKING_GEO_STATUS, or None (counted) if it is none."""
    if not int(msg.tracking_status) & ACTIVE:
        stats.idle += 1
        return None
    lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
    if (msg.lat == 0 and msg.lon == 0) or not (abs(lat) <= 90 and abs(lon) <= 180):
        stats.rejected += 1
        return None
    stats.reports += 1
    h_acc = _finite_or_none(msg.h_acc)
    return Detection(sysid=msg.get_srcSystem(), component=msg.get_srcComponent(),
                     lat_deg=lat, lon_deg=lon, alt_amsl_m=_finite_or_none(msg.alt),
                     h_acc_m=h_acc if h_acc is not None and h_acc >= 0 else None)
