"""Telemetry as a typed vehicle state: each message updates one frozen snapshot.

Units are in the field names; positions are the vehicle's MAVLink local NED frame (its
EKF origin) or WGS84. ``*_t_s`` fields are ground-clock times of reception (None: never
received). Only the autopilot component's messages (``AUTOPILOT_COMPONENT``) update the
state: a companion computer, a camera or a Remote ID unit on the same system has its
own HEARTBEAT, whose mode and armed bits are not the vehicle's.

Home and the EKF origin are kept apart. LOCAL_POSITION_NED and local setpoints are
relative to the EKF origin (set at the first GPS fix); home is set at arming, at another
altitude. HOME_POSITION carries home's WGS84 position and its place in the local frame
(``home_ned_m``), so the altitude above home is ``home_z - z`` (:attr:`alt_above_home_m`).

:func:`plausible` tells numbers no vehicle can report (NaN or infinite positions, a
position farther than ``MAX_POS_M`` from home or faster than ``MAX_VEL_MPS``, latitudes
and longitudes off the globe, a battery above 100 %): the link drops and counts those
messages, so the state never holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gcs.geo import GeoOrigin
from gcs.link.codec import M

LANDED_ON_GROUND = M.MAV_LANDED_STATE_ON_GROUND
#: the component whose messages are the vehicle's state (PX4 and ArduPilot both use 1)
AUTOPILOT_COMPONENT = M.MAV_COMP_ID_AUTOPILOT1
PREARM_BIT = M.MAV_SYS_STATUS_PREARM_CHECK
MAX_POS_M = 1e6
MAX_VEL_MPS = 1e3


@dataclass(frozen=True, kw_only=True)
class VehicleTelemetry:
    sysid: int
    heartbeat_t_s: float | None = None
    autopilot: int | None = None  # MAV_AUTOPILOT
    vehicle_type: int | None = None  # MAV_TYPE
    base_mode: int = 0
    custom_mode: int = 0
    armed: bool = False
    system_status: int = 0
    #: LOCAL_POSITION_NED
    local_t_s: float | None = None
    pos_ned_m: tuple[float, float, float] | None = None
    vel_ned_mps: tuple[float, float, float] | None = None
    #: GLOBAL_POSITION_INT
    global_t_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    rel_alt_m: float | None = None
    #: time_boot_ms of the last GLOBAL_POSITION_INT (vehicle time, s)
    boot_s: float | None = None
    #: HOME_POSITION (WGS84), and home in the local frame (x, y, z; None if not finite)
    home_t_s: float | None = None
    home_wgs84: tuple[float, float, float] | None = None
    home_ned_m: tuple[float, float, float] | None = None
    #: GPS_GLOBAL_ORIGIN (the local frame's origin)
    origin_wgs84: tuple[float, float, float] | None = None
    #: SYS_STATUS / BATTERY_STATUS; a fraction of None with ``sys_status_t_s`` set is a
    #: battery the autopilot cannot measure (battery_remaining -1), not an empty one
    sys_status_t_s: float | None = None
    battery_fraction: float | None = None
    battery_v: float | None = None
    #: SYS_STATUS's pre-arm bit (health): the autopilot's checks pass in this mode
    prearm_ok: bool = False
    #: EXTENDED_SYS_STATE
    landed_state: int = M.MAV_LANDED_STATE_UNDEFINED
    last_text: str = ""

    @property
    def position_valid(self) -> bool:
        return self.pos_ned_m is not None and self.lat_deg is not None

    @property
    def home_local_m(self) -> tuple[float, float, float] | None:
        """Home in the local NED frame: HOME_POSITION's x, y, z, or (where the autopilot
        leaves them NaN) home's WGS84 position placed relative to GPS_GLOBAL_ORIGIN."""
        if self.home_ned_m is not None:
            return self.home_ned_m
        if self.home_wgs84 is None or self.origin_wgs84 is None:
            return None
        o = self.origin_wgs84
        e, n, u = GeoOrigin(lat_deg=o[0], lon_deg=o[1], alt_m=o[2]).wgs84_to_enu(
            *self.home_wgs84)
        return n, e, -u

    @property
    def alt_above_home_m(self) -> float | None:
        """Height above home from the local position and home's place in the local frame
        (None while either is unknown)."""
        home = self.home_local_m
        if self.pos_ned_m is None or home is None:
            return None
        return home[2] - self.pos_ned_m[2]

    @property
    def on_ground(self) -> bool:
        return self.landed_state == LANDED_ON_GROUND


