"""Shared helpers for vehicle_sim tests: a pymavlink (mavutil) client of one sim port."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


class Client:
    """A ground station made of pymavlink's mavutil, talking to one sim port."""

    def __init__(self, port: int, *, sysid: int = 255, compid: int = 190) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                            source_component=compid)
        self.hello()

    def hello(self) -> None:
        self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, mtype, timeout: float = 3.0, cond=None):
        """The next message of this type (and condition), or fail after ``timeout`` wall s."""
        import select

        deadline_polls = int(timeout / 0.05)
        for _ in range(deadline_polls):
            msg = self.m.recv_match(type=mtype, blocking=False)
            while msg is not None:
                if cond is None or cond(msg):
                    return msg
                msg = self.m.recv_match(type=mtype, blocking=False)
            select.select([self.m.port], [], [], 0.05)
        raise AssertionError(f"no {mtype} within {timeout} s")

    def drain(self) -> None:
        while self.m.recv_match(blocking=False) is not None:
            pass

    def command(self, cmd: int, *params: float, target: int = 1, comp: int = 1,
                confirmation: int = 0, timeout: float = 3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(target, comp, cmd, confirmation, *p)
        return self.recv("COMMAND_ACK", timeout, cond=lambda a: a.command == cmd)

    def heartbeat_of(self, sysid: int = 1, timeout: float = 3.0):
        return self.recv("HEARTBEAT", timeout,
                         cond=lambda h: h.get_srcSystem() == sysid and h.get_srcComponent() == 1)

    def close(self) -> None:
        self.m.close()
