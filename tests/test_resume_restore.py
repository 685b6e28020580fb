"""Restoring a journaled mission (gcs.recorder, gcs.resume): belief snapshots restore
exactly, with the found set and the detections; ``gcs run --resume`` refuses what it
cannot resume in one line."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.clock import ManualClock
from gcs.journal import JournalWriter, read_journal
from gcs.planner.belief import Belief
from gcs.planner.grid import Grid
from gcs.recorder import JournalRecorder

ROOT = Path(__file__).resolve().parents[1]


class _Rec:
    def __init__(self):
        self.team_found, self.peer_found, self.detections = set(), {}, []
        self.samples, self.wgs84_path = [], []


class _Agent:
    """Just what the recorder reads of an agent."""

    def __init__(self, vid, belief):
        from types import SimpleNamespace

        self.cfg = SimpleNamespace(vehicle_id=vid)
        self.searcher = SimpleNamespace(belief=belief)
        self.record = _Rec()
        self.found_xy = {}


def test_a_belief_snapshot_restores_exactly_with_the_found_set(tmp_path):
    from gcs.resume import restore_agent

    grid = Grid(rows=30, cols=40, cell_m=1.0)
    prior = np.random.default_rng(2).random(grid.shape) + 0.01
    before = Belief(grid, prior, detection_probability=0.7)
    for x, y in ((3.2, 4.1), (10.0, 20.5), (33.3, 7.7), (12.0, 21.0)):
        before.observe(x, y, 5.0)
    agent = _Agent(1, before)
    agent.record.team_found = {4, 7}
    path = tmp_path / "journal.jsonl"
    rec = JournalRecorder(JournalWriter(path), ManualClock(5.0), snapshot_period_s=10.0)
    rec.agents.append(agent)
    rec.snapshot("detection")
    rec.close()
    (snap,) = read_journal(path).records
    assert snap["kind"] == "snapshot" and snap["reason"] == "detection"

    from gcs.resume import ResumePlan

    after = Belief(grid, prior, detection_probability=0.7)
    fresh = _Agent(1, after)
    link = _Link()
    plan = ResumePlan(out_dir=tmp_path, read=None, mission=_Mission([1]), fleet_mission=None,
                      scene=None, speedup=1.0, sim=False, origin_unix_s=0.0, t0_clock_s=0.0,
                      connections={}, sim_pids={}, snapshot=snap)
    restore_agent(fresh, link, plan)
    assert np.array_equal(after.values, before.values)
    assert np.array_equal(after.observed, before.observed)
    assert after.remaining == pytest.approx(before.remaining, abs=1e-12)
    assert fresh.record.team_found == {4, 7} and fresh.resuming


class _Link:
    """What restore_agent may touch of a link: nothing of its own."""


class _Mission:
    def __init__(self, ids):
        from types import SimpleNamespace

        self.vehicles = [SimpleNamespace(id=i) for i in ids]


def test_detections_after_the_snapshot_are_restored_with_their_times(tmp_path):
    from gcs.resume import ResumePlan, restore_agent

    grid = Grid(rows=10, cols=10, cell_m=1.0)
    fresh = _Agent(2, Belief(grid, np.ones(grid.shape)))
    det = {"kind": "detection", "vehicle": 2, "target": 5, "t_s": 41.5, "x_m": 3.0,
           "y_m": 4.0, "lat_deg": 47.0, "lon_deg": 8.0, "component": 100,
           "path_length_m": 80.0}
    plan = ResumePlan(out_dir=tmp_path, read=None, mission=_Mission([1, 2]),
                      fleet_mission=None, scene=None, speedup=1.0, sim=False,
                      origin_unix_s=0.0, t0_clock_s=0.0, connections={}, sim_pids={},
                      detections={2: [det], 1: [dict(det, vehicle=1, target=6)]})
    link = _Link()
    restore_agent(fresh, link, plan)
    (d,) = fresh.record.detections
    assert (d.key, d.t_s, d.path_length_m) == (5, 41.5, 80.0)
    assert fresh.record.team_found == {5, 6} and d.component == 100
    # a detector re-reports what it tracks: a report near a restored object is that object
    assert fresh.found_xy == {5: (3.0, 4.0)}


# ----- the CLI refuses what it cannot resume, in one line ---------------------------------
def gcs_process(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, "-m", "gcs.cli", "run", *args], capture_output=True,
                          text=True, timeout=60, env=env, cwd=ROOT)


@pytest.fixture
def gcs(capsys, monkeypatch):
    """``gcs run ARGS`` through the CLI's main, in this process (the exit code and stderr,
    as a CompletedProcess); a traceback would escape as an exception and fail the test."""
    from gcs.cli import main

    monkeypatch.chdir(ROOT)

    def run(*args: str) -> subprocess.CompletedProcess:
        code = main(["run", *args])
        out = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, out.out, out.err)

    return run


def one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("gcs: error:")]
    assert len(lines) == 1, proc.stderr
    for f in fragments:
        assert f in lines[0], proc.stderr


def start_only_journal(folder: Path, **extra) -> Path:
    mission = ROOT / "missions" / "demo.toml"
    path = folder / "journal.jsonl"
    w = JournalWriter(path)
    w.append({"kind": "start", "v": 1, "clock_s": 0.0, "mission": "demo",
              "mission_path": str(mission),
              "mission_sha256": hashlib.sha256(mission.read_bytes()).hexdigest(),
              "origin_unix_s": 0.0, "speedup": 10.0, "sim": True, "vehicles": [1, 2, 3],
              "fleet": [1, 2, 3], "connections": {"1": "udpin:127.0.0.1:1"},
              "sim_pids": {"1": 2 ** 22 + 1}, "snapshot_period_s": 10.0, **extra}, sync=True)
    w.close()
    return path


def test_resume_without_a_journal_is_one_line_from_the_command(tmp_path):
    one_line_error(gcs_process("--resume", str(tmp_path)), "no journal here", str(tmp_path))


def test_resume_of_an_ended_mission_is_one_line(tmp_path, gcs):
    path = start_only_journal(tmp_path)
    w = JournalWriter(path)
    w.append({"kind": "end", "clock_s": 99.0, "aborted": False})
    w.close()
    one_line_error(gcs("--resume", str(tmp_path)), "mission already ended")


def test_resume_of_a_journal_torn_in_its_only_record_is_one_line(tmp_path, gcs):
    path = start_only_journal(tmp_path)
    path.write_bytes(path.read_bytes()[:40])
    proc = gcs("--resume", str(tmp_path))
    one_line_error(proc, "no start record")
    assert "gcs: warning:" in proc.stderr and "record 1 is torn" in proc.stderr


def test_resume_of_a_journal_corrupt_in_the_middle_is_one_line(tmp_path, gcs):
    path = start_only_journal(tmp_path)
    w = JournalWriter(path)
    w.append({"kind": "state", "clock_s": 1.0})
    w.close()
    data = bytearray(path.read_bytes())
    data[20] ^= 0x01
    path.write_bytes(bytes(data))
    one_line_error(gcs("--resume", str(tmp_path)), "record 1 is corrupt", str(path))


def test_resume_with_a_torn_tail_warns_then_finds_no_simulator_running(tmp_path, gcs):
    path = start_only_journal(tmp_path)
    with path.open("ab") as f:
        f.write(b"12345678 {\"kind\":\"st")
    proc = gcs("--resume", str(tmp_path))
    one_line_error(proc, "no vehicle-sim of the mission is running")
    assert "record 2 is torn" in proc.stderr


@pytest.mark.parametrize("flags, fragment", [
    (["missions/demo.toml"], "takes no MISSION"),
    (["--speedup", "5"], "runs at 10, got 5"),
    (["--out", "elsewhere"], "writes into its --resume folder"),
])
def test_resume_refuses_flags_that_disagree_with_the_journal(tmp_path, gcs, flags, fragment):
    start_only_journal(tmp_path)
    one_line_error(gcs("--resume", str(tmp_path), *flags), fragment)


@pytest.mark.parametrize("flags, fragment", [
    (["--mission", "missions/demo.toml"], "takes no --mission"),
    (["--vehicle", "2"], "takes no --vehicle"),
    (["--speedup", "5"], "runs at 10, got 5"),
])
def test_agent_resume_refuses_what_the_journal_names(tmp_path, capsys, monkeypatch, flags,
                                                     fragment):
    """``gcs agent --resume DIR`` resumes an agent's folder as ``gcs run --resume`` does."""
    from gcs.cli import main

    monkeypatch.chdir(ROOT)
    start_only_journal(tmp_path)
    code = main(["agent", "--resume", str(tmp_path), *flags])
    out = capsys.readouterr()
    one_line_error(subprocess.CompletedProcess([], code, out.out, out.err), fragment)


