"""The telemetry the ground asks every vehicle for.

Autopilots do not stream by default what a ground station needs:

- ArduCopter's stream rates are 0 on every link (ArduPilot/ardupilot
  libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp, the ``APM_BUILD_COPTER_OR_HELI``
  defaults), and EXTENDED_SYS_STATE, HOME_POSITION and GPS_GLOBAL_ORIGIN belong to no
  stream group;
- PX4 on a Normal link sends LOCAL_POSITION_NED at 1 Hz (PX4/PX4-Autopilot
  src/modules/mavlink/mavlink_main.cpp, ``Mavlink::configure_streams_to_default``) and
  GPS_GLOBAL_ORIGIN only when the origin changes (streams/GPS_GLOBAL_ORIGIN.hpp).

So the ground requests each message it reads with MAV_CMD_SET_MESSAGE_INTERVAL, which
both firmwares apply to the link the command came in on (ArduPilot GCS_Common.cpp
``GCS_MAVLINK::set_message_interval``, PX4 mavlink_receiver.cpp
``MavlinkReceiver::set_message_interval``). Intervals are vehicle time: under SITL's
speed-up that is mission time too. A refused request is reported, not fatal: the
preflight waits that follow say what is still missing.

The messages in :data:`UNREAD` are switched off the same way (interval -1, "stop
sending" in both handlers): PX4 streams them unasked (half of what its Normal link
sends: ATTITUDE alone is 15 Hz) and the ground reads none of them, so they would cost
radio bandwidth and the ground's decoding for nothing. A vehicle that will not stop
one is noted in ``link.streams_off`` and otherwise ignored; the autopilot's own log
keeps its attitude.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from gcs.link.codec import M
from gcs.link.commands import RESULT_NAMES, CommandRejected, CommandTimeout

if TYPE_CHECKING:
    from gcs.link.vehicle import VehicleLink

log = logging.getLogger("gcs.link")

#: message id -> requested rate (Hz of vehicle time)
REQUESTED_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.2,
}

#: streamed unasked by PX4's Normal link (mavlink_main.cpp configure_streams_to_default)
#: and never read by the ground: switched off
UNREAD: tuple[int, ...] = (
    M.MAVLINK_MSG_ID_ATTITUDE,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    M.MAVLINK_MSG_ID_GPS_RAW_INT,
    M.MAVLINK_MSG_ID_VFR_HUD,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
    M.MAVLINK_MSG_ID_ALTITUDE,
    M.MAVLINK_MSG_ID_BATTERY_STATUS,
)
#: SET_MESSAGE_INTERVAL's "stop sending"
STOP_US = -1.0


def message_name(msg_id: int) -> str:
    cls = M.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else str(msg_id)


async def _set_interval(link: VehicleLink, msg_id: int, interval_us: float,
                        attempts: int) -> str:
    """SET_MESSAGE_INTERVAL for one message; the answer's name (``ACCEPTED``, ``DENIED``,
    ..., or ``NO_ANSWER``)."""
    try:
        await link.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us),
                           timeout_s=1.0, attempts=attempts)
        return "ACCEPTED"
    except CommandRejected as e:
        return RESULT_NAMES.get(e.result, str(e.result))
    except CommandTimeout:
        return "NO_ANSWER"


async def request_streams(link: VehicleLink,
                          rates_hz: dict[int, float] | None = None) -> dict[str, str]:
    """Ask for every stream; returns message name -> result name (``ACCEPTED``,
    ``DENIED``, ..., or ``NO_ANSWER``), also kept in ``link.stream_results``. Then switch
    off the :data:`UNREAD` ones (answers in ``link.streams_off``)."""
    out: dict[str, str] = {}
    for msg_id, hz in (rates_hz or REQUESTED_HZ).items():
        name = message_name(msg_id)
        out[name] = await _set_interval(link, msg_id, 1e6 / hz, attempts=3)
        if out[name] != "ACCEPTED":
            log.warning("vehicle %d: %s at %g Hz: %s", link.sysid, name, hz, out[name])
    link.stream_results.update(out)
    for msg_id in UNREAD:
        link.streams_off[message_name(msg_id)] = await _set_interval(link, msg_id, STOP_US,
                                                                     attempts=2)
    return out