def _deg(v: int) -> float:
    return v * 1e-7


def _bounded(values, limit: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= limit for v in values)


def _on_globe(lat_e7: int, lon_e7: int) -> bool:
    return abs(lat_e7) <= 900_000_000 and abs(lon_e7) <= 1_800_000_000


_CHECKS = {
    "LOCAL_POSITION_NED": lambda m: _bounded((m.x, m.y, m.z), MAX_POS_M)
    and _bounded((m.vx, m.vy, m.vz), MAX_VEL_MPS),
    "GLOBAL_POSITION_INT": lambda m: _on_globe(m.lat, m.lon),
    "HOME_POSITION": lambda m: _on_globe(m.latitude, m.longitude)
    and all(not math.isfinite(v) or abs(v) <= MAX_POS_M for v in (m.x, m.y, m.z)),
    "GPS_GLOBAL_ORIGIN": lambda m: _on_globe(m.latitude, m.longitude),
    "SYS_STATUS": lambda m: -1 <= m.battery_remaining <= 100,
    "CAMERA_TRACKING_GEO_STATUS": lambda m: _on_globe(m.lat, m.lon),
}


def plausible(msg: M.MAVLink_message) -> bool:
    """False if ``msg`` carries numbers no vehicle can report (see the module docstring)."""
    check = _CHECKS.get(msg.get_type())
    return check is None or bool(check(msg))


def update(s: VehicleTelemetry, msg: M.MAVLink_message, now_s: float) -> VehicleTelemetry:
    """The state after ``msg`` (unchanged for messages telemetry does not track)."""
    handler = _UPDATES.get(msg.get_type())
    return s if handler is None else handler(s, msg, now_s)


def _heartbeat(s, m, now_s):
    if m.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_CAMERA, M.MAV_TYPE_GIMBAL):
        return s
    return replace(s, heartbeat_t_s=now_s, autopilot=m.autopilot, vehicle_type=m.type,
                   base_mode=m.base_mode, custom_mode=m.custom_mode,
                   armed=bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
                   system_status=m.system_status)


def _local(s, m, now_s):
    return replace(s, local_t_s=now_s, pos_ned_m=(m.x, m.y, m.z), vel_ned_mps=(m.vx, m.vy, m.vz))


def _global(s, m, now_s):
    return replace(s, global_t_s=now_s, lat_deg=_deg(m.lat), lon_deg=_deg(m.lon),
                   alt_amsl_m=m.alt * 1e-3, rel_alt_m=m.relative_alt * 1e-3,
                   boot_s=m.time_boot_ms * 1e-3)


def _home(s, m, now_s):
    local = (float(m.x), float(m.y), float(m.z))
    return replace(s, home_t_s=now_s,
                   home_wgs84=(_deg(m.latitude), _deg(m.longitude), m.altitude * 1e-3),
                   home_ned_m=local if all(map(math.isfinite, local)) else None)


def _origin(s, m, now_s):
    return replace(s, origin_wgs84=(_deg(m.latitude), _deg(m.longitude), m.altitude * 1e-3))


def _sys_status(s, m, now_s):
    frac = None if m.battery_remaining < 0 else m.battery_remaining / 100.0
    volt = None if m.voltage_battery == 65535 else m.voltage_battery * 1e-3
    return replace(s, sys_status_t_s=now_s, battery_fraction=frac, battery_v=volt,
                   prearm_ok=bool(m.onboard_control_sensors_health & PREARM_BIT))


def _ext_state(s, m, now_s):
    return replace(s, landed_state=m.landed_state)


def _text(s, m, now_s):
    text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
    return replace(s, last_text=text.rstrip("\x00"))


_UPDATES = {
    "HEARTBEAT": _heartbeat,
    "LOCAL_POSITION_NED": _local,
    "GLOBAL_POSITION_INT": _global,
    "HOME_POSITION": _home,
    "GPS_GLOBAL_ORIGIN": _origin,
    "SYS_STATUS": _sys_status,
    "EXTENDED_SYS_STATE": _ext_state,
    "STATUSTEXT": _text,
}
