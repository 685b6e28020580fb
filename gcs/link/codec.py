"""pymavlink as the codec: encode messages to frames, decode datagrams to messages."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
GCS_COMPONENT = M.MAV_COMP_ID_MISSIONPLANNER  # 190
#: what the parser returns for junk and for ids it cannot check (no CRC extra)
_NOT_MESSAGES = (M.MAVLink_bad_data, M.MAVLink_unknown)


class _Sink:
    def __init__(self) -> None:
        self.last = b""

    def write(self, buf: bytes) -> None:
        self.last = bytes(buf)


class Codec:
    """MAVLink 2 encoder for one sender (``sysid``, ``compid``), with its sequence number."""

    def __init__(self, *, sysid: int = 255, compid: int = GCS_COMPONENT) -> None:
        self._sink = _Sink()
        self.mav = M.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        self.sysid = sysid
        self.compid = compid

    def encode(self, msg: M.MAVLink_message) -> bytes:
        self.mav.send(msg)
        return self._sink.last


def decode_datagram(data: bytes) -> tuple[list[M.MAVLink_message], bool]:
    """The well-formed messages in one datagram, and whether any of it was malformed.

    Each datagram gets a fresh parser, so a truncated datagram cannot corrupt the next.
    """
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    try:
        out = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - any codec failure is just a malformed datagram
        return [], True
    good = [m for m in out if not isinstance(m, _NOT_MESSAGES)]
    leftover = len(parser.buf) - parser.buf_index
    return good, len(good) != len(out) or leftover > 0 or not data


class StreamDecoder:
    """Decoder for byte streams (serial): frames may span reads."""

    def __init__(self) -> None:
        self._parser = M.MAVLink(None)
        self._parser.robust_parsing = True

    def feed(self, data: bytes) -> tuple[list[M.MAVLink_message], int]:
        try:
            out = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001
            self._parser = M.MAVLink(None)
            self._parser.robust_parsing = True
            return [], 1
        good = [m for m in out if not isinstance(m, _NOT_MESSAGES)]
        return good, len(out) - len(good)
