"""``gcs monitor`` follows a live ``gcs run`` over Zenoh alone (integration)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys

import pytest

from tests.test_run import (
    ROOT,
    child_env,
    client_tables,
    gcs_run,
    two_vehicle_mission,
    zenoh_router,
)

pytestmark = pytest.mark.integration


def test_monitor_in_its_own_process_sees_both_vehicles_and_every_target(tmp_path):
    """A router-mode session stands in for zenohd; the run's agents and the monitor are
    its clients. The monitor prints both vehicles and all 3 targets, and exits 0 on
    SIGINT."""
    with zenoh_router("monitored") as endpoint:
        mission = two_vehicle_mission(tmp_path / "mon.toml", "monitored",
                                      tables=client_tables(endpoint))
        mon = subprocess.Popen([sys.executable, "-m", "gcs.cli", "monitor", str(mission),
                                "--connect", endpoint, "--duration", "170"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=child_env(), cwd=ROOT)
        try:
            out = tmp_path / "out"
            proc = gcs_run(mission, out, timeout_s=150)
            assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
            mon.send_signal(signal.SIGINT)
            stdout, stderr = mon.communicate(timeout=20)
        finally:
            if mon.poll() is None:
                mon.kill()
    assert mon.returncode == 0, stderr[-2000:]
    lines = stdout.splitlines()
    assert len(lines) > 5, stdout
    seen = " ".join(lines)
    for vid in (1, 2):
        assert re.search(rf"vehicle {vid} \(-?\d+\.\d, -?\d+\.\d\) m age \d+\.\ds present",
                         seen), stdout[-3000:]
    assert "found 3/3 [0,1,2]" in lines[-1], lines[-1]
    assert "malformed 0" in lines[-1]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == 3
    # the monitor published nothing, so the agents heard only each other
    for run in r["vehicle_runs"]:
        assert run["peer_bus"]["spoofed"] == 0 and run["peer_bus"]["malformed"] == 0


def test_monitor_with_no_endpoints_is_a_one_line_error(tmp_path):
    mission = two_vehicle_mission(tmp_path / "m.toml", "noep",
                                  tables='[network]\nbus = "zenoh"\n')
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "monitor", str(mission)],
                          capture_output=True, text=True, timeout=30, cwd=ROOT,
                          env=child_env())
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--connect" in proc.stderr
