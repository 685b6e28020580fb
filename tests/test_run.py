"""Acceptance: ``gcs run --sim`` flies missions end to end with real vehicle-sim
processes and sockets on 127.0.0.1 (integration)."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from benchmarks.full_stack import setpoint_times
from gcs.mission import load_mission, load_mission_scene
from gcs.sim import fleet_for, simulate

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]
# the command runs at speedup 10 (about 45 s wall on 2 cores); at 20 the planner
# step's latency (up to 0.6 s of mission time) pushes the working-time gap to 12-16%
SPEEDUP = 10
# three agent and three vehicle-sim processes share the 2 cores: at speedup 10 a
# scheduling stall of 0.1 s wall is the 1 s setpoint loss that trips PX4's offboard
# failsafe, so the demo flies at 5 (about 95 s wall)
CLIENTS_SPEEDUP = 5


def child_env() -> dict[str, str]:
    """The environment for a gcs child process: this checkout first on PYTHONPATH."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))


def zenoh_router(mission_name: str) -> contextlib.AbstractContextManager[str]:
    """A router-mode Zenoh session on a free loopback port, standing in for zenohd;
    yields its endpoint and closes it afterwards (the benchmarks' own)."""
    from benchmarks.scale import router

    return router(mission_name)


def client_tables(endpoint: str) -> str:
    """[network] and [zenoh] tables making every agent a Zenoh client of ``endpoint``."""
    return f'[network]\nbus = "zenoh"\n[zenoh]\nmode = "client"\nconnect = ["{endpoint}"]\n'


def gcs_run(mission: Path, out: Path, speedup: float = SPEEDUP, timeout_s: float = 150):
    return subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
                           "--speedup", str(speedup), "--out", str(out)],
                          capture_output=True, text=True, timeout=timeout_s, env=child_env(),
                          cwd=ROOT)


def demo_variant(tmp: Path, autopilots: dict[int, str]) -> Path:
    text = (ROOT / "missions" / "demo.toml").read_text()
    for vid, ap in autopilots.items():
        text = text.replace(f"id = {vid}\n", f"id = {vid}\nautopilot = \"{ap}\"\n")
    path = tmp / "demo.toml"
    path.write_text(text)
    return path


def two_vehicle_mission(path: Path, name: str, *, budget_s: float = 600.0, tables: str = "",
                        vehicle2: str = "",
                        starts: tuple = ((10.0, 2.5), (30.0, 2.5))) -> Path:
    """A 40 m x 30 m blobs scene with 3 targets and two vehicles (at ``starts``), plus
    ``tables`` (TOML tables before the vehicles) and ``vehicle2`` (extra keys of vehicle 2)."""
    (x1, y1), (x2, y2) = starts
    path.write_text(f"""
[mission]
name = "{name}"
time_budget_s = {budget_s}
[scene]
generator = "blobs"
seed = 3
width_m = 40.0
height_m = 30.0
n_blobs = 2
n_targets = 3
n_starts = 2
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
{tables}
[[vehicles]]
id = 1
start = [{x1!r}, {y1!r}]
[[vehicles]]
id = 2
start = [{x2!r}, {y2!r}]
{vehicle2}
""")
    return path



@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("demo")
    mission = demo_variant(tmp, {2: "ardupilot"})
    out = tmp / "out"
    proc = gcs_run(mission, out)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return mission, out, json.loads((out / "report.json").read_text()), proc


def test_demo_finds_every_target_and_every_vehicle_lands_disarmed(demo):
    _, out, r, proc = demo
    assert r["targets_total"] == 12 and r["targets_found"] == 12
    assert sorted(f["target"] for f in r["found"]) == list(range(12))
    assert {v["autopilot"] for v in r["vehicle_runs"]} == {"px4", "ardupilot"}
    for v in r["vehicle_runs"]:
        assert v["error"] is None, v
        assert v["phase"] == "done" and v["landed_at_end"] and not v["armed_at_end"]
    assert "report:" in proc.stdout
    for name in ("report.md", "map.png", "detections.geojson", "paths.geojson"):
        assert (out / name).stat().st_size > 0
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tlogs_show_setpoints_at_10_hz_or_more_in_every_second_of_the_search(demo):
    _, out, r, _ = demo
    for v in r["vehicle_runs"]:
        t = setpoint_times(out / f"vehicle{v['id']}.tlog")
        assert v["link"]["setpoints_sent"] == len(t)
        # tlog stamps run on mission (simulated) time; the search is [start, end]
        t0 = r["run"]["search_start_tlog_s"]
        t = t[(t >= t0) & (t <= t0 + v["search_end_t_s"])]
        assert len(t) > 1000 and t[-1] - t[0] > 0.9 * v["search_end_t_s"]
        assert len(t) / (t[-1] - t[0]) >= 10.0
        edges = np.arange(t[0], t[-1] - 1.0, 1.0)
        counts = np.searchsorted(t, edges + 1.0) - np.searchsorted(t, edges)
        assert counts.min() >= 10, (v["id"], counts.min())
        assert np.diff(t).max() < 0.5  # and never a gap PX4 would call a lost stream


