"""Per-channel telemetry streams: what one link gets, how often, and the stream commands.

A vehicle has one MAVLink channel per link (``endpoint.VehicleEndpoint``); rates are per
channel, as on both autopilots. The policy is the profile's:

ArduPilot (ArduCopter, libraries/GCS_MAVLink):

- every MAV<n>_* stream rate defaults to 0 (GCS_MAVLink_Parameters.cpp, the
  APM_BUILD_COPTER_OR_HELI branch): only HEARTBEAT (1 Hz), the TIMESYNC request every
  10 s (GCS_Common.cpp GCS_MAVLINK::update_receive, send_timesync) and STATUSTEXT go
  out until asked; STATUSTEXT only to a channel that has received something
  (GCS.cpp GCS::statustext_send_channel_mask, GCS_Common.cpp packetReceived);
- REQUEST_DATA_STREAM (GCS_Param.cpp handle_request_data_stream) sets a group's rate
  on this channel; the groups (GCS_MAVLink_Parameters.cpp STREAM_*_msgs) are listed in
  ``AP_GROUPS``; EXTENDED_SYS_STATE, HOME_POSITION, GPS_GLOBAL_ORIGIN and
  POSITION_TARGET_LOCAL_NED are in none;
- SET_MESSAGE_INTERVAL (GCS_Common.cpp handle_command_set_message_interval,
  set_message_interval), GET_MESSAGE_INTERVAL, REQUEST_MESSAGE
  (handle_command_request_message): see the methods;
- each time home is set, HOME_POSITION and GPS_GLOBAL_ORIGIN go once to every channel
  (AP_AHRS::set_home: GCS_SEND_MESSAGE(MSG_HOME), GCS_SEND_MESSAGE(MSG_ORIGIN)).

PX4 (src/modules/mavlink): the defaults of the channel's mode (mavlink_main.cpp
Mavlink::configure_streams_to_default, ``PX4_RATES``); SET_MESSAGE_INTERVAL and
REQUEST_MESSAGE per mavlink_receiver.cpp; a stream with nothing to send tries again at
the next tick (MavlinkStream::update keeps it due); GPS_GLOBAL_ORIGIN is sent only
when the origin changes or is requested (streams/GPS_GLOBAL_ORIGIN.hpp).

vehicle_sim ticks every 20 ms of simulated time, so no message goes out faster than
50 Hz whatever its interval.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim import telemetry
from vehicle_sim.profiles.base import ACCEPTED, DENIED, FAILED

if TYPE_CHECKING:
    from vehicle_sim.endpoint import VehicleEndpoint

M = mavlink
#: from ``due_message``: nothing to send and nothing to retry
SKIP = False

# ----- ArduPilot --------------------------------------------------------------------
#: MAV<n>_ parameter suffix -> (MAV_DATA_STREAM id, the messages vehicle_sim sends of
#: that group); GCS_MAVLink_Parameters.cpp STREAM_EXTENDED_STATUS_msgs (MSG_SYS_STATUS,
#: MSG_GPS_RAW, ...), STREAM_POSITION_msgs (MSG_LOCATION, MSG_LOCAL_POSITION),
#: STREAM_EXTRA1_msgs (MSG_ATTITUDE, ...), STREAM_EXTRA3_msgs (MSG_SYSTEM_TIME,
#: MSG_BATTERY_STATUS, MSG_EKF_STATUS_REPORT, ...)
AP_GROUPS: dict[str, tuple[int, tuple[int, ...]]] = {
    "EXT_STAT": (M.MAV_DATA_STREAM_EXTENDED_STATUS,
                 (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT)),
    "POSITION": (M.MAV_DATA_STREAM_POSITION,
                 (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)),
    "EXTRA1": (M.MAV_DATA_STREAM_EXTRA1, (M.MAVLINK_MSG_ID_ATTITUDE,)),
    "EXTRA3": (M.MAV_DATA_STREAM_EXTRA3,
               (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                M.MAVLINK_MSG_ID_EKF_STATUS_REPORT)),
}
#: the ids GCS_Common.cpp mavlink_id_to_ap_message_id knows, of those vehicle_sim sends
AP_KNOWN = frozenset(m for _, ids in AP_GROUPS.values() for m in ids) | {
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
#: ArduCopter's default SCHED_LOOP_RATE (400 Hz): GCS_MAVLINK::cap_message_interval
#: refuses intervals with interval_ms * 800 < loop period (2500 us)
AP_LOOP_PERIOD_US = 2500
AP_TIMESYNC_INTERVAL_S = 10.0


def _finite_int(value: float) -> int | None:
    return int(value) if math.isfinite(value) else None


class ArduPilotStreams:
    """GCS_MAVLINK's per-channel message intervals (module docstring)."""

    known = AP_KNOWN
    retry_unsent = False
    statustext_needs_active = True

    def group_param(self, ep: VehicleEndpoint, group: str) -> str | None:
        name = f"MAV{ep.index + 1}_{group}"
        return name if name in ep.vehicle.autopilot.params.values else None

    def group_interval_s(self, ep: VehicleEndpoint, group: str) -> float:
        """GCS_MAVLINK::get_interval_for_stream: 1000 / rate ms (0 off, at most 60 s)."""
        name = self.group_param(ep, group)
        rate = int(ep.vehicle.autopilot.params[name]) if name else ep.group_rates.get(group, 0)
        return _rate_interval_s(rate)

    def default_interval_s(self, ep: VehicleEndpoint, msg_id: int) -> float:
        """GCS_MAVLINK::get_default_interval_for_ap_message: HEARTBEAT 1 s, else the rate
        of the stream group the message is in (0: not in one)."""
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return 1.0
        for group, (_, ids) in AP_GROUPS.items():
            if msg_id in ids:
                return self.group_interval_s(ep, group)
        return 0.0

    def initial_intervals(self, ep: VehicleEndpoint) -> dict[int, float]:
        return {m: self.default_interval_s(ep, m) for m in sorted(self.known)}

    def set_interval(self, ep: VehicleEndpoint, p: tuple[float, ...]) -> int:
        """handle_command_set_message_interval: param3 != 0 DENIED; set_message_interval:
        unknown id DENIED, 0 the default, -1 stop, other negatives DENIED, under 1 ms is
        1 ms, over 60 s is 60 s, faster than cap_message_interval allows DENIED."""
        if p[2] != 0 or not math.isfinite(p[2]):
            return DENIED
        msg_id, interval_us = _finite_int(p[0]), _finite_int(p[1])
        if msg_id is None or msg_id not in self.known or interval_us is None:
            return DENIED
        if interval_us == 0:
            interval_s = self.default_interval_s(ep, msg_id)
        elif interval_us == -1:
            interval_s = 0.0
        elif interval_us < 0:
            return DENIED
        else:
            interval_ms = 1 if interval_us < 1000 else min(interval_us // 1000, 60000)
            if interval_ms * 800 < AP_LOOP_PERIOD_US:
                ep.vehicle.autopilot.note(6, f"Requested rate for message ID {msg_id} too "
                                             "fast. Increase SCHED_LOOP_RATE")
                return DENIED
            interval_s = interval_ms / 1000.0
        ep.set_interval_s(msg_id, interval_s)
        return ACCEPTED

    def get_interval(self, ep: VehicleEndpoint, msg_id_f: float) -> tuple[int, list, list]:
        """handle_command_get_message_interval: MESSAGE_INTERVAL (0 and FAILED for an
        unknown id, -1 when not streaming) before the ACK."""
        msg_id = _finite_int(msg_id_f)
        if msg_id is None or not 0 <= msg_id < 65536:
            return FAILED, [M.MAVLink_message_interval_message(0, 0)], []
        if msg_id not in self.known:
            return FAILED, [M.MAVLink_message_interval_message(msg_id, 0)], []
        s = ep.intervals_s.get(msg_id, 0.0)
        us = int(round(s * 1e6)) if s > 0 else -1
        return ACCEPTED, [M.MAVLink_message_interval_message(msg_id, us)], []

    def request_message(self, ep: VehicleEndpoint, p: tuple[float, ...],
                        t_s: float) -> tuple[int, list, list]:
        """handle_command_request_message: MESSAGE_INTERVAL is GET_MESSAGE_INTERVAL of
        param2; an unknown id FAILED; otherwise ACCEPTED and the message is queued, which
        sends nothing when there is nothing to send (send_home_position before home)."""
        msg_id = _finite_int(p[0])
        if msg_id == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self.get_interval(ep, p[1])
        if msg_id is None or msg_id not in self.known:
            return FAILED, [], []
        msg = ep.build(msg_id, t_s)
        return ACCEPTED, [], [msg] if msg is not None else []

    def request_data_stream(self, ep: VehicleEndpoint, msg) -> None:
        """GCS_Param.cpp handle_request_data_stream: start_stop 0 stops, 1 sets
        req_message_rate, anything else is ignored; MAV_DATA_STREAM_ALL sets every group;
        the rate is kept in MAV<n>_<group> (not saved: Copter passes persist false); no
        ACK."""
        if msg.start_stop == 0:
            rate = 0
        elif msg.start_stop == 1:
            rate = int(msg.req_message_rate)
            rate = rate - 65536 if rate > 32767 else rate  # int16_t freq
        else:
            return
        if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
            groups = list(AP_GROUPS)
        else:
            groups = [g for g, (sid, _) in AP_GROUPS.items() if sid == msg.req_stream_id]
        for group in groups:
            name = self.group_param(ep, group)
            if name is None or not ep.vehicle.autopilot.params.set(name, rate):
                ep.group_rates[group] = rate
                if name is not None:  # out of the parameter's range: in force anyway
                    ep.vehicle.autopilot.params.values[name] = float(rate)
            interval = _rate_interval_s(rate)
            for msg_id in AP_GROUPS[group][1]:
                ep.set_interval_s(msg_id, interval)

    def on_event(self, ep: VehicleEndpoint, item: tuple, t_s: float) -> list:
        """AP_AHRS::set_home ends with GCS_SEND_MESSAGE(MSG_HOME) and (MSG_ORIGIN): both go
        once to every channel."""
        if item[0] != "home":
            return []
        out = [ep.build(M.MAVLINK_MSG_ID_HOME_POSITION, t_s),
               ep.build(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, t_s)]
        return [m for m in out if m is not None]

    def periodic(self, ep: VehicleEndpoint, t_s: float) -> list:
        """The TIMESYNC request every 10 s (GCS_MAVLINK::update_receive, send_timesync)."""
        if t_s - ep.timesync_sent_s > AP_TIMESYNC_INTERVAL_S:
            ep.timesync_sent_s = t_s
            return [M.MAVLink_timesync_message(0, int(t_s * 1e9))]
        return []

    def due_message(self, ep: VehicleEndpoint, msg_id: int, t_s: float):
        return ep.build(msg_id, t_s)


def _rate_interval_s(rate: int) -> float:
    if rate == 0:
        return 0.0
    ms = 1000 // rate if rate > 0 else 60000
    return 0.0 if ms == 0 else min(ms, 60000) / 1000.0


# ----- PX4 --------------------------------------------------------------------------
#: Mavlink::configure_streams_to_default (mavlink_main.cpp), the messages vehicle_sim
#: sends; Hz
PX4_RATES: dict[str, dict[int, float]] = {
    "normal": {
        M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    },
    "onboard": {
        M.MAVLINK_MSG_ID_TIMESYNC: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
        M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    },
}
#: Mavlink::task_main: HEARTBEAT is a constant 1 Hz stream
PX4_HEARTBEAT_S = 1.0
PX4_KNOWN = frozenset({
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS,
    M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_TIMESYNC})


def _rounded(value: float) -> int | None:
    """(int)(x + 0.5f), as mavlink_receiver.cpp reads integer command parameters."""
    return int(value + 0.5) if math.isfinite(value) else None


class Px4Streams:
    """MavlinkReceiver's stream commands and the mode's default rates (module docstring)."""

    known = PX4_KNOWN
    retry_unsent = True
    statustext_needs_active = False

    def defaults(self, ep: VehicleEndpoint) -> dict[int, float]:
        rates = PX4_RATES[ep.mavlink_mode]
        out = {m: (1.0 / rates[m] if rates.get(m, 0) > 0 else 0.0) for m in sorted(self.known)}
        out[M.MAVLINK_MSG_ID_HEARTBEAT] = PX4_HEARTBEAT_S
        return out

    def initial_intervals(self, ep: VehicleEndpoint) -> dict[int, float]:
        return self.defaults(ep)

    def set_interval(self, ep: VehicleEndpoint, p: tuple[float, ...]) -> int:
        """MavlinkReceiver::set_message_interval: FAILED for HEARTBEAT, for param3, param4
        or param7 not zero, for an id without a stream; interval < 0 stops, > 0 is
        1e6 / interval Hz, 0 the mode's default (off if not in the mode's list)."""
        msg_id = _rounded(p[0])
        if msg_id is None or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return FAILED
        for k in (2, 3, 6):
            if math.isfinite(p[k]) and _rounded(p[k]) != 0:
                return FAILED
        if msg_id == 0 or msg_id not in self.known or math.isnan(p[1]):
            return FAILED
        interval_us = p[1]
        if interval_us < -0.00001:
            interval_s = 0.0
        elif interval_us > 0.00001:
            interval_s = interval_us * 1e-6 if math.isfinite(interval_us) else 0.0
        else:
            interval_s = self.defaults(ep).get(msg_id, 0.0)
        ep.set_interval_s(msg_id, interval_s)
        return ACCEPTED

    def get_interval(self, ep: VehicleEndpoint, msg_id_f: float) -> tuple[int, list, list]:
        """MavlinkReceiver::get_message_interval: MESSAGE_INTERVAL with the stream's
        interval, -1 without one; the command is ACCEPTED."""
        msg_id = _rounded(msg_id_f)
        if msg_id is None or not 0 <= msg_id < 65536:
            return ACCEPTED, [], [M.MAVLink_message_interval_message(0, -1)]
        s = ep.intervals_s.get(msg_id, 0.0)
        us = int(round(s * 1e6)) if s > 0 else -1
        return ACCEPTED, [], [M.MAVLink_message_interval_message(msg_id, us)]

    def request_message(self, ep: VehicleEndpoint, p: tuple[float, ...],
                        t_s: float) -> tuple[int, list, list]:
        """MavlinkReceiver::handle_request_message_command: ACCEPTED with the message, or
        DENIED when the stream cannot send it now (HOME_POSITION before home, no origin)
        or there is no such stream."""
        if not math.isfinite(p[0]):
            return DENIED, [], []
        msg_id = int(round(p[0]))
        if msg_id == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self.get_interval(ep, p[1])
        if msg_id not in self.known:
            return DENIED, [], []
        msg = ep.build(msg_id, t_s)
        if msg is None:
            return DENIED, [], []
        if msg_id == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            ep.origin_sent = True
        return ACCEPTED, [], [msg]

    def request_data_stream(self, ep: VehicleEndpoint, msg) -> None:
        """PX4's receiver has no REQUEST_DATA_STREAM handler: ignored."""

    def on_event(self, ep: VehicleEndpoint, item: tuple, t_s: float) -> list:
        return []

    def periodic(self, ep: VehicleEndpoint, t_s: float) -> list:
        return []

    def due_message(self, ep: VehicleEndpoint, msg_id: int, t_s: float):
        """streams/GPS_GLOBAL_ORIGIN.hpp send(): only when the origin changed since this
        channel last sent it (the first time included)."""
        if msg_id == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            if ep.origin_sent:
                return SKIP
            msg = ep.build(msg_id, t_s)
            ep.origin_sent = msg is not None
            return msg
        if msg_id == M.MAVLINK_MSG_ID_TIMESYNC:
            return M.MAVLink_timesync_message(0, int(t_s * 1e9))
        return ep.build(msg_id, t_s)


def policy_for(profile_name: str):
    return ArduPilotStreams() if profile_name == "ardupilot" else Px4Streams()


assert (AP_KNOWN | PX4_KNOWN) - {M.MAVLINK_MSG_ID_TIMESYNC} <= telemetry.PRODUCED
