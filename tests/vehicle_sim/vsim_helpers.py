"""Shared helpers for vehicle_sim tests: a pymavlink (mavutil) client of one sim port."""

from __future__ import annotations

import collections
import os

os.environ.setdefault("MAVLINK20", "1")  # also set in tests/conftest.py, for mavutil

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402  (MAVLink 2, always)


class Client:
    """A ground station made of pymavlink's mavutil, talking to one sim port."""

    def __init__(self, port: int, *, sysid: int = 255, compid: int = 190, listen: bool = False,
                 hello: bool = True) -> None:
        """``listen``: bind 127.0.0.1:``port`` (the vehicle sends to it with udpout) instead
        of sending to it; ``hello``: send a GCS HEARTBEAT at once."""
        mode = "udpin" if listen else "udpout"
        self.m = mavutil.mavlink_connection(f"{mode}:127.0.0.1:{port}", source_system=sysid,
                                            source_component=compid)
        self.box: dict[str, collections.deque] = {}
        if hello:
            self.hello()

    def hello(self) -> None:
        self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, mtype, timeout: float = 3.0, cond=None, *, fresh: bool = False):
        """The first message of this type (and condition), buffered or new, within
        ``timeout`` wall seconds. Messages of other types stay buffered. ``fresh``: skip
        the ones already received (state reports from before the caller's last action)."""
        import select

        from vehicle_sim.clock import wall_seconds

        if fresh:
            self._pump()
            self.box.pop(mtype, None)
        end = wall_seconds() + timeout
        while True:
            box = self.box.setdefault(mtype, collections.deque(maxlen=2000))
            while box:
                msg = box.popleft()
                if cond is None or cond(msg):
                    return msg
            left = end - wall_seconds()
            if left <= 0:
                raise AssertionError(f"no {mtype} within {timeout} s")
            select.select([self.m.port], [], [], min(left, 0.05))
            self._pump()

    def _pump(self) -> None:
        while (msg := self.m.recv_msg()) is not None:
            if msg.get_type() != "BAD_DATA":
                self.box.setdefault(msg.get_type(), collections.deque(maxlen=2000)).append(msg)

    def connect(self, sysid: int = 1, timeout: float = 15.0):
        """Say hello until the vehicle answers (for a simulator still starting up)."""
        from vehicle_sim.clock import wall_seconds

        end = wall_seconds() + timeout
        while wall_seconds() < end:
            self.hello()
            try:
                return self.heartbeat_of(sysid, timeout=0.3)
            except AssertionError:
                continue
        raise AssertionError(f"system {sysid} did not answer within {timeout} s")

    def collect(self, wall_s: float) -> list:
        """Every message received in the next ``wall_s`` wall seconds, in order (the
        buffered ones are dropped first)."""
        import select

        from vehicle_sim.clock import wall_seconds

        self.drain()
        out = []
        end = wall_seconds() + wall_s
        while (left := end - wall_seconds()) > 0:
            select.select([self.m.port], [], [], min(left, 0.05))
            while (msg := self.m.recv_msg()) is not None:
                if msg.get_type() != "BAD_DATA":
                    out.append(msg)
        return out

    def drain(self) -> None:
        self._pump()
        self.box.clear()

    def command(self, cmd: int, *params: float, target: int = 1, comp: int = 1,
                confirmation: int = 0, timeout: float = 3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(target, comp, cmd, confirmation, *p)
        return self.recv("COMMAND_ACK", timeout, cond=lambda a: a.command == cmd)

    def heartbeat_of(self, sysid: int = 1, timeout: float = 3.0, *, fresh: bool = True):
        return self.recv("HEARTBEAT", timeout, fresh=fresh,
                         cond=lambda h: h.get_srcSystem() == sysid and h.get_srcComponent() == 1)

    def close(self) -> None:
        self.m.close()


#: the estimator ready at boot: for tests whose subject is not the boot sequence (the
#: defaults are the delays measured on SITL, see the profiles)
READY = {"VSIM_EKF_ORIG_S": 0.0, "VSIM_HOME_S": 0.0, "VSIM_EKF_GPS_S": 0.0,
         "VSIM_PREARM_S": 0.0}
READY_ARGS = tuple(a for k, v in READY.items() for a in ("--param", f"{k}={v}"))
#: what a ground station asks for (SET_MESSAGE_INTERVAL), in Hz
GCS_RATES = {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
             M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0, M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
             M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0, M.MAVLINK_MSG_ID_HOME_POSITION: 1.0}


def request_rates(c: Client, rates: dict[int, float] | None = None, target: int = 1) -> None:
    """SET_MESSAGE_INTERVAL for each message, each ACCEPTED."""
    for msg_id, hz in (rates or GCS_RATES).items():
        ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, target=target)
        assert ack.result == M.MAV_RESULT_ACCEPTED, (msg_id, ack.result)


