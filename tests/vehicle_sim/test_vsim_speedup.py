"""--speedup: a 60 s simulated hover at --speedup 20 takes about 3 s of wall time."""

import signal

import pytest
from vsim_helpers import (
    PX4_LOITER,
    READY_ARGS,
    Client,
    M,
    arm_and_takeoff_px4,
    free_udp_ports,
    request_rates,
    sim_process,
)

from vehicle_sim.clock import wall_seconds

pytestmark = pytest.mark.integration


def test_sixty_simulated_seconds_of_hover_at_speedup_20():
    port = free_udp_ports(1)
    proc = sim_process("--connect", f"udpin:127.0.0.1:{port}", "--speedup", "20", *READY_ARGS)
    try:
        c = Client(port)
        c.connect(1)
        request_rates(c, {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0})
        arm_and_takeoff_px4(c)
        first = c.recv("LOCAL_POSITION_NED", fresh=True)
        w0 = wall_seconds()
        hb_times = []
        last = first
        while last.time_boot_ms < first.time_boot_ms + 60_000:
            last = c.recv("LOCAL_POSITION_NED", timeout=2.0)
            for hb in c.box.pop("HEARTBEAT", []):
                if hb.get_srcComponent() == 1:
                    hb_times.append(hb)
        wall = wall_seconds() - w0
        assert 60_000 <= last.time_boot_ms - first.time_boot_ms <= 60_200
        assert 2.6 <= wall <= 4.0, wall
        assert abs(last.z + 2.5) < 0.1  # still hovering
        assert 58 <= len(hb_times) <= 62  # 1 Hz of simulated time
        assert all(h.custom_mode == PX4_LOITER and h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                   for h in hb_times)
        c.close()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
