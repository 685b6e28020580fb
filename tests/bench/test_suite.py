"""The bench suite end to end on a tiny scene: every method runs, the report is written."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

TINY = """
[mission]
name = "tiny"
time_budget_s = 900.0
[scene]
generator = "blobs"
seed = 4
width_m = 40.0
height_m = 30.0
n_blobs = 2
n_targets = 4
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
[[vehicles]]
id = 1
start = [5.0, 2.0]
[[vehicles]]
id = 2
start = [20.0, 2.0]
[[vehicles]]
id = 3
start = [35.0, 2.0]
"""


@pytest.mark.integration
def test_quick_suite_writes_tables_figures_and_runs(tmp_path):
    mission = tmp_path / "tiny.toml"
    mission.write_text(TINY)
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "bench", "--suite", "paper", "--quick", "--scenes",
         str(mission), "--out", str(out), "--jobs", "2"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / "results.md").read_text()
    for heading in ("Table I", "Table II", "Scalability", "oracle bound",
                    "Expected find-all over the truth's target draws"):
        assert heading in text
    assert (out / "found_vs_path.png").stat().st_size > 1000
    assert (out / "scalability.png").stat().st_size > 1000
    runs = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    assert len(runs) == 11 + 7 + 3
    for run in runs:
        m = run["metrics"]
        assert set(m) >= {"planner", "targets_found", "working_time_s", "total_path_length_m",
                          "path_at_found_share_m", "prior_rank_ideal", "planner_step_ms"}
        if run["case"]["table"] != "scale":  # a generated scene: its truth is known
            e = m["expected_find_all"]
            assert 0.0 <= e["p_unfound"] <= 1.0
            assert (e["time_s"] is None) == (e["p_unfound"] > 1e-3)
    # lookahead covers the tiny map: its expectation is defined in both tables
    row = next(s for s in text.splitlines() if s.startswith("| 1 UAV, path m | **lookahead**"))
    assert "—" not in row
    # the oracle bound is below every method's find-all path on this scene
    lower = _oracle_lower(text)
    for run in runs:
        m = run["metrics"]
        if run["case"]["table"] == "single" and m["targets_found"] == m["targets_total"]:
            assert m["total_path_length_m"] >= lower


def _oracle_lower(text: str) -> float:
    line = next(s for s in text.splitlines() if s.startswith("| *oracle bound"))
    return float(line.split("≥")[1].split("(")[0].split("±")[0])
