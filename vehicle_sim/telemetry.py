"""Telemetry messages built from a simulated vehicle.

Every timestamp is simulated time since boot (``t_s`` is on the vehicle's clock).
Positions carry the simulated GPS error when ``--gps-noise`` is set; the camera and the
physics use the true position. Local positions are relative to the EKF origin
(``Autopilot.origin_ned_m``); the physics frame is converted here, at the boundary.

:func:`build` returns None when the firmware would send nothing now (for example
HOME_POSITION before home is set); which messages a channel streams, and how often, is
``vehicle_sim.streams``.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.profiles.base import Action
from vehicle_sim.vehicle import SimVehicle

M = mavlink
UINT16_MAX = 65535
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_BATTERY)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
#: EKF_STATUS_REPORT flags once EKF3 uses GPS, measured on ArduCopter SITL (0x33f)
EKF_FLAGS_GPS = 0x33F
#: before that: attitude, vertical velocity and position, constant position mode
EKF_FLAGS_NO_GPS = (M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS
                    | M.EKF_CONST_POS_MODE)


def _clamp(v: float, lo: int, hi: int) -> int:
    """An integer field value, saturated to the field's range."""
    if v != v:  # NaN
        return lo
    return int(min(max(v, lo), hi))


def boot_ms(t_s: float) -> int:
    return max(0, int(t_s * 1000.0)) & 0xFFFFFFFF


def _e7(deg: float) -> int:
    return int(round(deg * 1e7))


def _is_ardupilot(v: SimVehicle) -> bool:
    return v.autopilot.name == "ardupilot"


def to_origin(v: SimVehicle, p: tuple[float, float, float]) -> tuple[float, float, float]:
    """A physics-frame point relative to the EKF origin (MAVLink LOCAL_NED)."""
    o = v.autopilot.origin_ned_m
    return (p[0] - o[0], p[1] - o[1], p[2] - o[2])


def heartbeat(v: SimVehicle) -> mavlink.MAVLink_message:
    ap = v.autopilot
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    if ap.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    state = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, ap.mav_autopilot, base,
                                       ap.encode_mode(), state, 3)


def battery_fields(v: SimVehicle) -> tuple[int, int, int]:
    """(voltage mV, current cA, remaining %) as SYS_STATUS carries them.

    ArduPilot (GCS_Common.cpp send_sys_status, battery_remaining_pct;
    AP_BattMonitor_Backend::capacity_remaining_pct): with BATT_MONITOR 3 (voltage only)
    or BATT_CAPACITY <= 10 the remaining is unknown (-1) and, without a current sensor,
    the current too (-1); the percentage is truncated. PX4 (streams/SYS_STATUS.hpp):
    ceilf(remaining * 100)."""
    b = v.battery
    mv = _clamp(b.voltage_v * 1000, 0, 65534)
    ca = _clamp(b.current_a * 100, -1, 32767)
    if _is_ardupilot(v):
        p = v.autopilot.params
        has_current = int(p["BATT_MONITOR"]) == 4
        if not has_current:
            return mv, -1, -1
        if p["BATT_CAPACITY"] <= 10:
            return mv, ca, -1
        return mv, ca, _clamp(math.floor(b.remaining * 100), 0, 100)
    return mv, ca, _clamp(math.ceil(b.remaining * 100 - 1e-9), 0, 100)


def sys_status(v: SimVehicle, errors_comm: int, drop_rate_cpct: int) -> mavlink.MAVLink_message:
    """SYS_STATUS. The pre-arm bit: ArduPilot (GCS.cpp GCS::update_sensor_status_flags)
    present and enabled, healthy when armed or the pre-arm checks pass; PX4
    (streams/SYS_STATUS.hpp) in health only, from can_arm_mode_flags of the current
    nav_state."""
    ap = v.autopilot
    present = enabled = health = SENSORS
    if ap.config().fence_action is not Action.NONE:
        present |= M.MAV_SYS_STATUS_GEOFENCE
        enabled |= M.MAV_SYS_STATUS_GEOFENCE
        health |= 0 if ap.fence_breach else M.MAV_SYS_STATUS_GEOFENCE
    if _is_ardupilot(v):
        present |= PREARM
        enabled |= PREARM
        if ap.armed or ap.prearm_ok:
            health |= PREARM
    elif ap.prearm_ok:
        health |= PREARM
    mv, ca, pct = battery_fields(v)
    return M.MAVLink_sys_status_message(
        present, enabled, health, 100, mv, ca, pct,
        _clamp(drop_rate_cpct, 0, 10000), _clamp(errors_comm, 0, UINT16_MAX), 0, 0, 0, 0)


