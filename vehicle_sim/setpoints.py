"""SET_POSITION_TARGET_* messages to :class:`RawTarget` in the local NED frame.

A field is ignored when its ``type_mask`` bit is set or its value is NaN (PX4's
convention). Frames: LOCAL_NED, LOCAL_OFFSET_NED (positions relative to the vehicle's
current position) and, for the global message, GLOBAL_INT (AMSL) and
GLOBAL_RELATIVE_ALT_INT (above home). Other frames are rejected (None).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.geo import LocalFrame
from vehicle_sim.profiles.base import RawTarget

M = mavlink
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048


def _field(mask: int, bit: int, value: float) -> float | None:
    if mask & (1 << bit) or not math.isfinite(value):
        return None
    return float(value)


def _triple(mask: int, first_bit: int, values) -> tuple[float | None, float | None, float | None]:
    a, b, c = (_field(mask, first_bit + k, v) for k, v in enumerate(values))
    return a, b, c


def _yaws(msg) -> tuple[float | None, float | None]:
    yaw = None if msg.type_mask & YAW_IGNORE or not math.isfinite(msg.yaw) else float(msg.yaw)
    rate = (None if msg.type_mask & YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate)
            else float(msg.yaw_rate))
    return yaw, rate


def target_from_local(msg, pos_now_ned_m) -> RawTarget | None:
    mask = int(msg.type_mask)
    pos = _triple(mask, 0, (msg.x, msg.y, msg.z))
    if msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
        pos = tuple(None if p is None else p + pos_now_ned_m[k] for k, p in enumerate(pos))
    elif msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
        return None
    yaw, rate = _yaws(msg)
    return RawTarget(type_mask=mask, pos_ned_m=pos,
                     vel_ned_mps=_triple(mask, 3, (msg.vx, msg.vy, msg.vz)),
                     acc_ned_mps2=_triple(mask, 6, (msg.afx, msg.afy, msg.afz)),
                     yaw_rad=yaw, yaw_rate_radps=rate)


def target_from_global(msg, frame: LocalFrame) -> RawTarget | None:
    mask = int(msg.type_mask)
    if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT:
        base_alt_m = 0.0
    elif msg.coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
        base_alt_m = frame.home_wgs84[2]
    else:
        return None
    pos: tuple[float | None, float | None, float | None] = (None, None, None)
    if not mask & 0b111:
        if not math.isfinite(msg.alt):
            return None
        x, y, z = frame.wgs84_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, base_alt_m + msg.alt)
        pos = (x, y, z)
    elif mask & 0b111 != 0b111:
        return None  # partly ignored global positions are not supported
    yaw, rate = _yaws(msg)
    return RawTarget(type_mask=mask, pos_ned_m=pos,
                     vel_ned_mps=_triple(mask, 3, (msg.vx, msg.vy, msg.vz)),
                     acc_ned_mps2=_triple(mask, 6, (msg.afx, msg.afy, msg.afz)),
                     yaw_rad=yaw, yaw_rate_radps=rate)
