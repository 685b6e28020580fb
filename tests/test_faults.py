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
# speedup 5: the survivors must not trip PX4's 1 s setpoint-loss failsafe (0.2 s wall)
# on a shared 2-core machine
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
    """Two vehicles, vehicle 2's simulator SIGKILLed 30 s into the search: its agent
    reports the vehicle lost (heartbeat gone), vehicle 1 stops counting it in the
    partition after the peer timeout, takes over its half, and finds every target."""
    from test_run import two_vehicle_mission

    two = two_vehicle_mission(tmp_path / "two.toml", "kill", budget_s=900.0)
    mission = tmp_path / "kill.toml"  # 12 targets: a search that outlasts the kill
    mission.write_text(two.read_text().replace("n_targets = 3", "n_targets = 12"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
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
    v1 = runs[1]
    assert v1["error"] is None and v1["landed_at_end"] and not v1["armed_at_end"]
    assert v1["lost"] is False
    assert r["targets_found"] == r["targets_total"]
    # vehicle 1 took over vehicle 2's half (x > 20 m): it found targets there after
    t_lost = lost["search_end_t_s"]
    late = [d for d in v1["detections"] if d["t_s"] > t_lost + 5.0]
    assert any(d["x_m"] > 20.0 for d in late), late


def test_a_10_s_link_outage_is_survived_and_the_search_goes_on(tmp_path):
    """vehicle-sim cuts the radio link for 10 s mid-search (--link-outage, from the
    mission's sim_link_outages): the vehicle takes its failsafe (PX4 without RC: once the
    setpoints stop, NAV_RCL_ACT, by default a return), the agent notices the lost
    heartbeat, and when the link returns it takes the vehicle back and the search
    finishes with every target found. One vehicle, so no peer can end the search while
    it is cut off."""
    from test_run import gcs_run, two_vehicle_mission

    two = two_vehicle_mission(tmp_path / "two.toml", "outage", budget_s=900.0)
    text = two.read_text().replace("n_targets = 3", "n_targets = 12")  # a longer search
    mission = tmp_path / "outage.toml"
    mission.write_text(text[:text.index("[[vehicles]]\nid = 2")] + "sim_link_outages = "
                       "[[30.0, 10.0]]\n")
    out = tmp_path / "out"
    proc = gcs_run(mission, out, speedup=SPEEDUP, timeout_s=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    runs = {v["id"]: v for v in r["vehicle_runs"]}
    v2 = runs[1]
    assert len(v2["link_outages"]) == 1, proc.stderr[-2500:]
    (outage,) = v2["link_outages"]
    # the agent gives the link link_lost_s (5 s) before it calls it lost; back after ~10 s
    assert 4.0 <= outage["back_t_s"] - outage["lost_t_s"] <= 10.0
    assert outage["mode_back"] == "AUTO.RTL"  # the failsafe's return (NAV_RCL_ACT 2)
    assert "Failsafe" in proc.stderr or "link back" in proc.stderr
    for v in runs.values():
        assert v["error"] is None and not v["lost"], v
        assert v["landed_at_end"] and not v["armed_at_end"]
    assert r["targets_found"] == r["targets_total"]
    # it searched on after the outage: samples well past the link's return
    assert v2["search_end_t_s"] > outage["back_t_s"] + 5.0
