"""Byte transports under a link: asyncio UDP, and pymavlink's other connection strings.

``udpin:HOST:PORT`` listens (``udp:`` is the same; port 0 picks a free port) and answers
every peer that has sent it data, the most recent ``MAX_PEERS`` kept; ``udpout:HOST:PORT``
sends there from an ephemeral port and reads the replies. Anything else (a serial
device such as ``/dev/ttyUSB0,57600``) is opened with ``pymavlink.mavutil`` and read on
a thread; its bytes are a stream, not datagrams.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

MAX_PEERS = 8
RCVBUF_BYTES = 1 << 20
Addr = tuple[str, int]
Receive = Callable[[bytes], None]


class ConnectionStringError(ValueError):
    """A connection string that cannot be used; the text says what was expected."""


@dataclass(frozen=True, kw_only=True)
class UdpSpec:
    mode: str  # "udpin" or "udpout"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


def parse_udp(text: str) -> UdpSpec | None:
    """``udpin:HOST:PORT`` / ``udp:HOST:PORT`` / ``udpout:HOST:PORT``; None if not UDP."""
    head = text.split(":", 1)[0]
    if head not in ("udpin", "udp", "udpout"):
        return None
    parts = text.split(":")
    if len(parts) != 3:
        raise ConnectionStringError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    mode = "udpout" if head == "udpout" else "udpin"
    host = parts[1] or ("0.0.0.0" if mode == "udpin" else "")
    try:
        port = int(parts[2])
    except ValueError:
        raise ConnectionStringError(f"expected a port number in {text!r}") from None
    if not host or not 0 <= port <= 65535 or (mode == "udpout" and port == 0):
        raise ConnectionStringError(f"expected a host and a port 1..65535 in {text!r}")
    return UdpSpec(mode=mode, host=host, port=port)


class UdpTransport:
    """A non-blocking UDP socket read straight from the event loop's selector.

    asyncio's datagram transport reads one datagram per readiness event, so a loop
    iteration that takes longer than a vehicle's datagram interval falls behind: at
    speed-up 20 a vehicle sends ~800 datagrams a wall second, the ground's iterations
    took over 1.25 ms, and telemetry queued up in the kernel by as much as 5 s of mission
    time, enough to look like a lost link. Here every readiness event drains up to
    ``MAX_READS`` datagrams. Sends go straight to the socket; one the kernel cannot take
    (a full send buffer) is dropped and counted in ``errors``, as UDP would lose it.
    """

    datagrams = True
    MAX_READS = 256

    def __init__(self, spec: UdpSpec, receive: Receive) -> None:
        self.spec = spec
        self._receive = receive
        self.peers: OrderedDict[Addr, None] = OrderedDict()
        self._sock: socket.socket | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.errors = 0

    async def open(self) -> UdpTransport:
        loop = asyncio.get_running_loop()
        infos = await loop.getaddrinfo(self.spec.host, self.spec.port, type=socket.SOCK_DGRAM)
        infos.sort(key=lambda i: i[0] != socket.AF_INET)  # 127.0.0.1 before ::1
        family, kind, proto, _, addr = infos[0]
        sock = socket.socket(family, kind, proto)
        try:
            sock.setblocking(False)
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
            if self.spec.mode == "udpin":
                sock.bind(addr)
            else:
                sock.connect(addr)
        except OSError:
            sock.close()
            raise
        self._sock, self._loop = sock, loop
        loop.add_reader(sock.fileno(), self._readable)
        return self

    @property
    def bound(self) -> Addr:
        assert self._sock is not None
        host, port = self._sock.getsockname()[:2]
        return host, port

    def _readable(self) -> None:
        sock = self._sock
        for _ in range(self.MAX_READS):
            if sock is None or sock is not self._sock:  # closed by a receiver
                return
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from an earlier send, and the like
                self.errors += 1
                continue
            if self.spec.mode == "udpin":
                self.peers[addr] = None
                self.peers.move_to_end(addr)
                while len(self.peers) > MAX_PEERS:
                    self.peers.popitem(last=False)
            self._receive(data)

    def send(self, data: bytes) -> None:
        sock = self._sock
        if sock is None:
            return
        try:
            if self.spec.mode == "udpout":
                sock.send(data)
                return
            for addr in self.peers:
                sock.sendto(data, addr)
        except OSError:  # a full buffer (BlockingIOError), port unreachable, ...
            self.errors += 1

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            if self._loop is not None and not self._loop.is_closed():
                with contextlib.suppress(Exception):
                    self._loop.remove_reader(sock.fileno())
            sock.close()


class PymavlinkTransport:
    """Any other pymavlink connection string (serial radios), read on a daemon thread."""

    datagrams = False

    def __init__(self, text: str, receive: Receive) -> None:
        self.text = text
        self._receive = receive
        self._conn = None
        self._stop = threading.Event()
        self.errors = 0

    async def open(self) -> PymavlinkTransport:
        from pymavlink import mavutil

        loop = asyncio.get_running_loop()
        try:
            self._conn = mavutil.mavlink_connection(self.text, autoreconnect=True)
        except Exception as e:  # noqa: BLE001 - reported as a bad connection string
            raise ConnectionStringError(f"cannot open {self.text!r}: {e}") from None

        def reader() -> None:
            while not self._stop.is_set():
                try:
                    data = self._conn.recv(4096)
                except Exception:  # noqa: BLE001 - a flaky radio must not kill the GCS
                    self.errors += 1
                    continue
                if data:
                    loop.call_soon_threadsafe(self._receive, bytes(data))

        threading.Thread(target=reader, name=f"link {self.text}", daemon=True).start()
        return self

    def send(self, data: bytes) -> None:
        if self._conn is not None:
            try:
                self._conn.write(data)
            except Exception:  # noqa: BLE001
                self.errors += 1

    def close(self) -> None:
        self._stop.set()
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()


async def open_transport(text: str, receive: Receive) -> UdpTransport | PymavlinkTransport:
    spec = parse_udp(text)
    if spec is not None:
        return await UdpTransport(spec, receive).open()
    return await PymavlinkTransport(text, receive).open()
