"""One transport shared by one or more vehicles: decoding, counting, routing by sysid.

A message goes to the handler registered for its source system; messages from
systems nobody registered are counted (``unrouted``) and dropped. Malformed input
(bad CRC, unknown id, junk, a truncated tail) is dropped and counted, never raised.

With a :class:`~gcs.link.signing.LinkSigner` every frame sent is signed (one that
cannot be, such as MAVLink 1, is dropped and counted), and only correctly signed
messages reach the handlers. An unsigned or wrongly signed HEARTBEAT or RADIO_STATUS
is counted as presence only (the signer's per-system counters, which a timeout's
message quotes); every other one is dropped and counted.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from gcs.clock import Clock
from gcs.link.codec import M, StreamDecoder, decode_datagram
from gcs.link.signing import LinkSigner, Verdict
from gcs.link.transport import open_transport

log = logging.getLogger("gcs.link")
Handler = Callable[[M.MAVLink_message], None]


@dataclass
class LinkCounters:
    datagrams: int = 0
    messages: int = 0
    malformed: int = 0
    unrouted: int = 0
    handler_errors: int = 0
    sent: int = 0
    #: messages without a valid signature, not handled (signing on)
    unverified: int = 0


class MavConnection:
    def __init__(self, text: str, *, signer: LinkSigner | None = None,
                 clock: Clock | None = None) -> None:
        self.text = text
        self.signer = signer
        #: paces a TCP connection's reconnection (None: the wall clock)
        self.clock = clock
        self.counters = LinkCounters()
        self._handlers: dict[int, Handler] = {}
        self._stream = StreamDecoder()
        self.transport = None

    async def open(self) -> MavConnection:
        self.transport = await open_transport(self.text, self.receive, clock=self.clock)
        return self

    def register(self, sysid: int, handler: Handler) -> None:
        self._handlers[sysid] = handler

    def unregister(self, sysid: int) -> None:
        self._handlers.pop(sysid, None)

    def receive(self, data: bytes) -> None:
        c = self.counters
        c.datagrams += 1
        if self.transport is None or self.transport.datagrams:
            msgs, bad = decode_datagram(data)
            c.malformed += int(bad)
        else:
            msgs, n_bad = self._stream.feed(data)
            c.malformed += n_bad
        for msg in msgs:
            c.messages += 1
            if self.signer is not None and self.signer.check(msg) is not Verdict.TRUSTED:
                c.unverified += 1
                continue
            handler = self._handlers.get(msg.get_srcSystem())
            if handler is None:
                c.unrouted += 1
                continue
            try:
                handler(msg)
            except Exception:  # a bad message must never stop the ground station
                c.handler_errors += 1
                log.exception("error handling %s from system %d", msg.get_type(),
                              msg.get_srcSystem())

    def send(self, frame: bytes) -> bool:
        """Send one frame (signed first, with a signer); False if it could not be signed."""
        if self.signer is not None:
            signed = self.signer.sign(frame)
            if signed is None:
                return False
            frame = signed
        self.counters.sent += 1
        if self.transport is not None:
            self.transport.send(frame)
        return True

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