def request_ap_streams(c: Client, hz: int = 10, target: int = 1) -> None:
    """REQUEST_DATA_STREAM(MAV_DATA_STREAM_ALL) at ``hz``, as MAVProxy and Mission Planner
    do on an ArduPilot link (no ACK: GCS_Param.cpp handle_request_data_stream)."""
    c.m.mav.request_data_stream_send(target, 1, M.MAV_DATA_STREAM_ALL, hz, 1)


PX4_LOITER = 4 << 16 | 3 << 24
PX4_RTL = 4 << 16 | 5 << 24
PX4_LAND = 4 << 16 | 6 << 24
PX4_OFFBOARD = 6 << 16
POS_ONLY = 0b110111111000  # position, no velocity/acceleration/yaw rate


def wait_for(c: Client, predicate, what: str, timeout: float = 5.0, mtype="HEARTBEAT"):
    """The first message of ``mtype`` from system 1 for which ``predicate`` holds."""
    return c.recv(mtype, timeout, cond=lambda m: m.get_srcComponent() == 1 and predicate(m),
                  fresh=True)


def send_position(c: Client, x: float, y: float, z: float, mask: int = POS_ONLY,
                  target: int = 1) -> None:
    c.m.mav.set_position_target_local_ned_send(0, target, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                               x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)


def stream_for(c: Client, wall_s: float, hz: float, send) -> None:
    """Call ``send()`` at ``hz`` (wall) for ``wall_s`` seconds, reading as it goes."""
    import select

    from vehicle_sim.clock import wall_seconds

    end = wall_seconds() + wall_s
    nxt = wall_seconds()
    while wall_seconds() < end:
        send()
        nxt += 1.0 / hz
        while (left := nxt - wall_seconds()) > 0:
            select.select([c.m.port], [], [], left)
            c._pump()


def latest_time_ms(c: Client) -> int:
    return c.recv("LOCAL_POSITION_NED", fresh=True).time_boot_ms


def arm_and_takeoff_px4(c: Client, alt_m: float = 2.5) -> None:
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                    488.0 + alt_m)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    wait_for(c, lambda h: h.custom_mode == PX4_LOITER and h.base_mode & 128, "loiter", 8.0)


class Timeline:
    """A client's messages in arrival order, each with the simulated time of the last
    timestamped message before it (for the ones without a timestamp)."""

    STAMPED = ("SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")

    def __init__(self, c: Client) -> None:
        self.c = c
        self.t_ms = 0

    def take(self, mtype: str, timeout: float = 3.0, cond=None):
        """The next ``mtype`` (and ``cond``) to arrive, and the simulated time then; the
        other messages stay buffered in the client."""
        import select

        from vehicle_sim.clock import wall_seconds

        end = wall_seconds() + timeout
        while wall_seconds() < end:
            select.select([self.c.m.port], [], [], 0.05)
            while (msg := self.c.m.recv_msg()) is not None:
                name = msg.get_type()
                if name in self.STAMPED:
                    self.t_ms = max(self.t_ms, msg.time_boot_ms)
                if name == mtype and (cond is None or cond(msg)):
                    return msg, self.t_ms
                self.c.box.setdefault(name, collections.deque(maxlen=2000)).append(msg)
        raise AssertionError(f"no {mtype} within {timeout} s")

    def record(self, wall_s: float) -> list[tuple[int, object]]:
        """Every message of the next ``wall_s`` wall seconds with its simulated time."""
        import select

        from vehicle_sim.clock import wall_seconds

        out = []
        end = wall_seconds() + wall_s
        while (left := end - wall_seconds()) > 0:
            select.select([self.c.m.port], [], [], min(left, 0.05))
            while (msg := self.c.m.recv_msg()) is not None:
                if msg.get_type() in self.STAMPED:
                    self.t_ms = max(self.t_ms, msg.time_boot_ms)
                if msg.get_type() != "BAD_DATA":
                    out.append((self.t_ms, msg))
        return out


def free_udp_ports(n: int) -> int:
    """A port P with P..P+n-1 free on 127.0.0.1 (checked by binding them)."""
    import socket

    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + n > 65535:
            continue
        socks = []
        try:
            for k in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free UDP ports")


def sim_process(*args: str):
    """Start ``python -m vehicle_sim ARGS`` from this worktree; returns the Popen."""
    import subprocess
    import sys
    from pathlib import Path

    import vehicle_sim

    root = str(Path(vehicle_sim.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "vehicle_sim", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def detector_process(*args: str):
    """Start ``python -m vehicle_sim detector ARGS`` from this worktree; returns the Popen."""
    return sim_process("detector", *args)


def stop_process(proc, timeout: float = 10.0) -> tuple[int, str, str]:
    """SIGTERM, then the exit code and the output (killed if it does not stop)."""
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err
