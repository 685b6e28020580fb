"""Acceptance: a ``gcs run`` SIGKILLed mid-search is resumed with ``gcs run --resume`` on
real processes (integration): the vehicle-sim processes fly on (PX4 holds once the
setpoints stop), the resumed ground service reconnects on the same ports, restores the
belief and the detections from the journal, and finishes the mission."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.journal import decode_array, read_journal
from gcs.resume import sim_alive
from tests.test_run import ROOT, child_env, two_vehicle_mission

pytestmark = pytest.mark.integration
# two vehicle-sims and the ground share 2 cores with whatever else runs: at speedup 10 a
# 0.1 s stall trips PX4's 1 s setpoint-loss failsafe, so this flies at 5
SPEEDUP = 5
#: the ground is killed once the search has run this long (mission s) and found something
KILL_AFTER_S = 60.0


def bigger_scene(path: Path) -> Path:
    """The helper's mission on a 70 m x 50 m map with 6 targets: about 300 s of search,
    so the kill comes with targets found and targets left."""
    text = path.read_text()
    for old, new in (("seed = 3", "seed = 5"), ("width_m = 40.0", "width_m = 70.0"),
                     ("height_m = 30.0", "height_m = 50.0"), ("n_blobs = 2", "n_blobs = 3"),
                     ("n_targets = 3", "n_targets = 6"), ("start = [10.0, 2.5]",
                                                          "start = [20.0, 2.5]"),
                     ("start = [30.0, 2.5]", "start = [50.0, 2.5]")):
        assert old in text
        text = text.replace(old, new)
    path.write_text(text)
    return path


def journal_ready(path: Path) -> bool:
    """Does the journal show a detection and KILL_AFTER_S of search?"""
    if not path.exists():
        return False
    records = read_journal(path).records
    search = [r for r in records if r["kind"] == "search"]
    if not search:
        return False
    found = any(r["kind"] == "detection" for r in records)
    return found and records[-1]["clock_s"] - search[0]["t0_clock_s"] >= KILL_AFTER_S


def wait_for_journal(path: Path, proc: subprocess.Popen, timeout_s: float) -> list[dict]:
    """Poll the journal (bounded) until it shows a detection and KILL_AFTER_S of search."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "gcs run ended before it was killed"
        if journal_ready(path):
            return read_journal(path).records
        time.sleep(0.2)
    raise AssertionError("no detection in the journal in time")


def test_a_sigkilled_ground_service_is_resumed_and_the_mission_completes(tmp_path):
    mission = bigger_scene(two_vehicle_mission(tmp_path / "resume.toml", "resume",
                                               budget_s=1500.0))
    out = tmp_path / "out"
    journal = out / "journal.jsonl"
    with (tmp_path / "first.log").open("w") as log:
        first = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim", "--speedup",
             str(SPEEDUP), "--out", str(out)], stdout=log, stderr=subprocess.STDOUT,
            env=child_env(), cwd=ROOT)
    try:
        wait_for_journal(journal, first, timeout_s=240)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
    finally:
        if first.poll() is None:
            first.kill()
    before = read_journal(journal).records
    (start,) = [r for r in before if r["kind"] == "start"]
    pids = {int(k): v for k, v in start["sim_pids"].items()}
    try:
        assert len(pids) == 2 and all(sim_alive(pid, vid) for vid, pid in pids.items()), \
            "the simulators must survive the ground's SIGKILL"
        found_before = [(r["vehicle"], r["target"], r["t_s"]) for r in before
                        if r["kind"] == "detection"]
        n_targets = 6
        assert 1 <= len(found_before) < n_targets
        resumed = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--resume", str(out)],
                                 capture_output=True, text=True, timeout=400, env=child_env(),
                                 cwd=ROOT)
    finally:
        for vid, pid in pids.items():  # never leave a simulator behind, whatever failed
            if sim_alive(pid, vid):
                subprocess.run(["kill", "-9", str(pid)], check=False)
    log = resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert resumed.returncode == 0, log
    assert "Traceback" not in resumed.stderr

    r = json.loads((out / "report.json").read_text())
    assert r["targets_total"] == n_targets and r["targets_found"] == n_targets, log
    keys = [f["target"] for f in r["found"]]
    assert sorted(keys) == list(range(n_targets))  # each target counted once
    report_found = {(f["vehicle"], f["target"]): f["t_s"] for f in r["found"]}
    for vid, key, t_s in found_before:  # journaled before the kill: kept, original times
        assert report_found[(vid, key)] == pytest.approx(t_s, abs=1e-9)
    for run in r["vehicle_runs"]:
        assert run["landed_at_end"] and not run["armed_at_end"], run
        assert run["error"] is None, run
    assert len(r["run"]["resumed"]) == 1 and r["run"]["resumed"][0]["t_s"] > KILL_AFTER_S
    assert "resumed" in (out / "report.md").read_text()
    assert not any(sim_alive(pid, vid) for vid, pid in pids.items())
    left = subprocess.run(["pgrep", "-f", f"vehicle_sim.*{out}"], capture_output=True,
                          text=True)
    assert left.stdout.strip() == ""

    after = read_journal(out / "journal.jsonl").records
    k = next(i for i, x in enumerate(after) if x["kind"] == "resume")
    last = max((x for x in after[:k] if x["kind"] == "snapshot"), key=lambda x: x["clock_s"])
    restored = next(x for x in after[k:] if x["kind"] == "snapshot")
    assert restored["reason"] == "resume"
    for vid in ("1", "2"):  # the resumed agents start from exactly the last snapshot
        assert np.array_equal(decode_array(restored["vehicles"][vid]["values"]),
                              decode_array(last["vehicles"][vid]["values"]))
    assert {f[0] for f in restored["found"]} == {key for _, key, _ in found_before}
    # that a belief restored exactly keeps the search off the ground cleared before the
    # kill is tested without processes, where it can be compared with the search that
    # was not killed (tests/test_resume_restore.py): the share of the path over cleared
    # ground measured here swung 0.23-0.5 between runs (transits count), too noisy to
    # tell a restored belief from an ignored one.


