"""A ground on ``tcp:`` flying commands and parameters with a real ``python -m vehicle_sim``
(which speaks UDP only) through a small TCP-to-UDP bridge, as mavlink-router or a
telemetry bridge would sit between them: frames are cut out of the TCP stream and sent
one per datagram, datagrams are written to the stream."""

from __future__ import annotations

import asyncio

from test_params import ParamLink, start_sim
from test_tcp_transport import until

from gcs.clock import WallClock
from gcs.link.codec import M
from gcs.link.connection import MavConnection


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer

    def datagram_received(self, data: bytes, addr) -> None:
        self.writer.write(data)


class TcpToUdpBridge:
    def __init__(self, udp_port: int) -> None:
        self.udp_port = udp_port
        self.server: asyncio.Server | None = None
        self.frames_to_udp = 0

    async def start(self) -> int:
        self.server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        return self.server.sockets[0].getsockname()[1]

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        loop = asyncio.get_running_loop()
        udp, _ = await loop.create_datagram_endpoint(
            lambda: _Udp(writer), remote_addr=("127.0.0.1", self.udp_port))
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        try:
            while data := await reader.read(4096):
                for msg in parser.parse_buffer(data) or []:
                    if not isinstance(msg, M.MAVLink_bad_data):
                        udp.sendto(bytes(msg.get_msgbuf()))
                        self.frames_to_udp += 1
        finally:
            udp.close()

    async def close(self) -> None:
        assert self.server is not None
        self.server.close()
        await self.server.wait_closed()


def test_commands_and_parameters_over_tcp_with_a_real_vehicle_sim():
    sim = start_sim("px4")
    port = next(sim)

    async def main():
        bridge = TcpToUdpBridge(port)
        conn = await MavConnection(f"tcp:127.0.0.1:{await bridge.start()}").open()
        link = ParamLink(conn=conn, sysid=1, clock=WallClock())
        beat = asyncio.ensure_future(link.heartbeat_loop())
        try:
            state = await link.wait_for("heartbeat", lambda s: s.heartbeat_t_s is not None, 20.0)
            assert state.autopilot == M.MAV_AUTOPILOT_PX4
            await link.command(M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
            assert await link.params.set_param("NAV_DLL_ACT", 1) == 1.0
            await until(lambda: link.state.pos_ned_m is not None, "telemetry over TCP")
            t = conn.transport
            assert conn.counters.malformed == 0 and t.connects == 1 and t.disconnects == 0
            assert t.send_dropped <= 1  # the first GCS heartbeat, if sent before connecting
            assert link.commands.retries == 0 and bridge.frames_to_udp > 0
        finally:
            beat.cancel()
            link.close()
            conn.close()
            await bridge.close()

    try:
        asyncio.run(main())
    finally:
        next(sim, None)  # stops the simulator
