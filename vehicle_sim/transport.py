"""Links: connection strings, datagram and stream decoding, routing by target_system.

Connection strings follow pymavlink: ``udpin:HOST:PORT`` listens (``udp:`` is the same)
and answers every peer that has sent it a valid MAVLink message (at most
``MAX_PEERS``, the most recent kept); ``udpout:HOST:PORT`` sends to that address from
an ephemeral port and reads the replies. Port 0 with ``udpin`` binds a free port.

Each datagram is decoded on its own (a truncated datagram cannot corrupt the next).
A datagram that is not entirely well-formed MAVLink (bad CRC, unknown message, junk or
a truncated tail) counts as malformed; its good messages, if any, are still used.
Messages with a ``target_system`` go only to that vehicle (0: to all); several
vehicles can share one link.

With signing (``vehicle_sim.signing``) every frame sent is signed, and only correctly
signed messages reach the vehicles; an unsigned HEARTBEAT or RADIO_STATUS only makes its
sender a peer (it receives telemetry), and everything else unsigned or wrongly signed is
counted and dropped.

A vehicle on several links forwards between them by its profile's rule
(``vehicle_sim.routing``): each link keeps the routers of the vehicles on it.

:class:`TcpClientLink` is a MAVLink byte stream over TCP as a client (``tcp:HOST:PORT``,
for the standalone detector on ArduPilot SITL's SERIAL1): it connects with retries,
decodes across reads and reconnects when the connection drops.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.endpoint import VehicleEndpoint
from vehicle_sim.signing import REJECTED, TRUSTED, LinkSigning

log = logging.getLogger("vehicle_sim")
MAX_PEERS = 8
RCVBUF_BYTES = 1 << 20
Addr = tuple[str, int]
#: what the parser returns for junk and for ids it cannot check (no CRC extra)
_NOT_MESSAGES = (mavlink.MAVLink_bad_data, mavlink.MAVLink_unknown)


@dataclass(frozen=True, kw_only=True)
class ConnSpec:
    mode: str  # "udpin", "udpout" or "tcp" (a client)
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"

    def with_port_offset(self, k: int) -> ConnSpec:
        return ConnSpec(mode=self.mode, host=self.host, port=self.port + k if self.port else 0)


def parse_conn(text: str) -> ConnSpec:
    """``udpin:HOST:PORT``, ``udp:HOST:PORT`` or ``udpout:HOST:PORT``; raises ValueError."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udp", "udpout"):
        raise ValueError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {text!r}")
    mode = "udpout" if parts[0] == "udpout" else "udpin"
    host = parts[1] or ("0.0.0.0" if mode == "udpin" else "")
    if not host:
        raise ValueError(f"udpout needs a host, got {text!r}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"expected a port number, got {parts[2]!r} in {text!r}") from None
    if not (0 <= port <= 65535) or (port == 0 and mode == "udpout"):
        raise ValueError(f"port out of range in {text!r}")
    return ConnSpec(mode=mode, host=host, port=port)


def parse_any_conn(text: str) -> ConnSpec:
    """:func:`parse_conn`, or ``tcp:HOST:PORT`` (a TCP client); raises ValueError."""
    parts = text.split(":")
    if parts and parts[0] == "tcp":
        if len(parts) != 3 or not parts[1]:
            raise ValueError(f"expected tcp:HOST:PORT, got {text!r}")
        try:
            port = int(parts[2])
        except ValueError:
            raise ValueError(f"expected a port number, got {parts[2]!r} in {text!r}") from None
        if not 1 <= port <= 65535:
            raise ValueError(f"port out of range in {text!r}")
        return ConnSpec(mode="tcp", host=parts[1], port=port)
    try:
        return parse_conn(text)
    except ValueError:
        raise ValueError(f"expected tcp:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT, "
                         f"got {text!r}") from None


def decode_datagram(data: bytes) -> tuple[list, bool]:
    """The well-formed messages in one datagram, and whether anything in it was malformed."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    try:
        out = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - any codec failure is just a malformed datagram
        return [], True
    good = [m for m in out if not isinstance(m, _NOT_MESSAGES)]
    leftover = len(parser.buf) - parser.buf_index
    return good, len(good) != len(out) or leftover > 0 or not data


class UdpLink(asyncio.DatagramProtocol):
    """One UDP socket serving one or more vehicle endpoints."""

    def __init__(self, spec: ConnSpec, now: Callable[[], float], *,
                 signing: LinkSigning | None = None,
                 outages: tuple[tuple[float, float], ...] = (),
                 on_message: Callable[[object, float], None] | None = None) -> None:
        self.spec = spec
        self.now = now
        self.signing = signing
        #: instead of the endpoints: every message goes here (the detector's use)
        self.on_message = on_message
        #: the routers of the vehicles on this link (``vehicle_sim.routing``)
        self.routers: list = []
        self.forwarded = 0
        #: fault injection (--link-outage): (start, duration) spans of simulated time
        #: when nothing is sent or received, as if the radio link were cut
        self.outages = outages
        self.outage_dropped = 0
        self.endpoints: dict[int, VehicleEndpoint] = {}
        self.peers: OrderedDict[Addr, None] = OrderedDict()
        self.transport: asyncio.DatagramTransport | None = None
        self.datagrams = 0
        self.malformed = 0
        self.messages = 0
        self.handler_errors = 0
        self.not_for_us = 0

    async def open(self) -> UdpLink:
        loop = asyncio.get_running_loop()
        if self.spec.mode == "udpin":
            await loop.create_datagram_endpoint(lambda: self,
                                                local_addr=(self.spec.host, self.spec.port))
        else:
            await loop.create_datagram_endpoint(lambda: self,
                                                remote_addr=(self.spec.host, self.spec.port))
        sock = self.transport.get_extra_info("socket") if self.transport else None
        if sock is not None:  # room for bursts (the kernel caps it at net.core.rmem_max)
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        return self

    @property
    def bound(self) -> Addr:
        assert self.transport is not None
        host, port = self.transport.get_extra_info("sockname")[:2]
        return host, port

    def stats(self) -> tuple[int, int]:
        return self.datagrams, self.malformed

    def connection_made(self, transport) -> None:  # asyncio callback
        self.transport = transport

    def error_received(self, exc: Exception) -> None:  # e.g. ICMP port unreachable
        log.debug("udp error on %s: %s", self.spec, exc)

    def _cut(self) -> bool:
        if not self.outages:
            return False
        t = self.now()
        if any(a <= t < a + d for a, d in self.outages):
            self.outage_dropped += 1
            return True
        return False

    def send(self, buf: bytes) -> None:
        if self.transport is None or self.transport.is_closing() or self._cut():
            return
        if self.signing is not None:
            signed = self.signing.sign(buf)
            if signed is None:
                return
            buf = signed
        self._sendto_peers(buf)

    def send_raw(self, buf: bytes) -> None:
        """A frame as it is (forwarded: already signed or not by its sender)."""
        if self.transport is None or self.transport.is_closing() or self._cut():
            return
        self._sendto_peers(buf)

    def _sendto_peers(self, buf: bytes) -> None:
        assert self.transport is not None
        if self.spec.mode == "udpout":
            self.transport.sendto(buf)
            return
        for addr in self.peers:
            self.transport.sendto(buf, addr)

    def datagram_received(self, data: bytes, addr: Addr) -> None:  # asyncio callback
        if self._cut():
            return
        self.datagrams += 1
        msgs, bad = decode_datagram(data)
        if bad:
            self.malformed += 1
        heard = bool(msgs)
        if self.signing is not None:
            verdicts = [self.signing.check(m) for m in msgs]
            heard = any(v != REJECTED for v in verdicts)
            msgs = [m for m, v in zip(msgs, verdicts, strict=True) if v == TRUSTED]
        if heard and self.spec.mode == "udpin":
            self.peers[addr] = None
            self.peers.move_to_end(addr)
            while len(self.peers) > MAX_PEERS:
                self.peers.popitem(last=False)
        t_s = self.now()
        for msg in msgs:
            self.messages += 1
            if self.on_message is not None:
                self.on_message(msg, t_s)
                continue
            self._route(msg, t_s)
            self._forward(msg)

    def _forward(self, msg) -> None:
        if not self.routers:
            return
        out: list = []
        for router in self.routers:
            for link in router.forward_to(msg, self):
                if link not in out:
                    out.append(link)
        if out:
            buf = bytes(msg.get_msgbuf())
            for link in out:
                link.send_raw(buf)
                self.forwarded += 1

    def _route(self, msg, t_s: float) -> None:
        target = getattr(msg, "target_system", 0)
        if target == 0:
            chosen = list(self.endpoints.values())
        else:
            ep = self.endpoints.get(target)
            chosen = [ep] if ep is not None else []
        if not chosen:
            self.not_for_us += 1
        for ep in chosen:
            if msg.get_srcSystem() == ep.sysid and (msg.get_srcComponent() == 1 or (
                    msg.get_srcComponent() == 100 and ep.camera is not None)):
                continue  # our own messages echoed back by a router
            try:
                ep.handle(msg, t_s)
            except Exception:  # a bad message must never stop the vehicle
                self.handler_errors += 1
                log.exception("error handling %s for system %d", msg.get_type(), ep.sysid)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


class TcpClientLink:
    """A MAVLink 2 stream over TCP, as a client (module docstring).

    Every decoded message goes to ``on_message(msg, t_s)``; bytes that are not MAVLink
    are skipped and counted in ``malformed`` (a frame may span reads: the parser keeps
    the partial one). ``send`` drops the frame while not connected.
    """

    def __init__(self, spec: ConnSpec, now: Callable[[], float],
                 on_message: Callable[[object, float], None], *,
                 signing: LinkSigning | None = None, retry_s: float = 1.0) -> None:
        self.spec = spec
        self.now = now
        self.on_message = on_message
        self.signing = signing
        self.retry_s = retry_s
        self.connects = 0
        self.messages = 0
        self.malformed = 0
        self.handler_errors = 0
        self._writer: asyncio.StreamWriter | None = None

    @property
    def connected(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    def send(self, buf: bytes) -> None:
        if self.signing is not None:
            signed = self.signing.sign(buf)
            if signed is None:
                return
            buf = signed
        self.send_raw(buf)

    def send_raw(self, buf: bytes) -> None:
        if self.connected:
            assert self._writer is not None
            self._writer.write(buf)

    async def run(self, stop: asyncio.Event) -> None:
        """Connect, read until the connection drops, reconnect; until ``stop``."""
        while not stop.is_set():
            try:
                reader, self._writer = await asyncio.open_connection(self.spec.host,
                                                                     self.spec.port)
            except OSError as e:
                log.debug("tcp %s: %s; retrying", self.spec, e)
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(stop.wait(), self.retry_s)
                continue
            self.connects += 1
            await self._read(reader, stop)
            self.close()

    async def _read(self, reader: asyncio.StreamReader, stop: asyncio.Event) -> None:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        stopping = asyncio.ensure_future(stop.wait())
        try:
            while True:
                chunk = asyncio.ensure_future(reader.read(65536))
                done, _ = await asyncio.wait({chunk, stopping},
                                             return_when=asyncio.FIRST_COMPLETED)
                if stopping in done:
                    chunk.cancel()
                    return
                try:
                    data = chunk.result()
                except OSError:
                    return
                if not data:
                    return  # the peer closed
                self._decode(parser, data)
        finally:
            stopping.cancel()

    def _decode(self, parser, data: bytes) -> None:
        try:
            out = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a codec failure is junk; start afresh
            self.malformed += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            return
        t_s = self.now()
        for msg in out:
            if isinstance(msg, _NOT_MESSAGES):
                self.malformed += 1
                continue
            self.messages += 1
            try:
                self.on_message(msg, t_s)
            except Exception:  # a bad message must never stop the link
                self.handler_errors += 1
                log.exception("error handling %s", msg.get_type())

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