@pytest.mark.parametrize("flown, flags, takes_off", [
    (False, (), True),  # the ground died in preflight: this is the first launch
    (True, (), False),  # it flew and landed (a failsafe, RTL): no relaunch unasked
    (True, ("--relaunch",), True),  # the operator asks for the relaunch
], ids=["never-flown", "flown-stays-landed", "flown-relaunch"])
def test_a_vehicle_found_landed_and_disarmed_takes_off_only_if_it_never_flew_or_is_told(
        tmp_path, flown, flags, takes_off):
    """The ground died and its vehicle is on the ground, disarmed. A vehicle the journal
    never saw armed or airborne is launched, as it would have been. One that flew in this
    mission landed by itself (a failsafe, or its RTL): it stays down unless the mission
    says run.relaunch_after_failsafe or the operator resumes with --relaunch."""
    import hashlib
    import socket

    from gcs.journal import JournalWriter
    from gcs.mission import load_mission, load_mission_scene, save_scene
    from gcs.run import spawn_sim

    mission_path = two_vehicle_mission(tmp_path / "landed.toml", "landed", budget_s=600.0)
    mission = load_mission(mission_path)
    out = tmp_path / "out"
    out.mkdir()
    save_scene(load_mission_scene(mission), out / "scene.npz")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    v1 = mission.vehicles[0]
    sim = spawn_sim(mission, v1, f"udpout:127.0.0.1:{port}", out / "scene.npz", 10.0,
                    out / "vehicle-sim1.log")
    try:
        w = JournalWriter(out / "journal.jsonl")
        w.append({"kind": "start", "v": 1, "clock_s": 0.0, "mission": "landed",
                  "mission_path": str(mission_path),
                  "mission_sha256": hashlib.sha256(mission_path.read_bytes()).hexdigest(),
                  "origin_unix_s": time.time(), "speedup": 10.0, "sim": True,
                  "vehicles": [1], "fleet": [1, 2],
                  "connections": {"1": f"udpin:127.0.0.1:{port}"},
                  "sim_pids": {"1": sim.pid}, "snapshot_period_s": 10.0}, sync=True)
        if flown:
            w.append({"kind": "state", "clock_s": 30.0, "vehicle": 1, "phase": "search",
                      "mode": "OFFBOARD", "custom_mode": 6 << 16, "armed": True,
                      "landed": False, "battery": 0.8, "pos_ned_m": [0.0, 0.0, -15.0],
                      "path_m": 0.0, "error": None, "end_reason": None, "samples": [],
                      "wgs84": []}, sync=True)
        w.close()
        resumed = subprocess.run([sys.executable, "-m", "gcs.cli", "run", "--resume",
                                  str(out), *flags], capture_output=True, text=True,
                                 timeout=300, env=child_env(), cwd=ROOT)
        assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr[-2000:]
        sim.wait(timeout=10)  # the resumed ground stopped it by PID
    finally:
        if sim.poll() is None:
            sim.kill()
    r = json.loads((out / "report.json").read_text())
    (run,) = r["vehicle_runs"]
    assert run["error"] is None, run
    assert run["landed_at_end"] and not run["armed_at_end"]
    commands = [x["name"] for x in read_journal(out / "journal.jsonl").records
                if x["kind"] == "command"]
    if takes_off:
        assert run["phase"] == "done"
        assert r["targets_found"] == r["targets_total"] == 3
        assert "MAV_CMD_COMPONENT_ARM_DISARM" in commands and "MAV_CMD_NAV_TAKEOFF" in commands
    else:
        assert "stays landed" in run["end_reason"] and "--relaunch" in run["end_reason"]
        assert r["targets_found"] == 0
        assert "MAV_CMD_COMPONENT_ARM_DISARM" not in commands
        assert "MAV_CMD_NAV_TAKEOFF" not in commands


