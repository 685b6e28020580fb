"""One transport shared by one or more vehicles: decoding, counting, routing by sysid.

A message goes to the handler registered for its source system; messages from
systems nobody registered are counted (``unrouted``) and dropped. Malformed input
(bad CRC, unknown id, junk, a truncated tail) is dropped and counted, never raised.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from gcs.link.codec import M, StreamDecoder, decode_datagram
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


class MavConnection:
    def __init__(self, text: str) -> None:
        self.text = text
        self.counters = LinkCounters()
        self._handlers: dict[int, Handler] = {}
        self._stream = StreamDecoder()
        self.transport = None

    async def open(self) -> MavConnection:
        self.transport = await open_transport(self.text, self.receive)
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

    def send(self, frame: bytes) -> None:
        self.counters.sent += 1
        if self.transport is not None:
            self.transport.send(frame)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