def battery_status(v: SimVehicle) -> mavlink.MAVLink_message:
    b = v.battery
    _, ca, pct = battery_fields(v)
    cell_mv = int(b.voltage_v / b.spec.cells * 1000)
    cells = [cell_mv] * b.spec.cells + [UINT16_MAX] * (10 - b.spec.cells)
    used = _clamp(b.used_mah, 0, 2**31 - 1) if ca != -1 else -1
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells, ca, used, -1,
        pct, _clamp(b.time_remaining_s(), 0, 2**31 - 1) if pct >= 0 else 0,
        M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)


def attitude(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    s = v.state()
    return M.MAVLink_attitude_message(boot_ms(t_s), s.roll_rad, s.pitch_rad, s.yaw_rad,
                                      0.0, 0.0, s.yaw_rate_radps)


def local_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message | None:
    """LOCAL_POSITION_NED relative to the EKF origin. ArduPilot sends nothing until the
    EKF has a position (GCS_Common.cpp send_local_position:
    get_relative_position_NED_origin fails); PX4 publishes its local position from boot
    (streams/LOCAL_POSITION_NED.hpp)."""
    if _is_ardupilot(v) and not v.autopilot.position_valid:
        return None
    x, y, z = to_origin(v, v.measured_pos_ned_m())
    vx, vy, vz = v.state().vel_ned_mps
    return M.MAVLink_local_position_ned_message(boot_ms(t_s), x, y, z, vx, vy, vz)


def global_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message | None:
    """GLOBAL_POSITION_INT, relative_alt above home. ArduPilot sends stale data (zeros)
    before the EKF has an origin (GCS_Common.cpp send_global_position_int ignores
    get_location's result); PX4 sends only a valid global position
    (streams/GLOBAL_POSITION_INT.hpp, _gpos_sub.update)."""
    ap = v.autopilot
    s = v.state()
    if not ap.position_valid and not _is_ardupilot(v):
        return None
    if not ap.origin_valid:
        return M.MAVLink_global_position_int_message(boot_ms(t_s), 0, 0, 0, 0, 0, 0, 0,
                                                     _heading_cdeg(s.yaw_rad))
    m = v.measured_pos_ned_m()
    lat, lon, alt = v.frame.ned_to_wgs84(*m)
    rel = ap.home_or_start[2] - m[2]
    vx, vy, vz = s.vel_ned_mps
    return M.MAVLink_global_position_int_message(
        boot_ms(t_s), _e7(lat), _e7(lon), int(round(alt * 1000)), int(round(rel * 1000)),
        _clamp(vx * 100, -32768, 32767), _clamp(vy * 100, -32768, 32767),
        _clamp(vz * 100, -32768, 32767), _heading_cdeg(s.yaw_rad))


def _heading_cdeg(yaw_rad: float) -> int:
    return int(round(math.degrees(yaw_rad) % 360.0 * 100)) % 36000


def gps_raw_int(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    """GPS_RAW_INT of the simulated receiver: fix type 6 on ArduPilot SITL (measured), 3
    on PX4 (src/modules/simulation/sensor_gps_sim/SensorGpsSim.cpp)."""
    m = v.measured_pos_ned_m()
    lat, lon, alt = v.frame.ned_to_wgs84(*m)
    vx, vy, _ = v.state().vel_ned_mps
    cog = int(round(math.degrees(math.atan2(vy, vx)) % 360 * 100)) if vx or vy else UINT16_MAX
    fix = 6 if _is_ardupilot(v) else 3
    return M.MAVLink_gps_raw_int_message(
        int(t_s * 1e6), fix, _e7(lat), _e7(lon), int(round(alt * 1000)), 70, 100,
        _clamp(math.hypot(vx, vy) * 100, 0, 65534), cog, 10)


def system_time(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    """SYSTEM_TIME: time_boot_ms the simulated time; time_unix_usec the launch wall time
    plus the simulated time elapsed (the simulated GPS clock). ArduPilot
    (GCS_Common.cpp send_system_time) reports 0 until its RTC is set from GPS, stood
    for here by the EKF origin."""
    unix_us = int((v.unix_start_s + t_s) * 1e6)
    if _is_ardupilot(v) and not v.autopilot.origin_valid:
        unix_us = 0
    return M.MAVLink_system_time_message(unix_us, boot_ms(t_s))


def ekf_status_report(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    """EKF_STATUS_REPORT (ArduPilot): 0x33f once EKF3 uses GPS (measured on SITL)."""
    flags = EKF_FLAGS_GPS if v.autopilot.position_valid else EKF_FLAGS_NO_GPS
    return M.MAVLink_ekf_status_report_message(flags, 0.02, 0.02, 0.02, 0.02, 0.0, 0.0)


def extended_sys_state(v: SimVehicle) -> mavlink.MAVLink_message:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                int(v.autopilot.landed_state))


def home_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message | None:
    """HOME_POSITION: lat/lon/alt (AMSL) of home and x, y, z = home relative to the EKF
    origin; nothing before home is set (ArduPilot GCS_Common.cpp send_home_position; PX4
    streams/HOME_POSITION.hpp, valid_hpos). ArduPilot sends q as NaN."""
    ap = v.autopilot
    if ap.home_ned_m is None:
        return None
    lat, lon, alt = v.frame.ned_to_wgs84(*ap.home_ned_m)
    x, y, z = to_origin(v, ap.home_ned_m)
    q = [math.nan] * 4 if _is_ardupilot(v) else [1.0, 0.0, 0.0, 0.0]
    return M.MAVLink_home_position_message(
        _e7(lat), _e7(lon), int(round(alt * 1000)), x, y, z, q, 0.0, 0.0, 0.0, int(t_s * 1e6))


def gps_global_origin(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message | None:
    """GPS_GLOBAL_ORIGIN: the EKF origin's WGS84; nothing before it is set (ArduPilot
    GCS_Common.cpp send_gps_global_origin; PX4 streams/GPS_GLOBAL_ORIGIN.hpp)."""
    ap = v.autopilot
    if not ap.origin_valid:
        return None
    lat, lon, alt = v.frame.ned_to_wgs84(*ap.origin_ned_m)
    return M.MAVLink_gps_global_origin_message(_e7(lat), _e7(lon), int(round(alt * 1000)),
                                               int(t_s * 1e6))


def position_target(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    """POSITION_TARGET_LOCAL_NED: the target being tracked, positions relative to the
    EKF origin."""
    sp = v.autopilot.guidance
    mask = 0
    vals: list[float] = []
    if sp is None:
        return M.MAVLink_position_target_local_ned_message(
            boot_ms(t_s), M.MAV_FRAME_LOCAL_NED, 0b110111111111, *([0.0] * 11))
    o = v.autopilot.origin_ned_m
    groups = (tuple(None if p is None else p - o[k] for k, p in enumerate(sp.pos_ned_m)),
              sp.vel_ned_mps, sp.acc_ned_mps2)
    for g, group in enumerate(groups):
        for k, value in enumerate(group):
            if value is None:
                mask |= 1 << (3 * g + k)
            vals.append(0.0 if value is None else float(value))
    if sp.yaw_rad is None:
        mask |= 1024
    if sp.yaw_rate_radps is None:
        mask |= 2048
    return M.MAVLink_position_target_local_ned_message(
        boot_ms(t_s), M.MAV_FRAME_LOCAL_NED, mask, *vals, sp.yaw_rad or 0.0,
        sp.yaw_rate_radps or 0.0)


def autopilot_version(v: SimVehicle) -> mavlink.MAVLink_message:
    ap = v.autopilot
    caps = CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if ap.param_bytewise
                           else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    version = (1 << 24) | (14 << 16) | (0 << 8) | 255 if ap.name == "px4" else (4 << 24) | (5 << 16)
    return M.MAVLink_autopilot_version_message(
        caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x5653, 1, 0x5653494D00 + v.sysid,
        [0] * 18)


_BUILDERS = {
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status_report,
}
#: every message id :func:`build` can produce
PRODUCED = frozenset(_BUILDERS) | {
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}


def build(msg_id: int, v: SimVehicle, t_s: float, *, errors_comm: int = 0,
          drop_rate_cpct: int = 0) -> mavlink.MAVLink_message | None:
    """The message with this id, or None if the vehicle has nothing to send now."""
    if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
        return heartbeat(v)
    if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
        return sys_status(v, errors_comm, drop_rate_cpct)
    if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return battery_status(v)
    if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return extended_sys_state(v)
    if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return autopilot_version(v)
    builder = _BUILDERS.get(msg_id)
    return builder(v, t_s) if builder else None