def test_the_reports_setpoint_intervals_are_the_tlogs(demo):
    """report.json's own accounting of the stream (gcs.deadlines) against the tlog."""
    _, out, r, _ = demo
    assert r["run"]["planner_workers"] == 2 and r["run"]["stream_verdict"] is None
    for v in r["vehicle_runs"]:
        s = v["setpoints"]
        d = np.diff(setpoint_times(out / f"vehicle{v['id']}.tlog"))
        assert s["n"] >= len(d) - 2  # a run per stream start (hold, search)
        assert s["max_s"] == pytest.approx(d.max(), abs=2e-3)
        assert s["p50_s"] == pytest.approx(np.percentile(d, 50), abs=2e-3)
        assert s["p99_s"] == pytest.approx(np.percentile(d, 99), abs=5e-3)
        assert s["gaps_over_0_5_s"] == int((d > 0.5).sum())
        assert s["period_s"] == pytest.approx(1 / 15) and s["tolerance_s"] in (1.0, 3.0)
        assert v["plan_latency"]["n"] == sum(v["plan_modes"].values()) > 0


def test_full_stack_is_within_15_percent_of_gcs_simulate(demo):
    mission_path, _, r, _ = demo
    m = load_mission(mission_path)
    scene = load_mission_scene(m)
    ideal = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                     settings=m.search, vehicles=fleet_for(m, scene, None),
                     time_budget_s=m.time_budget_s, dt_s=m.sim.dt_s, seed=m.sim.seed).metrics
    for key in ("working_time_s", "total_path_length_m"):
        gap = r[key] / ideal[key] - 1.0
        assert abs(gap) <= 0.15, (key, r[key], ideal[key])


def check_position(pos) -> None:
    assert isinstance(pos, list) and len(pos) in (2, 3)
    assert all(isinstance(c, int | float) for c in pos)
    lon, lat = pos[0], pos[1]
    assert -180 <= lon <= 180 and -90 <= lat <= 90
    # RFC 7946 order is [lon, lat]: the mission is near 47.40 N, 8.55 E
    assert abs(lat - 47.398) < 0.01 and abs(lon - 8.546) < 0.01


def check_feature_collection(doc) -> list:
    assert doc["type"] == "FeatureCollection" and isinstance(doc["features"], list)
    for f in doc["features"]:
        assert f["type"] == "Feature" and isinstance(f["properties"], dict)
        g = f["geometry"]
        if g["type"] == "Point":
            check_position(g["coordinates"])
        elif g["type"] == "LineString":
            assert len(g["coordinates"]) >= 2
            for p in g["coordinates"]:
                check_position(p)
        else:
            raise AssertionError(f"unexpected geometry {g['type']}")
    return doc["features"]


def test_geojson_is_valid_wgs84_geojson(demo):
    _, out, r, _ = demo
    dets = check_feature_collection(json.loads((out / "detections.geojson").read_text()))
    paths = check_feature_collection(json.loads((out / "paths.geojson").read_text()))
    assert len(dets) == r["targets_found"]
    assert {f["properties"]["vehicle"] for f in paths} == {1, 2, 3}
    assert all(f["geometry"]["type"] == "Point" for f in dets)


