"""parse_connection: every connection string the ground can open (UDP, TCP, serial), and a
one-line ConnectionStringError saying what was expected for everything else."""

from __future__ import annotations

import pytest

from gcs.link.transport import (
    ConnectionStringError,
    SerialSpec,
    TcpSpec,
    UdpSpec,
    parse_connection,
)


@pytest.mark.parametrize("text, spec", [
    ("udpin:0.0.0.0:14550", UdpSpec(mode="udpin", host="0.0.0.0", port=14550)),
    ("udp::14550", UdpSpec(mode="udpin", host="0.0.0.0", port=14550)),
    ("udpout:10.0.0.2:14555", UdpSpec(mode="udpout", host="10.0.0.2", port=14555)),
    ("tcp:127.0.0.1:5760", TcpSpec(host="127.0.0.1", port=5760)),
    ("tcpout:sitl:5772", TcpSpec(host="sitl", port=5772)),
    ("/dev/ttyUSB0", SerialSpec(device="/dev/ttyUSB0")),
    ("/dev/ttyACM0,57600", SerialSpec(device="/dev/ttyACM0", baud=57600)),
    ("/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0,921600",
     SerialSpec(device="/dev/serial/by-path/pci-0000:00:14.0-usb-0:1:1.0-port0", baud=921600)),
    ("COM3,115200", SerialSpec(device="COM3", baud=115200)),
])
def test_good_connection_strings_give_their_spec(text, spec):
    assert parse_connection(text) == spec


def test_a_spec_prints_as_a_connection_string_that_parses_back():
    for text in ("udpin:0.0.0.0:14550", "tcp:h:5760", "/dev/ttyUSB0,57600", "COM4"):
        assert str(parse_connection(text)) == text


@pytest.mark.parametrize("text, expected", [
    ("udpin:0.0.0.0", "expected udpin:HOST:PORT or udpout:HOST:PORT"),
    ("udpout:h:0", "a port 1..65535"),
    ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
    ("tcp:127.0.0.1:57x", "expected a port number"),
    ("tcp::5760", "expected a host and a port 1..65535"),
    ("tcp:h:70000", "expected a host and a port 1..65535"),
    ("tcpin:0.0.0.0:5760", "it does not listen"),
    ("/dev/ttyUSB0,fast", "expected DEVICE,BAUD with a baud rate"),
    ("/dev/ttyUSB0,", "expected DEVICE,BAUD"),
    ("/dev/ttyUSB0,0", "expected DEVICE,BAUD"),
    ("/dev/", "expected a device path such as /dev/ttyUSB0"),
    ("ttyUSB0", "expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial"),
    ("udpbcast:1.2.3.255:14550", "or a serial device such as /dev/ttyUSB0,57600"),
    ("", "got ''"),
])
def test_bad_connection_strings_are_one_line_saying_what_was_expected(text, expected):
    with pytest.raises(ConnectionStringError) as info:
        parse_connection(text)
    msg = str(info.value)
    assert expected in msg and "\n" not in msg and repr(text) in msg
