"""Raw pymavlink helpers for the SITL tests (no gcs.link: these check the firmware and
gcs.sitl on their own)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import pytest
from pymavlink import mavutil

from gcs.sitl import SitlNotFound, check_binaries

#: the SITL instance numbers the tests use start here (instances 0..5 are left to others)
FIRST_INSTANCE = int(os.environ.get("GCS_SITL_INSTANCE", "6"))
GCS_SYSID = 255
#: MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR
AUTOPILOT_ARDUPILOT, AUTOPILOT_PX4, TYPE_QUADROTOR = 3, 12, 2


def on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def require_sitl(autopilot: str) -> None:
    """Skip (fail on CI) unless ``autopilot``'s SITL binaries are there."""
    try:
        check_binaries(autopilot)
    except SitlNotFound as exc:
        if on_ci():
            pytest.fail(f"CI=true and the SITL binaries are missing: {exc}", pytrace=False)
        pytest.skip(str(exc))


def connect(text: str):
    """A pymavlink connection to a fleet's ground (or companion) connection string."""
    return mavutil.mavlink_connection(text, source_system=GCS_SYSID, source_component=190)


def wait_message(m, kind: str | tuple[str, ...], timeout_s: float, *, sysid: int | None = None,
                 cond: Callable = lambda msg: True, on_idle: Callable[[], None] | None = None):
    """The first message of ``kind`` (from ``sysid``, component 1) with ``cond``, or None.
    ``on_idle`` runs about once a second (to re-send a request)."""
    kinds = (kind,) if isinstance(kind, str) else kind
    end = time.monotonic() + timeout_s
    next_idle = time.monotonic()
    while time.monotonic() < end:
        if on_idle is not None and time.monotonic() >= next_idle:
            on_idle()
            next_idle = time.monotonic() + 1.0
        msg = m.recv_match(type=list(kinds), blocking=True, timeout=0.2)
        if msg is None:
            continue
        if sysid is not None and (msg.get_srcSystem() != sysid or msg.get_srcComponent() != 1):
            continue
        if cond(msg):
            return msg
    return None


def request_interval(m, sysid: int, msgid: int, hz: float) -> None:
    """MAV_CMD_SET_MESSAGE_INTERVAL (ArduPilot streams nothing until asked)."""
    m.mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                            msgid, 1e6 / hz, 0, 0, 0, 0, 0)


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Great-circle distance (a 6371 km sphere: plenty for a 1 m check)."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * 6371000.0 * math.asin(math.sqrt(a))
