"""``gcs sitl``: flags, the mission copy (--print-mission), and a real run stopped by
SIGINT."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
from sitl_helpers import FIRST_INSTANCE, connect, require_sitl, wait_message

from gcs.cli import main
from gcs.mission import load_mission, load_mission_scene
from gcs.mission.generators import generate_scene
from gcs.mission.scene import save_scene
from gcs.sitl import instance_ports, port_free
from gcs.sitl_cli import dump_toml

ROOT = Path(__file__).resolve().parents[2]
N = FIRST_INSTANCE

MISSION = """\
# a comment that the copy drops
[mission]
name = "copy-me"
time_budget_s = 60.0
origin = [47.40, 8.55, 450.0]

[scene]
file = "scenes/field.npz"

[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0

[run]
end_action = "land"

[[vehicles]]
id = 4
start = [5.0, 2.0]
sim_params = { COM_OF_LOSS_T = 2.0, "odd key" = 1 }

[[vehicles]]
id = 9
autopilot = "mavsdk"
start = [25.0, 12.0]
connection = "udpin:0.0.0.0:14599"
"""


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def gcs(capsys, monkeypatch):
    """``gcs("sitl", ...)`` in this process (a new interpreter per case costs ~2 s)."""
    def run(*args: str, env: dict | None = None) -> Result:
        for k, v in (env or {}).items():
            monkeypatch.setenv(k, v)
        capsys.readouterr()
        code = main(["sitl", *args])
        out, err = capsys.readouterr()
        return Result(code, out, err)
    return run


@pytest.fixture
def mission_file(tmp_path: Path) -> Path:
    (tmp_path / "m" / "scenes").mkdir(parents=True)
    scene = generate_scene("blobs", 1, {"width_m": 40.0, "height_m": 30.0, "n_blobs": 2,
                                        "n_targets": 2})
    save_scene(scene, tmp_path / "m" / "scenes" / "field.npz")
    path = tmp_path / "m" / "mission.toml"
    path.write_text(MISSION)
    return path


@pytest.mark.parametrize("path", sorted((ROOT / "missions").glob("*.toml")),
                         ids=lambda p: p.name)
def test_dump_toml_round_trips_every_mission(path):
    data = tomllib.loads(path.read_text())
    assert tomllib.loads(dump_toml(data)) == data


def test_dump_toml_round_trips_awkward_values():
    data = {"a": {"s": 'q"uote\\ \n tab\t é', "f": 1e-5, "big": 1e300, "neg": -0.5,
                  "b": False, "lst": [[1, 2], [3.5]], "inline": {"x y": 1, "z": {"w": "v"}},
                  "empty": []}, "t": [{"id": 1, "p": {"K": 2.0}}, {"id": 2}]}
    assert tomllib.loads(dump_toml(data)) == data


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_print_mission_writes_a_valid_mission_with_the_connections(gcs, tmp_path, mission_file,
                                                                   autopilot):
    out = tmp_path / "elsewhere" / "m-sitl.toml"  # another folder: paths must still resolve
    r = gcs(str(mission_file), "--autopilot", autopilot, "--instance", str(N), "--dry-run",
            "--print-mission", str(out), "--out", str(tmp_path / "sitl"))
    assert r.returncode == 0, r.stderr
    copy = load_mission(out)  # the mission loader accepts it...
    load_mission_scene(copy)  # ...and the scene file, moved relative to the copy, is found
    if autopilot == "ardupilot":
        want = {4: f"tcp:127.0.0.1:{5760 + 10 * N}", 9: f"tcp:127.0.0.1:{5770 + 10 * N}"}
        kinds = {4: "ardupilot", 9: "ardupilot"}
    else:
        want = {4: f"udpin:127.0.0.1:{14540 + N}", 9: f"udpin:127.0.0.1:{14541 + N}"}
        kinds = {4: "px4", 9: "mavsdk"}  # mavsdk flies PX4: kept
    assert {v.id: v.connection for v in copy.vehicles} == want
    assert {v.id: v.autopilot for v in copy.vehicles} == kinds
    for v_id, conn in want.items():
        assert f'connection = "{conn}"' in r.stdout
        assert f"vehicle {v_id}:" in r.stdout
    original = load_mission(mission_file)
    assert copy.search == original.search and copy.run == original.run
    assert copy.origin == original.origin
    assert copy.vehicles[0].sim_params == original.vehicles[0].sim_params
    assert f"wrote {out}" in r.stdout
    assert not (tmp_path / "sitl").exists()  # --dry-run started nothing


@pytest.mark.parametrize("flags,names", [
    (["--speedup", "fast"], "--speedup"),
    (["--speedup", "0"], "--speedup"),
    (["--speedup", "500"], "--speedup"),
    (["--autopilot", "inav"], "--autopilot"),
    (["--autopilot", "px4", "--udp"], "--udp"),
    (["--instance", "-1"], "--instance"),
    (["--instance", "x"], "--instance"),
    (["--autopilot", "px4", "--instance", "9"], "--instance"),
    (["--param", "SIM_WIND_SPD"], "--param"),
    (["--param", "SIM_WIND_SPD=fast"], "--param"),
    (["--param", "lower=1"], "--param"),
])
def test_bad_flags_are_one_line_and_exit_2(gcs, mission_file, flags, names):
    r = gcs(str(mission_file), "--dry-run", *flags)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"gcs: error: {names}")
    assert "Traceback" not in r.stderr


def test_print_mission_refuses_to_overwrite_the_mission(gcs, mission_file):
    r = gcs(str(mission_file), "--dry-run", "--print-mission", str(mission_file))
    assert r.returncode == 2 and "--print-mission" in r.stderr
    assert mission_file.read_text() == MISSION


def test_a_bad_mission_is_one_line_and_exit_2(gcs, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\nname = 3\n")
    r = gcs(str(bad))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and str(bad) in r.stderr


def test_missing_binaries_are_one_line_and_exit_1(gcs, tmp_path, mission_file):
    r = gcs(str(mission_file), "--instance", str(N), "--out", str(tmp_path / "o"),
            env={"GCS_SITL_DIR": str(tmp_path / "none")})
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "GCS_SITL_DIR" in r.stderr


@pytest.mark.sitl
@pytest.mark.parametrize("autopilot,stop", [("px4", signal.SIGINT),
                                            ("ardupilot", signal.SIGTERM)])
def test_gcs_sitl_runs_the_mission_fleet_until_interrupted(tmp_path, mission_file, autopilot,
                                                           stop):
    require_sitl(autopilot)
    out = tmp_path / "m-sitl.toml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sitl", str(mission_file), "--autopilot", autopilot,
         "--speedup", "2", "--instance", str(N), "--out", str(tmp_path / "sitl"),
         "--print-mission", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        lines = _read_until(proc, "Ctrl-C stops them", 30.0)
        assert any("Ctrl-C stops them" in ln for ln in lines), (lines, proc.poll())
        copy = load_mission(out)
        v = copy.vehicles[1]
        m = connect(v.connection)
        try:
            hb = wait_message(m, "HEARTBEAT", 20.0, sysid=v.id)
        finally:
            m.close()
        assert hb is not None, f"no HEARTBEAT from vehicle {v.id} on {v.connection}"
        assert (tmp_path / "sitl" / f"vehicle-{v.id}" / "console.log").is_file()
        proc.send_signal(stop)
        assert proc.wait(15) == 0
        assert "stopping" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    for k in range(2):
        for p in instance_ports(autopilot, N + k):
            assert port_free(p.proto, p.port), p


def _read_until(proc: subprocess.Popen, marker: str, timeout_s: float) -> list[str]:
    """stdout lines up to the one holding ``marker`` (a thread reads: a pipe's buffered
    lines are invisible to select)."""
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True).start()
    got: list[str] = []
    try:
        while marker not in (got[-1] if got else ""):
            got.append(lines.get(timeout=timeout_s))
    except queue.Empty:
        pass
    return got
