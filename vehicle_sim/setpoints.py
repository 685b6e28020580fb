"""SET_POSITION_TARGET_* messages to :class:`RawTarget` in the local NED frame.

A field is ignored when its ``type_mask`` bit is set or its value is NaN (PX4's
convention). Frames: LOCAL_NED (positions relative to the EKF origin: ArduPilot
ArduCopter/GCS_MAVLink_Copter.cpp handle_message_set_position_target_local_ned with
mode_guided.cpp set_destination, Location::AltFrame::ABOVE_ORIGIN; PX4 mavlink_receiver.cpp
handle_message_set_position_target_local_ned, the ekf2 local frame), LOCAL_OFFSET_NED
(relative to the vehicle's current position) and, for the global message, GLOBAL_INT
(AMSL) and GLOBAL_RELATIVE_ALT_INT (above home). The result is in the physics frame.
Other frames are rejected (None), and so is a message with a used field that is
infinite or beyond the plausible (a position more than ``MAX_POS_M`` from home, a speed
above ``MAX_VEL_MPS``, an acceleration above ``MAX_ACC_MPS2``), or a latitude/longitude
off the globe: garbage is never flown.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.geo import LocalFrame
from vehicle_sim.profiles.base import RawTarget

M = mavlink
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048
MAX_POS_M = 1e6
MAX_VEL_MPS = 1e3
MAX_ACC_MPS2 = 1e3
_LIMITS = (MAX_POS_M, MAX_VEL_MPS, MAX_ACC_MPS2)


class _Absurd(Exception):
    """A used field that no autopilot should fly: the whole message is refused."""


def _field(mask: int, bit: int, value: float) -> float | None:
    if mask & (1 << bit) or math.isnan(value):
        return None
    if not abs(value) <= _LIMITS[bit // 3]:
        raise _Absurd
    return float(value)


def _triple(mask: int, first_bit: int, values) -> tuple[float | None, float | None, float | None]:
    a, b, c = (_field(mask, first_bit + k, v) for k, v in enumerate(values))
    return a, b, c


def _plausible_pos(pos: tuple[float | None, float | None, float | None]) -> bool:
    return all(p is None or abs(p) <= MAX_POS_M for p in pos)


def _yaws(msg) -> tuple[float | None, float | None]:
    yaw = None if msg.type_mask & YAW_IGNORE or not math.isfinite(msg.yaw) else float(msg.yaw)
    rate = (None if msg.type_mask & YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate)
            else float(msg.yaw_rate))
    return yaw, rate


def target_from_local(msg, pos_now_ned_m,
                      origin_ned_m=(0.0, 0.0, 0.0)) -> RawTarget | None:
    """A SET_POSITION_TARGET_LOCAL_NED in the physics frame (``origin_ned_m``: the EKF
    origin there)."""
    mask = int(msg.type_mask)
    if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
        return None
    try:
        pos = _triple(mask, 0, (msg.x, msg.y, msg.z))
        vel = _triple(mask, 3, (msg.vx, msg.vy, msg.vz))
        acc = _triple(mask, 6, (msg.afx, msg.afy, msg.afz))
    except _Absurd:
        return None
    base = pos_now_ned_m if msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED else origin_ned_m
    pos = tuple(None if p is None else p + base[k] for k, p in enumerate(pos))
    if not _plausible_pos(pos):
        return None
    yaw, rate = _yaws(msg)
    return RawTarget(type_mask=mask, pos_ned_m=pos, vel_ned_mps=vel, acc_ned_mps2=acc,
                     yaw_rad=yaw, yaw_rate_radps=rate)


def target_from_global(msg, frame: LocalFrame, home_amsl_m: float | None = None
                       ) -> RawTarget | None:
    """A SET_POSITION_TARGET_GLOBAL_INT in the physics frame; relative altitudes are above
    ``home_amsl_m`` (default: the start point's ground)."""
    mask = int(msg.type_mask)
    if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT:
        base_alt_m = 0.0
    elif msg.coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
        base_alt_m = frame.home_wgs84[2] if home_amsl_m is None else home_amsl_m
    else:
        return None
    pos: tuple[float | None, float | None, float | None] = (None, None, None)
    if not mask & 0b111:
        lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
        if not (math.isfinite(msg.alt) and abs(lat) <= 90 and abs(lon) <= 180):
            return None
        pos = frame.wgs84_to_ned(lat, lon, base_alt_m + msg.alt)
        if not _plausible_pos(pos):
            return None
    elif mask & 0b111 != 0b111:
        return None  # partly ignored global positions are not supported
    try:
        vel = _triple(mask, 3, (msg.vx, msg.vy, msg.vz))
        acc = _triple(mask, 6, (msg.afx, msg.afy, msg.afz))
    except _Absurd:
        return None
    yaw, rate = _yaws(msg)
    return RawTarget(type_mask=mask, pos_ned_m=pos, vel_ned_mps=vel, acc_ned_mps2=acc,
                     yaw_rad=yaw, yaw_rate_radps=rate)
