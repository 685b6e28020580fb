"""gcs.link.transport.UdpTransport on real loopback sockets: one readiness event drains
the socket (a vehicle at speed-up 20 sends ~800 datagrams a wall second, more than one
per loop iteration), peers are answered, and a closed port does not break the link."""

from __future__ import annotations

import asyncio
import socket

from gcs.link.transport import UdpTransport, parse_udp


def _loop_turns(n: int):
    async def turns():
        for _ in range(n):
            await asyncio.sleep(0)
    return turns()


def test_a_burst_queued_while_the_loop_was_busy_is_read_in_one_turn():
    async def main():
        got: list[bytes] = []
        t = await UdpTransport(parse_udp("udpin:127.0.0.1:0"), got.append).open()
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for k in range(200):  # queued in the kernel while nothing reads
                tx.sendto(b"frame %d" % k, t.bound)
            await _loop_turns(2)  # two loop iterations, so one readiness event
            # asyncio's own datagram transport reads one datagram per readiness event
            assert len(got) == 200
            assert got[0] == b"frame 0" and got[-1] == b"frame 199"
            # and it answers the peer it heard
            tx.settimeout(1.0)
            t.send(b"reply")
            assert tx.recvfrom(100)[0] == b"reply"
        finally:
            tx.close()
            t.close()
    asyncio.run(main())


def test_udpout_to_a_closed_port_counts_errors_and_keeps_working():
    async def main():
        closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
        closed.close()  # nobody listens there: ICMP port unreachable comes back
        got: list[bytes] = []
        t = await UdpTransport(parse_udp(f"udpout:127.0.0.1:{port}"), got.append).open()
        try:
            for _ in range(5):
                t.send(b"x")
                await asyncio.sleep(0.01)
            assert t.errors >= 1
            # a listener appears on that port: the same transport reaches it
            rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            rx.bind(("127.0.0.1", port))
            rx.settimeout(1.0)
            t.send(b"hello")
            data, addr = rx.recvfrom(100)
            assert data == b"hello"
            rx.sendto(b"back", addr)
            await asyncio.sleep(0.05)
            assert got == [b"back"]
            rx.close()
        finally:
            t.close()
    asyncio.run(main())
