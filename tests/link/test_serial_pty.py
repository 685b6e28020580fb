"""A serial link on a real pseudo-terminal: the vehicle writes and reads the pty's master
side, the ground opens the slave's device (``/dev/pts/N,57600``) with ``MavConnection``
(pymavlink's serial port, pyserial underneath). Messages go both ways, malformed bytes
are counted, and the reader thread waits for the device instead of spinning on it."""

from __future__ import annotations

import asyncio
import os
import select
import sys
import time
import tty

import pytest
from test_tcp_transport import ARM, HEARTBEAT, until

from gcs.link.codec import Codec, M
from gcs.link.connection import MavConnection
from gcs.link.transport import PymavlinkTransport

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux ptys")


class PtyVehicle:
    """The vehicle's end of a pty pair: MAVLink written to and read from the master."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo or line editing before pyserial configures it
        self.device = os.ttyname(self.slave)
        self.codec = Codec(sysid=1, compid=1)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def send(self, msg) -> None:
        self.write(self.codec.encode(msg))

    async def receive(self, timeout_s: float = 5.0) -> list:
        """The messages the ground has written, once at least one has arrived."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout_s
        out: list = []
        while not out:
            left = end - loop.time()
            assert left > 0, "nothing from the ground"
            ready, _, _ = await asyncio.to_thread(select.select, [self.master], [], [],
                                                  min(left, 0.1))
            if ready:
                out += [m for m in self.parser.parse_buffer(os.read(self.master, 4096)) or []
                        if not isinstance(m, M.MAVLink_bad_data)]
        return out

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


def test_messages_both_ways_over_a_pty_at_57600_baud():
    async def main():
        v = PtyVehicle()
        conn = await MavConnection(f"{v.device},57600").open()
        got: list = []
        conn.register(1, got.append)
        try:
            assert isinstance(conn.transport, PymavlinkTransport)
            assert conn.transport._conn.port.baudrate == 57600
            v.send(HEARTBEAT)
            await until(lambda: got, "a heartbeat at the ground")
            assert got[0].get_type() == "HEARTBEAT" and got[0].get_srcSystem() == 1
            assert conn.send(Codec().encode(ARM))
            (cmd,) = await v.receive()
            assert cmd.command == M.MAV_CMD_COMPONENT_ARM_DISARM and cmd.get_srcSystem() == 255
            # a frame split across two writes (a serial stream) is put back together
            frame = v.codec.encode(HEARTBEAT)
            v.write(frame[:7])
            v.write(frame[7:])
            await until(lambda: len(got) == 2, "the split frame")
            assert conn.counters.malformed == 0
        finally:
            conn.close()
            v.close()

    asyncio.run(main())


def test_malformed_bytes_on_a_pty_are_counted_and_the_link_goes_on():
    async def main():
        v = PtyVehicle()
        conn = await MavConnection(v.device).open()
        got: list = []
        conn.register(1, got.append)
        try:
            bad_crc = bytearray(v.codec.encode(HEARTBEAT))
            bad_crc[-2] ^= 0xFF
            v.write(b"line noise \x00\x01\x02" + bytes(bad_crc))
            v.send(HEARTBEAT)
            await until(lambda: got, "the good heartbeat after the noise")
            assert conn.counters.malformed == 2 and len(got) == 1
        finally:
            conn.close()
            v.close()

    asyncio.run(main())


def test_the_serial_reader_waits_for_the_device_instead_of_spinning():
    """pymavlink opens serial ports non-blocking: reading in a loop without waiting took
    a whole core. While the ground waits for a reply, its process stays nearly idle."""
    async def main():
        v = PtyVehicle()
        conn = await MavConnection(v.device).open()
        got: list = []
        conn.register(1, got.append)
        try:
            wall0, cpu0 = time.perf_counter(), time.process_time()
            reply = asyncio.ensure_future(until(lambda: got, "the delayed heartbeat"))
            await asyncio.to_thread(select.select, [], [], [], 0.4)  # the vehicle is slow
            v.send(HEARTBEAT)
            await reply
            wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
            assert cpu < 0.5 * wall, f"{cpu:.2f} s of CPU in {wall:.2f} s"
        finally:
            conn.close()
            v.close()

    asyncio.run(main())