@pytest.mark.parametrize("flags, fragment", [
    (["--vehicle", "1"], "--mission: required (or --resume DIR)"),
    (["--mission", "missions/demo.toml"], "--vehicle: required (or --resume DIR)"),
])
def test_agent_without_a_mission_or_vehicle_is_one_line(capsys, monkeypatch, flags, fragment):
    from gcs.cli import main

    monkeypatch.chdir(ROOT)
    code = main(["agent", *flags])
    out = capsys.readouterr()
    one_line_error(subprocess.CompletedProcess([], code, out.out, out.err), fragment)


# ----- a restored belief keeps the search off ground cleared before the kill ------------
def _fly(searcher, p, v, t0: float, t1: float, dt: float = 0.2) -> tuple:
    """Perfect tracking of the searcher's setpoints from (p, v) over [t0, t1)."""
    from gcs.planner.base import VehicleState

    path, t = [], t0
    while t < t1:
        if searcher.due(t):
            searcher.replan(t, VehicleState(id=searcher.vehicle_id, t_s=t, p_xy_m=p,
                                            v_xy_mps=v, a_xy_mps2=np.zeros(2)))
        pp, vv, _ = searcher.setpoint(t)
        p, v = np.array(pp[:2], dtype=float), np.array(vv[:2], dtype=float)
        searcher.observe(p)
        path.append(p)
        t += dt
    return p, v, path