def test_a_vehicle_that_refuses_to_arm_is_reported_and_the_others_fly(tmp_path):
    mission = two_vehicle_mission(tmp_path / "refuse.toml", "refuse", budget_s=400.0,
                                  vehicle2='autopilot = "ardupilot"\n'
                                           'sim_params = { VSIM_ARM_DENY = 1 }\n')
    out = tmp_path / "out"
    proc = gcs_run(mission, out, speedup=10, timeout_s=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    v1, v2 = sorted(r["vehicle_runs"], key=lambda v: v["id"])
    assert v2["phase"] == "failed" and "not ready to arm within" in v2["error"]
    # ArduPilot answers a refused arm FAILED (GCS_Common.cpp handle_command_component_arm_disarm)
    assert "FAILED" in v2["error"] and v2["arm_refusals"] >= 2  # tried again, then given up
    assert "VSIM_ARM_DENY" in v2["error"] and "takeoff" in v2["error"]
    assert not v2["armed_at_end"]
    assert v1["error"] is None and v1["phase"] == "done"
    assert v1["landed_at_end"] and not v1["armed_at_end"] and v1["link"]["setpoints_sent"] > 100
    assert "vehicle 2 (ardupilot): failed" in proc.stdout


@pytest.fixture(scope="module")
def mavsdk_demo(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("demo_mavsdk")
    mission = demo_variant(tmp, {3: "mavsdk"})
    out = tmp / "out"
    # MAVSDK's setpoints take one more hop (its C++ thread, then a Python callback that
    # needs the GIL while the three planners run) before our link stamps them; at speedup
    # 10 a 50 ms wall stall at the search's start (measured: up to 0.55 s of mission time,
    # every vehicle at once) left 9 in a 1-s window, so this demo flies at 5
    proc = gcs_run(mission, out, speedup=CLIENTS_SPEEDUP, timeout_s=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return out, json.loads((out / "report.json").read_text()), proc


def tlog_summary(tlog: Path, sysid: int) -> dict:
    """Who sent the setpoints, and how many detection reports (ACTIVE tracking) arrived."""
    m = mavutil.mavlink_connection(str(tlog))
    setpoint_sources, reports = set(), 0
    while (msg := m.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            setpoint_sources.add(msg.get_srcSystem())
        elif kind == "CAMERA_TRACKING_GEO_STATUS" and msg.get_srcSystem() == sysid \
                and msg.tracking_status & 1:
            reports += 1
    return {"setpoint_sources": setpoint_sources, "reports": reports}


def test_demo_flies_with_a_vehicle_on_the_mavsdk_adapter(mavsdk_demo):
    from gcs.link.adapters.mavsdk_bridge import MAVSDK_SYSID

    out, r, proc = mavsdk_demo
    assert r["targets_total"] == 12 and r["targets_found"] == 12
    assert sorted(f["target"] for f in r["found"]) == list(range(12))
    runs = {v["id"]: v for v in r["vehicle_runs"]}
    assert runs[3]["autopilot"] == "mavsdk" and {runs[1]["autopilot"], runs[2]["autopilot"]} \
        == {"px4"}
    for v in runs.values():
        assert v["error"] is None, v
        assert v["phase"] == "done" and v["landed_at_end"] and not v["armed_at_end"]
    assert "vehicle 3 (mavsdk): done, landed, disarmed" in proc.stdout
    # MAVSDK flew it: its setpoints (its own sysid) are in our tlog, at 10 Hz or more
    link = runs[3]["link"]
    assert link["adapter"]["from_mavsdk"] > 1000 and link["adapter"]["to_mavsdk"] > 1000
    summary = tlog_summary(out / "vehicle3.tlog", 3)
    assert summary["setpoint_sources"] == {MAVSDK_SYSID}
    t = setpoint_times(out / "vehicle3.tlog")
    assert link["setpoints_sent"] == len(t)
    t0 = r["run"]["search_start_tlog_s"]
    t = t[(t >= t0) & (t <= t0 + runs[3]["search_end_t_s"])]
    edges = np.arange(t[0], t[-1] - 1.0, 1.0)
    counts = np.searchsorted(t, edges + 1.0) - np.searchsorted(t, edges)
    assert len(t) > 1000 and counts.min() >= 10
    # every detection report that reached the link is in the tlog, and was read
    n = link["detector"]["reports"]
    assert n > 0 and summary["reports"] == n


def test_agents_in_one_process_talk_only_through_zenoh_on_a_lossy_link(tmp_path):
    """[network] bus = "zenoh": one Zenoh session per agent on loopback; the seeded
    emulator drops 30% at the receiving edge; coverage summaries still get through and
    are merged, and the search still finds every target."""
    mission = two_vehicle_mission(tmp_path / "zenoh.toml", "zenohrun",
                                  tables='[network]\nbus = "zenoh"\ndrop_probability = 0.3\n')
    out = tmp_path / "out"
    proc = gcs_run(mission, out, timeout_s=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == r["targets_total"] == 3
    runs = {v["id"]: v for v in r["vehicle_runs"]}
    for vid, other in ((1, 2), (2, 1)):
        bus, sent = runs[vid]["peer_bus"], runs[other]["peer_bus"]["published"]
        assert runs[vid]["landed_at_end"] and not runs[vid]["armed_at_end"]
        assert bus["malformed"] == 0 and bus["received"] > 0.9 * sent > 0
        assert 0.15 * bus["received"] < bus["emulated_lost"] < 0.45 * bus["received"]
        assert runs[vid]["coverage_merged"] > 0  # covered ground is shared live (the CRDT)




def test_demo_flies_with_every_agent_a_separate_process_in_client_mode_of_a_router(tmp_path):
    """The deployment topology without Docker: a router-mode Zenoh session stands in for
    zenohd; each of the demo's three vehicles has its own `gcs agent --sim` OS process, a
    Zenoh client of the router. The agents hear each other only through it: they share
    covered ground and found targets, and each report counts the team's targets."""
    with zenoh_router("democlients") as endpoint:
        mission = tmp_path / "demo.toml"
        mission.write_text((ROOT / "missions" / "demo.toml").read_text() + "\n"
                           + client_tables(endpoint))
        vids = [v.id for v in load_mission(mission).vehicles]
        procs = {vid: subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "agent", "--mission", str(mission),
             "--vehicle", str(vid), "--sim", "--speedup", str(CLIENTS_SPEEDUP),
             "--out", str(tmp_path / f"out{vid}")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env(),
            cwd=ROOT)
            for vid in vids}
        try:
            results = {vid: p.communicate(timeout=300) for vid, p in procs.items()}
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
    own: dict[int, set[int]] = {}
    reports = {}
    for vid, (out, err) in results.items():
        assert procs[vid].returncode == 0, out[-2000:] + err[-2000:]
        r = reports[vid] = json.loads((tmp_path / f"out{vid}" / "report.json").read_text())
        (run,) = r["vehicle_runs"]
        assert run["landed_at_end"] and not run["armed_at_end"]
        assert run["peer_bus"]["received"] > 0 and run["peer_bus"]["malformed"] == 0
        assert run["coverage_merged"] > 0  # covered ground crosses the router too
        assert run["end_reason"] == "all targets found", run  # its own and its peers'
        own[vid] = {d["target"] for d in run["detections"]}
    n = reports[vids[0]]["targets_total"]
    assert set().union(*own.values()) == set(range(n))
    budget = load_mission(mission).time_budget_s
    for vid, r in reports.items():
        # the team's count: its own detections plus the ones heard from its peers
        assert r["targets_found"] == n and r["working_time_s"] < budget / 2
        heard = [f for f in r["found"] if f["vehicle"] != vid]
        assert {f["target"] for f in heard} == set(range(n)) - own[vid]
        assert all(f["path_length_m"] is None for f in heard)
        assert f"{len(heard)} of them heard from peers" in results[vid][0]
        assert (tmp_path / f"out{vid}" / "report.md").read_text().count("heard from") == \
            len(heard)


def test_ctrl_c_brings_every_vehicle_home_and_stops_the_simulators(tmp_path):
    """SIGINT mid-search: every vehicle returns, lands and disarms, the report is still
    written, the exit code says the operator aborted (130), and no vehicle-sim is left."""
    import signal

    mission = two_vehicle_mission(tmp_path / "abort.toml", "abort", budget_s=3000.0)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim", "--speedup",
         str(SPEEDUP), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=child_env(),
        cwd=ROOT)
    lines = []
    try:
        for line in proc.stdout:  # the plain line log (not a TTY)
            lines.append(line)
            if " search " in line and "found 0/" in line:
                break
        sims = subprocess.run(["pgrep", "-f", f"vehicle_sim.*{out}"], capture_output=True,
                              text=True).stdout.split()
        assert len(sims) == 2  # the pattern below sees the simulators while they run
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = "".join(lines) + rest
    assert proc.returncode == 130, log[-2000:]
    r = json.loads((out / "report.json").read_text())
    for run in r["vehicle_runs"]:
        assert run["end_reason"] == "aborted by the operator", run
        assert run["landed_at_end"] and not run["armed_at_end"]
    ps = subprocess.run(["pgrep", "-f", f"vehicle_sim.*{out}"], capture_output=True, text=True)
    assert ps.stdout.strip() == ""
