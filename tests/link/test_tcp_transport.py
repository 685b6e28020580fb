"""The TCP client transport against a real asyncio TCP server on 127.0.0.1 that speaks
MAVLink (pymavlink): messages both ways through ``MavConnection("tcp:...")``, reconnection
after the server drops the client, connection retries on the injected clock while the
server is not up yet, sends while disconnected dropped and counted, malformed bytes
counted and skipped."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable

from link_helpers import settle

from gcs.clock import ManualClock
from gcs.link.codec import Codec, M
from gcs.link.connection import MavConnection
from gcs.link.transport import TcpTransport, parse_tcp

HEARTBEAT = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        0, 0, M.MAV_STATE_STANDBY, 3)
ARM = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                     0, 0)
WAIT_S = 5.0  # wall seconds any one condition may take on a loaded machine


async def until(pred: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
    """Poll ``pred`` until it holds; AssertionError after ``timeout_s`` wall seconds."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while not pred():
        if loop.time() > end:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        await asyncio.sleep(0.01)


class MavServer:
    """A TCP server (a SITL or a telemetry bridge) that decodes what its clients send."""

    def __init__(self) -> None:
        self.writers: list[asyncio.StreamWriter] = []
        self.received: list[M.MAVLink_message] = []
        self.server: asyncio.Server | None = None
        self.vehicle = Codec(sysid=1, compid=1)

    async def start(self, port: int = 0) -> int:
        self.server = await asyncio.start_server(self._client, "127.0.0.1", port)
        return self.server.sockets[0].getsockname()[1]

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.writers.append(writer)
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        while data := await reader.read(4096):
            self.received += [m for m in parser.parse_buffer(data) or []
                              if not isinstance(m, M.MAVLink_bad_data)]

    def send(self, data: bytes) -> None:
        self.writers[-1].write(data)

    def frame(self, msg) -> bytes:
        return self.vehicle.encode(msg)

    async def close(self) -> None:
        for w in self.writers:
            w.close()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tcp_connection_strings():
    assert parse_tcp("tcp:127.0.0.1:5760") == parse_tcp("tcpout:127.0.0.1:5760")
    assert str(parse_tcp("tcp:sitl:5770")) == "tcp:sitl:5770"
    assert parse_tcp("udpin:0.0.0.0:14550") is None and parse_tcp("/dev/ttyUSB0") is None


def test_messages_flow_both_ways_over_tcp():
    async def main():
        server = MavServer()
        port = await server.start()
        conn = await MavConnection(f"tcp:127.0.0.1:{port}").open()
        got: list = []
        conn.register(1, got.append)
        try:
            assert isinstance(conn.transport, TcpTransport)
            await asyncio.wait_for(conn.transport.connected.wait(), WAIT_S)
            await until(lambda: server.writers, "the server sees the client")
            server.send(server.frame(HEARTBEAT) + server.frame(HEARTBEAT))
            await until(lambda: len(got) == 2, "two heartbeats at the ground")
            assert got[0].get_type() == "HEARTBEAT" and got[0].autopilot == 3
            assert conn.send(Codec().encode(ARM))
            await until(lambda: server.received, "the command at the server")
            (cmd,) = server.received
            assert cmd.command == M.MAV_CMD_COMPONENT_ARM_DISARM and cmd.param1 == 1.0
            assert cmd.get_srcSystem() == 255 and conn.transport.errors == 0
        finally:
            conn.close()
            await server.close()

    asyncio.run(main())


def test_the_client_connects_again_when_the_server_drops_it():
    async def main():
        server = MavServer()
        port = await server.start()
        conn = await MavConnection(f"tcp:127.0.0.1:{port}").open()
        got: list = []
        conn.register(1, got.append)
        t = conn.transport
        try:
            await until(lambda: server.writers, "first connection")
            server.send(server.frame(HEARTBEAT))
            await until(lambda: len(got) == 1, "a heartbeat")
            server.send(server.frame(HEARTBEAT)[:9])  # cut off mid-frame by the drop
            server.writers[0].close()
            await until(lambda: t.disconnects == 1, "the drop noticed")
            assert not t.connected.is_set()
            t.send(b"lost")  # while reconnecting: dropped and counted, no exception
            assert t.send_dropped == 1
            await until(lambda: len(server.writers) == 2, "second connection")
            assert t.connects == 2
            for _ in range(3):
                server.send(server.frame(HEARTBEAT))
            # the cut-off frame is malformed and skipped; what follows it arrives
            await until(lambda: len(got) >= 3, "heartbeats on the new connection")
            conn.send(Codec().encode(ARM))
            await until(lambda: server.received, "a command on the new connection")
        finally:
            conn.close()
            await server.close()

    asyncio.run(main())


def test_connection_attempts_repeat_on_the_injected_clock_until_the_server_is_up():
    async def main():
        clock = ManualClock()
        port = free_tcp_port()  # nobody listens yet: connections are refused
        got: list[bytes] = []
        t = await TcpTransport(parse_tcp(f"tcp:127.0.0.1:{port}"), got.append, clock=clock,
                               retry_s=0.5).open()
        server = MavServer()
        try:
            await until(lambda: t.connect_failures == 1, "the first attempt refused")
            assert t.last_error and not t.connected.is_set()
            t.send(b"x")
            assert t.send_dropped == 1 and t.errors == 2
            await server.start(port)
            await settle(50)
            assert t.connects == 0  # the next attempt waits for the clock, not the loop
            clock.advance(0.5)
            await asyncio.wait_for(t.connected.wait(), WAIT_S)
            assert t.connects == 1 and t.connect_failures == 1
            await until(lambda: server.writers, "the server sees the client")
            server.send(server.frame(HEARTBEAT))
            await until(lambda: got, "bytes from the server")
        finally:
            t.close()
            await server.close()

    asyncio.run(main())


def test_malformed_bytes_from_a_tcp_server_are_counted_and_skipped():
    async def main():
        server = MavServer()
        port = await server.start()
        conn = await MavConnection(f"tcp:127.0.0.1:{port}").open()
        got: list = []
        conn.register(1, got.append)
        try:
            await until(lambda: server.writers, "connected")
            good = server.frame(HEARTBEAT)
            bad_crc = bytearray(server.frame(HEARTBEAT))
            bad_crc[-1] ^= 0xFF
            server.send(good + bytes(bad_crc) + b"\xff" * 40 + good)
            await until(lambda: len(got) == 2, "both good heartbeats")
            assert conn.counters.malformed == 2 and conn.counters.handler_errors == 0
            # junk with a false start marker: pymavlink's parser takes the bytes after it
            # for that frame, so the next frame may go with it; later ones arrive
            server.send(b"\x00junk\xfd\x01" + good * 4)
            await until(lambda: len(got) >= 4, "heartbeats after the junk")
            assert conn.counters.malformed >= 3
        finally:
            conn.close()
            await server.close()

    asyncio.run(main())