@pytest.mark.parametrize("rollout", [0, 8])
@pytest.mark.parametrize("seed", [5, 6, 7])
def test_a_restored_belief_searches_new_ground_as_the_unkilled_search_would(tmp_path, seed,
                                                                           rollout):
    """What "not searched again" costs is search time: a resumed agent that flew back
    over cleared ground would clear less of the belief left at the kill. One vehicle
    flies 200 s; its belief goes through the journal's encoding and Belief.restore (the
    resume's path); then 60 s are flown three ways from the same point: restored,
    unkilled (the same searcher flying on), and with the snapshot ignored (the prior).
    The share of the kill-time belief each clears: the restored search within 10% of the
    unkilled one, and the ignored one clearly less (measured when written, restored /
    unkilled / ignored: 0.225/0.194/0.188, 0.294/0.278/0.217, 0.223/0.236/0.011).

    The 10% comparison is made with the endgame's greedy segment choice
    (``endgame_rollout = 0``): it isolates the belief's restore. With the rollout (the
    default) a fresh planner's first segment is chosen for the whole remaining tour,
    while the unkilled one flies on along its segment, so their first minute differs
    by design, not by flying cleared ground (seed 5: restored 0.26, unkilled 0.38,
    ignored 0.05); there only the snapshot's worth is checked."""
    from dataclasses import replace

    from gcs.journal import decode_array, encode_array
    from gcs.mission import load_mission, load_mission_scene
    from gcs.planner.belief import Belief
    from gcs.run import make_searcher
    from tests.test_resume import bigger_scene
    from tests.test_run import two_vehicle_mission

    m = load_mission(bigger_scene(two_vehicle_mission(tmp_path / "m.toml", "restore",
                                                      budget_s=1500.0)))
    m = replace(m, scene=replace(m.scene, seed=seed),
                search=replace(m.search, endgame_rollout=rollout))
    scene = load_mission_scene(m)
    one = replace(m, vehicles=m.vehicles[:1])

    def searcher():
        s = make_searcher(one, scene, 1)
        s._timer = None
        return s

    unkilled = searcher()
    p, v, _ = _fly(unkilled, np.asarray(one.vehicles[0].start_xy_m, float), np.zeros(2),
                   0.0, 200.0)
    values = decode_array(encode_array(unkilled.belief.values))
    observed = decode_array(encode_array(unkilled.belief.observed))
    restored = searcher()
    restored.belief.restore(values, observed)
    assert np.array_equal(restored.belief.values, unkilled.belief.values)

    def cleared(path) -> float:
        b = Belief(scene.grid, np.ones(scene.grid.shape),
                   detection_probability=one.search.detection_probability)
        b.restore(values.copy(), observed.copy())
        for x, y in path:
            b.observe(float(x), float(y), one.search.sensor_side_m)
        return float(values.sum() - b.values.sum()) / float(values.sum())

    gains = {name: cleared(_fly(s, p, v, 200.0, 260.0)[2])
             for name, s in (("restored", restored), ("unkilled", unkilled),
                             ("ignored", searcher()))}
    if rollout == 0:
        assert gains["restored"] >= 0.9 * gains["unkilled"], gains
    assert gains["ignored"] < 0.95 * gains["restored"], gains
