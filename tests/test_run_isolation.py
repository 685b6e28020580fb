"""Acceptance: a planner that holds the GIL for 2 s of CPU on every plan does not delay
any vehicle's setpoint stream (``gcs run --sim --speedup 10``, three vehicles, real
vehicle-sim processes; the planner is benchmarks.isolation's test double)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.full_stack import failsafe_t, setpoint_times
from benchmarks.isolation import BURN_ENV, mission_text

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]


def test_a_gil_holding_2_s_planner_leaves_every_stream_on_time(tmp_path):
    mission = tmp_path / "mission.toml"
    mission.write_text(mission_text("slow-planner", None, 120.0))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{BURN_ENV: "2.0"})
    proc = subprocess.run([sys.executable, "-m", "benchmarks.isolation", "gcs", "run",
                           str(mission), "--sim", "--speedup", "10", "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    assert r["run"]["planner_workers"] == 2 and r["run"]["stream_verdict"] is None
    t0 = r["run"]["search_start_tlog_s"]
    for v in r["vehicle_runs"]:
        s = v["setpoints"]
        assert s["period_s"] == pytest.approx(0.1)
        assert s["p99_s"] <= 2 * s["period_s"], (v["id"], s)
        assert s["max_s"] < 0.5, (v["id"], s)
        # the tlog says the same, and each vehicle flew plans made by the slow planner
        t = setpoint_times(out / f"vehicle{v['id']}.tlog")
        assert np.diff(t).max() < 0.5
        assert sum(v["plan_modes"].values()) >= 1
        assert v["plan_latency"]["max_s"] >= 20.0  # 2 s of CPU is 20 s of mission time
        assert failsafe_t(out / f"vehicle{v['id']}.tlog", t0, t0 + v["search_end_t_s"]) is None
        assert v["end_reason"] == "time budget spent" and v["error"] is None
