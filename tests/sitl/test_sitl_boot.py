"""Real firmware boots through gcs.sitl and answers on the connection strings it gives."""

from __future__ import annotations

import os
import time

import pytest
from sitl_helpers import (
    AUTOPILOT_ARDUPILOT,
    AUTOPILOT_PX4,
    TYPE_QUADROTOR,
    connect,
    wait_message,
)

from gcs.sitl import port_free

pytestmark = pytest.mark.sitl


def _heartbeat(text: str, sysid: int, timeout_s: float = 20.0):
    m = connect(text)
    try:
        return wait_message(m, "HEARTBEAT", timeout_s, sysid=sysid)
    finally:
        m.close()


@pytest.mark.parametrize("udp", [False, True], ids=["tcp", "udp"])
def test_ardupilot_boots_and_sends_heartbeat_from_its_sysid(start_fleet, udp):
    t0 = time.monotonic()
    fleet = start_fleet("ardupilot", 1, sysids=[17], speedup=5, udp=udp)
    inst = fleet.instances[0]
    n = inst.instance
    assert fleet.ground_connection(0) == (f"udpin:127.0.0.1:{15760 + 10 * n}" if udp
                                          else f"tcp:127.0.0.1:{5760 + 10 * n}")
    assert fleet.companion_connection(0) == f"tcp:127.0.0.1:{5762 + 10 * n}"
    hb = _heartbeat(fleet.ground_connection(0), 17)
    assert hb is not None, f"no HEARTBEAT from sysid 17 on {fleet.ground_connection(0)}"
    assert (hb.autopilot, hb.type) == (AUTOPILOT_ARDUPILOT, TYPE_QUADROTOR)
    assert inst.log_path.is_file() and "--sysid 17" in inst.log_path.read_text()
    assert time.monotonic() - t0 < 30


def test_px4_boots_and_sends_heartbeat_with_the_configured_sysid(start_fleet):
    fleet = start_fleet("px4", 1, sysids=[42], speedup=2)
    n = fleet.instances[0].instance
    assert fleet.ground_connection(0) == f"udpin:127.0.0.1:{14540 + n}"
    assert fleet.companion_connection(0) == f"udpin:127.0.0.1:{14030 + n}"
    hb = _heartbeat(fleet.ground_connection(0), 42)
    assert hb is not None, f"no HEARTBEAT from sysid 42 on {fleet.ground_connection(0)}"
    assert (hb.autopilot, hb.type) == (AUTOPILOT_PX4, TYPE_QUADROTOR)
    # the private root worked around the flattened px4-* module files
    assert (fleet.base_dir / "px4-root" / "bin" / "px4-param").is_symlink()
    assert "Startup script returned successfully" in fleet.instances[0].log_text()


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_companion_connection_hears_the_vehicle(start_fleet, autopilot):
    fleet = start_fleet(autopilot, 1, sysids=[5], speedup=2)
    m = connect(fleet.companion_connection(0))
    try:
        # ArduPilot sends its own HEARTBEAT on every MAVLink port; a companion's own
        # heartbeat makes it route other traffic there too
        hb = wait_message(m, "HEARTBEAT", 20.0, sysid=5,
                          on_idle=lambda: m.mav.heartbeat_send(18, 8, 0, 0, 0))
    finally:
        m.close()
    assert hb is not None, f"no HEARTBEAT on the companion port {fleet.companion_connection(0)}"


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_stop_ends_every_process_and_frees_its_ports(start_fleet, autopilot):
    fleet = start_fleet(autopilot, 2, speedup=2)
    pids = [i.pid for i in fleet.instances]
    t0 = time.monotonic()
    fleet.stop()
    assert time.monotonic() - t0 < fleet.stop_timeout_s + 1
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    for k in range(2):
        for p in fleet.ports(k):
            assert port_free(p.proto, p.port), p
    fleet.stop()  # twice is fine
