"""Byte transports under a link: asyncio UDP and TCP, and pymavlink for serial devices.

``udpin:HOST:PORT`` listens (``udp:`` is the same; port 0 picks a free port) and answers
every peer that has sent it data, the most recent ``MAX_PEERS`` kept; ``udpout:HOST:PORT``
sends there from an ephemeral port and reads the replies. ``tcp:HOST:PORT`` (or
``tcpout:``) is a TCP client of a server such as ArduPilot SITL (SERIAL0 on 5760 + 10 N,
which waits for a client before it boots) or a telemetry bridge: it connects in the
background, retries every ``TCP_RETRY_S`` on the injected clock while the server is not
there, and connects again when the server drops it; its bytes are a stream. Anything
else (a serial device such as ``/dev/ttyUSB0,57600``) is opened with
``pymavlink.mavutil`` and read on a thread; its bytes are a stream too.

:func:`parse_connection` checks a connection string (UDP, TCP or a serial device) and
returns its spec; every refusal is a :class:`ConnectionStringError` saying what was
expected.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import select
import socket
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from gcs.clock import Clock, WallClock, with_deadline

MAX_PEERS = 8
#: TCP: seconds (injected clock) between connection attempts, and to wait for one
TCP_RETRY_S = 0.5
TCP_CONNECT_TIMEOUT_S = 5.0
#: TCP: a send is dropped (and counted) while this much is still unsent
TCP_MAX_BUFFER = 1 << 20
#: serial: how long the reader thread waits for bytes before checking whether to stop
SERIAL_POLL_S = 0.2
MAX_BAUD = 10_000_000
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


@dataclass(frozen=True, kw_only=True)
class TcpSpec:
    host: str
    port: int

    def __str__(self) -> str:
        return f"tcp:{self.host}:{self.port}"


def parse_tcp(text: str) -> TcpSpec | None:
    """``tcp:HOST:PORT`` / ``tcpout:HOST:PORT`` (a client); None if not TCP."""
    head = text.split(":", 1)[0]
    if head == "tcpin":
        raise ConnectionStringError(f"expected tcp:HOST:PORT (the ground connects to a TCP "
                                    f"server; it does not listen), got {text!r}")
    if head not in ("tcp", "tcpout"):
        return None
    parts = text.split(":")
    if len(parts) != 3:
        raise ConnectionStringError(f"expected tcp:HOST:PORT, got {text!r}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ConnectionStringError(f"expected a port number in {text!r}") from None
    if not parts[1] or not 1 <= port <= 65535:
        raise ConnectionStringError(f"expected a host and a port 1..65535 in {text!r}")
    return TcpSpec(host=parts[1], port=port)


@dataclass(frozen=True, kw_only=True)
class SerialSpec:
    device: str
    baud: int | None = None  # None: pymavlink's default (115200)

    def __str__(self) -> str:
        return self.device if self.baud is None else f"{self.device},{self.baud}"


_COM_PORT = re.compile(r"COM[1-9][0-9]*", re.IGNORECASE)


def parse_serial(text: str) -> SerialSpec | None:
    """``/dev/NAME`` or ``COMn``, optionally ``,BAUD``; None if not a serial device."""
    device, sep, baud_text = text.partition(",")
    if not (device.startswith("/dev/") or _COM_PORT.fullmatch(device)):
        return None
    if device == "/dev/":
        raise ConnectionStringError(f"expected a device path such as /dev/ttyUSB0, got {text!r}")
    if not sep:
        return SerialSpec(device=device)
    if not baud_text.isdigit() or not 1 <= int(baud_text) <= MAX_BAUD:
        raise ConnectionStringError(f"expected DEVICE,BAUD with a baud rate 1..{MAX_BAUD} "
                                    f"(such as /dev/ttyUSB0,57600), got {text!r}")
    return SerialSpec(device=device, baud=int(baud_text))


ConnectionSpec = UdpSpec | TcpSpec | SerialSpec


def parse_connection(text: str) -> ConnectionSpec:
    """The spec of a UDP, TCP or serial connection string; ConnectionStringError if it
    is none of them or is malformed (the text says what was expected)."""
    for parse in (parse_udp, parse_tcp, parse_serial):
        spec = parse(text)
        if spec is not None:
            return spec
    raise ConnectionStringError(
        "expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial device such "
        f"as /dev/ttyUSB0,57600, got {text!r}")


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


class _TcpStream(asyncio.Protocol):
    def __init__(self, receive: Receive) -> None:
        self._receive = receive
        self.lost: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self._receive(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(None)


class TcpTransport:
    """A TCP client that keeps itself connected (see the module docstring).

    :meth:`open` returns at once; the connection is made in the background and is up
    while ``connected`` is set. Counted: ``connects``, ``connect_failures`` (refused,
    unreachable, or no answer within ``TCP_CONNECT_TIMEOUT_S``), ``disconnects`` (the
    server closed or reset the connection) and ``send_dropped`` (sends while not
    connected, or while more than ``TCP_MAX_BUFFER`` bytes were still unsent); ``errors``
    is their sum without ``connects``. ``last_error`` is the latest reason, for messages.
    A frame cut off by a dropped connection is left to the stream decoder, which counts
    it malformed (the frame after it may go with it, as after any junk in a stream).
    """

    datagrams = False

    def __init__(self, spec: TcpSpec, receive: Receive, *, clock: Clock | None = None,
                 retry_s: float = TCP_RETRY_S) -> None:
        self.spec = spec
        self._receive = receive
        self.clock = clock if clock is not None else WallClock()
        self.retry_s = retry_s
        self.connected = asyncio.Event()
        self._tcp: asyncio.Transport | None = None
        self._task: asyncio.Task | None = None
        self.connects = 0
        self.connect_failures = 0
        self.disconnects = 0
        self.send_dropped = 0
        self.last_error: str | None = None

    @property
    def errors(self) -> int:
        return self.connect_failures + self.disconnects + self.send_dropped

    async def open(self) -> TcpTransport:
        self._task = asyncio.ensure_future(self._run())
        return self

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                tcp, stream = await with_deadline(
                    self.clock, loop.create_connection(lambda: _TcpStream(self._receive),
                                                       self.spec.host, self.spec.port),
                    self.clock.now() + TCP_CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as e:
                self.connect_failures += 1
                self.last_error = (f"no answer within {TCP_CONNECT_TIMEOUT_S:g} s"
                                   if isinstance(e, TimeoutError) else e.strerror or str(e))
            else:
                self.connects += 1
                self._tcp = tcp
                self.connected.set()
                try:
                    await stream.lost
                finally:
                    self._tcp = None
                    self.connected.clear()
                    tcp.close()
                self.disconnects += 1
                self.last_error = "the server closed the connection"
            await self.clock.sleep_until(self.clock.now() + self.retry_s)

    def send(self, data: bytes) -> None:
        tcp = self._tcp
        if tcp is None or tcp.is_closing() or tcp.get_write_buffer_size() > TCP_MAX_BUFFER:
            self.send_dropped += 1
            return
        tcp.write(data)

    def close(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
        tcp, self._tcp = self._tcp, None
        if tcp is not None:
            tcp.close()
        self.connected.clear()


class PymavlinkTransport:
    """Any other pymavlink connection string (serial radios), read on a daemon thread.

    The thread waits for the device to be readable (``select``, at most ``SERIAL_POLL_S``
    at a time, so it notices :meth:`close`) before reading: pymavlink opens serial ports
    non-blocking, and reading one in a loop without waiting takes a whole core. A read
    that fails (a radio unplugged) is counted in ``errors`` and tried again after
    ``SERIAL_POLL_S``; pymavlink reopens the device (``autoreconnect``).
    """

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
        serial = parse_serial(self.text)
        try:
            if serial is not None:  # a device path may contain ':', which pymavlink's
                # mavlink_connection would take for a UDP address
                self._conn = mavutil.mavserial(serial.device, baud=serial.baud or 115200,
                                               autoreconnect=True)
            else:
                self._conn = mavutil.mavlink_connection(self.text, autoreconnect=True)
        except Exception as e:  # noqa: BLE001 - reported as a bad connection string
            raise ConnectionStringError(f"cannot open {self.text!r}: {e}") from None
        threading.Thread(target=self._reader, args=(loop,), name=f"link {self.text}",
                         daemon=True).start()
        return self

    def _reader(self, loop: asyncio.AbstractEventLoop) -> None:
        conn = self._conn
        while not self._stop.is_set():
            try:
                fd = getattr(conn, "fd", None)
                if fd is not None:
                    readable, _, _ = select.select([fd], [], [], SERIAL_POLL_S)
                    if not readable:
                        continue
                data = conn.recv(4096)
            except Exception:  # noqa: BLE001 - a flaky radio must not kill the GCS
                self.errors += 1
                self._stop.wait(SERIAL_POLL_S)
                with contextlib.suppress(Exception):
                    conn.reset()
                continue
            if data:
                loop.call_soon_threadsafe(self._receive, bytes(data))
            elif fd is None:  # no descriptor to wait on (some platforms): poll
                self._stop.wait(0.01)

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


Transport = UdpTransport | TcpTransport | PymavlinkTransport


async def open_transport(text: str, receive: Receive, *, clock: Clock | None = None) -> Transport:
    """The transport for ``text``: UDP and TCP natively, anything else through pymavlink.
    ``clock`` paces TCP reconnection (default: the wall clock)."""
    spec = parse_udp(text)
    if spec is not None:
        return await UdpTransport(spec, receive).open()
    tcp = parse_tcp(text)
    if tcp is not None:
        return await TcpTransport(tcp, receive, clock=clock).open()
    return await PymavlinkTransport(text, receive).open()
