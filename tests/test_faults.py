"""Faults survived, on real processes (integration): a vehicle-sim killed mid-mission."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from test_run import ROOT, child_env

pytestmark = pytest.mark.integration
# speedup 5: a kill makes the machine busy (the dead vehicle's agent keeps trying), and
# the survivors must not trip PX4's 1 s setpoint-loss failsafe on a shared 2-core box
SPEEDUP = 5


def sim_pid(out: Path, sysid: int) -> int:
    """The vehicle-sim process flying ``sysid`` for the run writing into ``out``."""
    scene = str(out / "scene.npz").encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"vehicle_sim" in argv and scene in argv and argv[argv.index(b"--sysid") + 1] == \
                str(sysid).encode():
            return int(d.name)
    raise AssertionError(f"no vehicle-sim for sysid {sysid} writing into {out}")


def test_a_killed_vehicle_sim_is_noticed_its_region_absorbed_and_every_target_found(tmp_path):
    """The demo with vehicle 2's simulator SIGKILLed 30 s into the search: its agent
    reports the vehicle lost (heartbeat gone), the others stop counting it in the
    partition after the peer timeout, take over its ground, and find every target."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "run", str(ROOT / "missions" / "demo.toml"), "--sim",
         "--speedup", str(SPEEDUP), "--out", str(out)], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=child_env(), cwd=ROOT)
    killed = False
    try:
        for line in proc.stderr:  # the live log: a line per phase change and every 30 s
            m = re.match(r"t\s+(\d+) s", line)
            if m and int(m[1]) >= 30 and "search" in line:
                os.kill(sim_pid(out, 2), signal.SIGKILL)
                killed = True
                break
        stdout, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed
    assert proc.returncode == 0, stdout[-2000:]  # one vehicle lost is not a failed mission
    r = json.loads((out / "report.json").read_text())
    runs = {v["id"]: v for v in r["vehicle_runs"]}
    assert r["run"]["sim_exit_codes"]["2"] == -signal.SIGKILL
    lost = runs[2]
    assert lost["phase"] == "lost" and "no heartbeat" in lost["error"]
    assert lost["lost"] is True and "lost" in (out / "report.md").read_text()
    for vid in (1, 3):
        assert runs[vid]["error"] is None and runs[vid]["landed_at_end"]
        assert not runs[vid]["armed_at_end"] and runs[vid]["lost"] is False
    assert r["targets_found"] == r["targets_total"]
    # the others took over vehicle 2's ground: they found targets after it was lost
    t_lost = lost["search_end_t_s"]
    late = [d for v in (1, 3) for d in runs[v]["detections"] if d["t_s"] > t_lost + 5.0]
    assert any(40.0 <= d["x_m"] <= 80.0 for d in late), late  # in its band of the map
