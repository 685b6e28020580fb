"""Acceptance: ``gcs run`` flies over the Zenoh bus by default, and with ``[zenoh] listen``
it is the mission's own endpoint: an outside ``gcs monitor --connect`` follows the
mission with no router of its own (real processes and sessions on 127.0.0.1)."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from tests.test_run import ROOT, child_env

pytestmark = pytest.mark.integration


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def three_vehicle_mission(path, name: str, tables: str = ""):
    path.write_text(f"""
[mission]
name = "{name}"
time_budget_s = 600.0
[scene]
generator = "blobs"
seed = 4
width_m = 60.0
height_m = 30.0
cell_m = 1.0
n_blobs = 2
n_targets = 4
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
{tables}
[[vehicles]]
id = 1
start = [10.0, 2.5]
[[vehicles]]
id = 2
start = [30.0, 2.5]
[[vehicles]]
id = 3
start = [50.0, 2.5]
""")
    return path


def wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Until something accepts TCP on 127.0.0.1:port (the run's router is up)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, "gcs run ended before it listened"
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listened on {port} within {timeout_s} s")


def test_the_runs_endpoint_is_followed_by_a_monitor_with_no_router(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    mission = three_vehicle_mission(tmp_path / "m.toml", "hub",
                                    f'[zenoh]\nlisten = ["{endpoint}"]\n')
    out = tmp_path / "out"
    run = subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
                            "--speedup", "10", "--out", str(out)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, env=child_env(), cwd=ROOT)
    mon = None
    try:
        wait_listening(port, run)
        mon = subprocess.Popen([sys.executable, "-m", "gcs.cli", "monitor", str(mission),
                                "--connect", endpoint, "--duration", "200"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=child_env(), cwd=ROOT)
        run_out, run_err = run.communicate(timeout=200)
        assert run.returncode == 0, run_out[-2000:] + run_err[-2000:]
        mon.send_signal(signal.SIGINT)
        stdout, stderr = mon.communicate(timeout=20)
    finally:
        for p in (run, mon):
            if p is not None and p.poll() is None:
                p.kill()
    assert mon.returncode == 0, stderr[-2000:]
    seen = " ".join(stdout.splitlines())
    for vid in (1, 2, 3):
        assert re.search(rf"vehicle {vid} \(-?\d+\.\d, -?\d+\.\d\) m age \d+\.\ds present",
                         seen), stdout[-3000:]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == r["targets_total"] == 4
    keys = ",".join(str(k) for k in range(4))
    assert f"found 4/4 [{keys}]" in stdout.splitlines()[-1], stdout.splitlines()[-1]
    for v in r["vehicle_runs"]:  # the agents talked over Zenoh, each heard the others
        bus = v["peer_bus"]
        assert bus is not None and bus["received"] > 100 and bus["malformed"] == 0


def test_without_a_network_table_gcs_run_flies_over_zenoh(tmp_path):
    """The default bus of a live mission is Zenoh (a private loopback mesh here); the
    in-memory bus only when asked for."""
    from gcs.clock import WallClock
    from gcs.mission import load_mission
    from gcs.peers.live import peer_buses
    from gcs.peers.memory import MemoryPeerBus
    from gcs.peers.zenoh_bus import ZenohPeerBus

    default = load_mission(three_vehicle_mission(tmp_path / "a.toml", "dflt"))
    with peer_buses(default, WallClock()) as buses:
        assert all(isinstance(b, ZenohPeerBus) for b in buses.values())
        assert len({id(b) for b in buses.values()}) == 3
    memory = load_mission(three_vehicle_mission(tmp_path / "b.toml", "mem",
                                                '[network]\nbus = "memory"\n'))
    with peer_buses(memory, WallClock()) as buses:
        assert all(isinstance(b, MemoryPeerBus) for b in buses.values())