def test_a_sigkilled_agent_is_resumed_and_rejoins_its_peer(tmp_path):
    """The deployment topology: each vehicle its own ``gcs agent --sim`` process, Zenoh
    clients of a router. The first agent to show a detection and 60 s of search is
    SIGKILLed (which one depends on where the targets lie); its vehicle holds, the other
    flies on. ``gcs agent --resume`` takes the vehicle back from its journal with its
    detections, rejoins the bus, and the two finish the mission together."""
    from tests.test_run import client_tables, zenoh_router

    with zenoh_router("agentresume") as endpoint:
        mission = bigger_scene(two_vehicle_mission(tmp_path / "agents.toml", "agentresume",
                                                   budget_s=1500.0,
                                                   tables=client_tables(endpoint)))
        outs = {vid: tmp_path / f"out{vid}" for vid in (1, 2)}
        logs = {vid: (tmp_path / f"agent{vid}.log").open("w") for vid in (1, 2)}
        procs = {vid: subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "agent", "--mission", str(mission), "--vehicle",
             str(vid), "--sim", "--speedup", str(SPEEDUP), "--out", str(outs[vid])],
            stdout=logs[vid], stderr=subprocess.STDOUT, env=child_env(), cwd=ROOT)
            for vid in (1, 2)}
        pids: dict[int, int] = {}
        try:
            deadline, victim = time.monotonic() + 240, None
            while victim is None:
                assert time.monotonic() < deadline, "no detection in either journal in time"
                for vid in (1, 2):
                    assert procs[vid].poll() is None, f"agent {vid} ended before the kill"
                    if journal_ready(outs[vid] / "journal.jsonl"):
                        victim = vid
                        break
                time.sleep(0.2)
            other = 3 - victim
            procs[victim].send_signal(signal.SIGKILL)
            procs[victim].wait(timeout=10)
            before = read_journal(outs[victim] / "journal.jsonl").records
            (start,) = [r for r in before if r["kind"] == "start"]
            pids = {int(k): v for k, v in start["sim_pids"].items()}
            assert list(pids) == [victim] and sim_alive(pids[victim], victim), \
                "the killed agent's vehicle-sim flies on"
            found_before = [(r["target"], r["t_s"]) for r in before
                            if r["kind"] == "detection"]
            assert found_before
            resumed = subprocess.run(
                [sys.executable, "-m", "gcs.cli", "agent", "--resume", str(outs[victim])],
                capture_output=True, text=True, timeout=400, env=child_env(), cwd=ROOT)
            procs[other].wait(timeout=400)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
            for f in logs.values():
                f.close()
            for vid, pid in pids.items():
                if sim_alive(pid, vid):
                    subprocess.run(["kill", "-9", str(pid)], check=False)
    log = resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert resumed.returncode == 0, log
    assert "Traceback" not in resumed.stderr
    assert procs[other].returncode == 0, (tmp_path / f"agent{other}.log").read_text()[-3000:]
    r1 = json.loads((outs[victim] / "report.json").read_text())
    r2 = json.loads((outs[other] / "report.json").read_text())
    (run1,), (run2,) = r1["vehicle_runs"], r2["vehicle_runs"]
    for run in (run1, run2):
        assert run["error"] is None and run["landed_at_end"] and not run["armed_at_end"], run
    assert len(r1["run"]["resumed"]) == 1
    own1 = {(d["target"], d["t_s"]) for d in run1["detections"]}
    for key, t_s in found_before:  # journaled before the kill: kept, with their times
        assert any(k == key and abs(t - t_s) < 1e-9 for k, t in own1), (key, own1)
    # the team finds every target, each counted once, and the resumed agent heard its peer
    assert r1["targets_found"] == r1["targets_total"] == 6, log
    assert sorted(f["target"] for f in r1["found"]) == list(range(6))
    assert run1["peer_bus"]["received"] > 0
    own2 = {d["target"] for d in run2["detections"]}
    assert {k for k, _ in own1} | own2 == set(range(6))
