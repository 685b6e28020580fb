"""A small fake autopilot for signing provisioning tests: a real UDP socket on 127.0.0.1,
MAVLink 2 with pymavlink's own signing (``MAVLink.signing``), run on a thread.

It behaves as ArduPilot's ``handle_setup_signing`` does: SETUP_SIGNING while armed is
refused with a STATUSTEXT; otherwise the key and initial timestamp are taken at once, all
its frames are signed from then on, and unsigned frames are dropped except RADIO_STATUS.
No ACK is sent for SETUP_SIGNING. With ``takes_key=False`` it ignores SETUP_SIGNING (an
autopilot without signing). It answers MAV_CMD_REQUEST_MESSAGE with a COMMAND_ACK and
sends a HEARTBEAT every ``HEARTBEAT_S`` to the last address it heard from.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

HEARTBEAT_S = 0.1
ARMED_TEXT = "ERROR: Won't setup signing when armed"


@dataclass
class Received:
    type: str
    signed: bool
    msg: M.MAVLink_message


class _Writer:
    def __init__(self, vehicle: FakeSigningVehicle) -> None:
        self.vehicle = vehicle

    def write(self, buf: bytes) -> None:
        if self.vehicle.peer is not None:
            self.vehicle.sock.sendto(bytes(buf), self.vehicle.peer)


class FakeSigningVehicle:
    def __init__(self, *, autopilot: int = M.MAV_AUTOPILOT_ARDUPILOTMEGA, armed: bool = False,
                 takes_key: bool = True, refuses_as_armed: bool = False,
                 sysid: int = 1) -> None:
        self.autopilot, self.armed, self.takes_key = autopilot, armed, takes_key
        #: the heartbeat says disarmed, but SETUP_SIGNING is refused as if armed (a race)
        self.refuses_as_armed = refuses_as_armed
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self.mav = M.MAVLink(_Writer(self), srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.received: list[Received] = []
        #: frames dropped by pymavlink's signature check
        self.rejected = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake vehicle", daemon=True)

    def __enter__(self) -> FakeSigningVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()

    @property
    def signing(self) -> bool:
        return self.mav.signing.sign_outgoing

    def of_type(self, kind: str) -> list[Received]:
        return [r for r in self.received if r.type == kind]

    # ----- the thread ---------------------------------------------------------------
    def _run(self) -> None:
        next_beat = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                self._heartbeat()
                next_beat = now + HEARTBEAT_S
            ready, _, _ = select.select([self.sock], [], [], min(next_beat - now, 0.02))
            if ready:
                data, self.peer = self.sock.recvfrom(65536)
                for msg in self.mav.parse_buffer(data) or []:
                    self._handle(msg)

    def _heartbeat(self) -> None:
        mode = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            mode |= M.MAV_MODE_FLAG_SAFETY_ARMED
        self.mav.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, self.autopilot, mode,
                                                  0, M.MAV_STATE_STANDBY, 3))

    def _handle(self, msg: M.MAVLink_message) -> None:
        if isinstance(msg, M.MAVLink_bad_data):
            self.rejected += "signature" in str(getattr(msg, "reason", ""))
            return
        kind = msg.get_type()
        self.received.append(Received(kind, bool(msg.get_signed()), msg))
        if kind == "SETUP_SIGNING" and msg.target_system == self.mav.srcSystem:
            self._setup_signing(msg)
        elif kind == "COMMAND_LONG" and msg.command == M.MAV_CMD_REQUEST_MESSAGE:
            self.mav.send(M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_ACCEPTED, 0,
                                                        0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()))

    def _setup_signing(self, msg: M.MAVLink_message) -> None:
        if self.armed or self.refuses_as_armed:
            self.mav.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_ERROR,
                                                       ARMED_TEXT.encode()))
            return
        if not self.takes_key:
            return
        key = bytes(msg.secret_key)
        s = self.mav.signing
        if not any(key) and msg.initial_timestamp == 0:  # all zero: signing off
            s.secret_key, s.sign_outgoing, s.allow_unsigned_callback = None, False, None
            return
        s.secret_key, s.timestamp, s.link_id = key, msg.initial_timestamp, 0
        s.sign_outgoing = True
        s.allow_unsigned_callback = lambda mav, msg_id: msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS
