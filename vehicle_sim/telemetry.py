"""Telemetry messages built from a simulated vehicle, and the default stream rates.

Every timestamp is simulated time since boot (``t_s`` is on the vehicle's clock).
Positions carry the simulated GPS error when ``--gps-noise`` is set; the camera and the
physics use the true position.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.profiles.base import Action
from vehicle_sim.vehicle import SimVehicle

M = mavlink
UINT16_MAX = 65535
#: message id -> default rate in Hz (simulated time)
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 4.0,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.2,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,  # on request only
}
#: messages whose rate a client may not change (HEARTBEAT is the link's liveness)
FIXED_RATES = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT})
MIN_INTERVAL_S = 0.02  # at most 50 Hz of simulated time per message

CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_BATTERY)


def _clamp(v: float, lo: int, hi: int) -> int:
    """An integer field value, saturated to the field's range."""
    if v != v:  # NaN
        return lo
    return int(min(max(v, lo), hi))


def boot_ms(t_s: float) -> int:
    return max(0, int(t_s * 1000.0)) & 0xFFFFFFFF


def heartbeat(v: SimVehicle) -> mavlink.MAVLink_message:
    ap = v.autopilot
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    if ap.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    state = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, ap.mav_autopilot, base,
                                       ap.encode_mode(), state, 3)


def sys_status(v: SimVehicle, errors_comm: int, drop_rate_cpct: int) -> mavlink.MAVLink_message:
    b = v.battery
    present = health = SENSORS
    if v.autopilot.config().fence_action is not Action.NONE:
        present |= M.MAV_SYS_STATUS_GEOFENCE
        health |= 0 if v.autopilot.fence_breach else M.MAV_SYS_STATUS_GEOFENCE
    return M.MAVLink_sys_status_message(
        present, present, health, 100, _clamp(b.voltage_v * 1000, 0, 65534),
        _clamp(b.current_a * 100, -1, 32767), _clamp(round(b.remaining * 100), 0, 100),
        _clamp(drop_rate_cpct, 0, 10000), _clamp(errors_comm, 0, UINT16_MAX),
        0, 0, 0, 0)


def battery_status(v: SimVehicle) -> mavlink.MAVLink_message:
    b = v.battery
    cell_mv = int(b.voltage_v / b.spec.cells * 1000)
    cells = [cell_mv] * b.spec.cells + [UINT16_MAX] * (10 - b.spec.cells)
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells,
        _clamp(b.current_a * 100, -1, 32767), _clamp(b.used_mah, 0, 2**31 - 1), -1,
        _clamp(round(b.remaining * 100), 0, 100), _clamp(b.time_remaining_s(), 0, 2**31 - 1),
        M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)


def attitude(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    s = v.state()
    return M.MAVLink_attitude_message(boot_ms(t_s), s.roll_rad, s.pitch_rad, s.yaw_rad,
                                      0.0, 0.0, s.yaw_rate_radps)


def local_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    x, y, z = v.measured_pos_ned_m()
    vx, vy, vz = v.state().vel_ned_mps
    return M.MAVLink_local_position_ned_message(boot_ms(t_s), x, y, z, vx, vy, vz)


def global_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    x, y, z = v.measured_pos_ned_m()
    lat, lon, alt = v.frame.ned_to_wgs84(x, y, z)
    s = v.state()
    vx, vy, vz = s.vel_ned_mps
    hdg = int(round(math.degrees(s.yaw_rad) % 360.0 * 100)) % 36000
    return M.MAVLink_global_position_int_message(
        boot_ms(t_s), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        int(round(-z * 1000)), _clamp(vx * 100, -32768, 32767), _clamp(vy * 100, -32768, 32767),
        _clamp(vz * 100, -32768, 32767), hdg)


def extended_sys_state(v: SimVehicle) -> mavlink.MAVLink_message:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                int(v.autopilot.landed_state))


def home_position(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    lat, lon, alt = v.frame.home_wgs84
    return M.MAVLink_home_position_message(
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6))


def gps_global_origin(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    lat, lon, alt = v.frame.home_wgs84
    return M.MAVLink_gps_global_origin_message(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                               int(round(alt * 1000)), int(t_s * 1e6))


def position_target(v: SimVehicle, t_s: float) -> mavlink.MAVLink_message:
    sp = v.autopilot.guidance
    mask = 0
    vals: list[float] = []
    if sp is None:
        return M.MAVLink_position_target_local_ned_message(
            boot_ms(t_s), M.MAV_FRAME_LOCAL_NED, 0b110111111111, *([0.0] * 11))
    groups = (sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2)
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


def build(msg_id: int, v: SimVehicle, t_s: float, *, errors_comm: int = 0,
          drop_rate_cpct: int = 0) -> mavlink.MAVLink_message | None:
    """The message with this id, or None if this vehicle does not produce it."""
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
    timed = {
        M.MAVLINK_MSG_ID_ATTITUDE: attitude,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position,
        M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target,
    }.get(msg_id)
    return timed(v, t_s) if timed else None
