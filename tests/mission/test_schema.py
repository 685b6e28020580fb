"""Mission TOML files: good files load, every bad one names the file, the field and the fix."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest

from gcs.mission import (
    Mission,
    MissionFileError,
    SceneFileError,
    SceneSpec,
    SimSpec,
    VehicleSpec,
    blobs,
    load_mission,
    load_mission_scene,
    save_scene,
)
from gcs.planner.config import SearchSettings

MISSION = """\
[mission]
name = "demo"
time_budget_s = 3600.0
"""
SCENE = """\
[scene]
generator = "blobs"
seed = 1
width_m = 60
height_m = 40
"""
SEARCH = """\
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
"""
SIM = """\
[sim]
seed = 7
dt_s = 0.1
"""
VEHICLES = """\
[[vehicles]]
id = 1
start = [10.0, 0.5]

[[vehicles]]
id = 2
start = [20, 0.5]
"""
BASE = "\n".join([MISSION, SCENE, SEARCH, SIM, VEHICLES])


def _write(tmp_path: Path, text: str, name: str = "mission.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _edit(*pairs: tuple[str, str]) -> str:
    text = BASE
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def test_good_file_loads(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE)
    mission = load_mission(path)
    assert mission.path == path
    assert mission.name == "demo"
    assert mission.time_budget_s == 3600.0
    assert mission.scene == SceneSpec(
        file=None, generator="blobs", seed=1, params={"width_m": 60, "height_m": 40}
    )
    assert mission.search == SearchSettings()
    assert mission.sim == SimSpec(seed=7, dt_s=0.1)
    assert mission.vehicles == (
        VehicleSpec(id=1, start_xy_m=(10.0, 0.5)),
        VehicleSpec(id=2, start_xy_m=(20.0, 0.5)),
    )
    assert isinstance(mission.vehicles[1].start_xy_m[0], float)


def test_integers_for_numbers_become_floats_and_defaults_apply(tmp_path: Path) -> None:
    text = _edit(
        ("time_budget_s = 3600.0", "time_budget_s = 600"),
        ("vmax_mps = 2.0", "vmax_mps = 3\ndiscount = 1\nn_rays = 16\naction_selection = 'top'"),
        (SIM, ""),
    )
    mission = load_mission(_write(tmp_path, text))
    assert mission.time_budget_s == 600.0 and isinstance(mission.time_budget_s, float)
    assert mission.search.vmax_mps == 3.0 and isinstance(mission.search.vmax_mps, float)
    assert mission.search.discount == 1.0 and isinstance(mission.search.discount, float)
    assert mission.search.n_rays == 16
    assert mission.search.action_selection == "top"
    assert mission.search.step_s == SearchSettings().step_s
    assert mission.sim == SimSpec()


def test_generated_scene_and_starts(tmp_path: Path) -> None:
    mission = load_mission(_write(tmp_path, BASE))
    scene = load_mission_scene(mission)
    assert scene.prior.shape == (40, 60)
    np.testing.assert_array_equal(scene.prior, blobs(1, width_m=60, height_m=40).prior)


def test_scene_file_relative_to_mission_folder(tmp_path: Path) -> None:
    folder = tmp_path / "missions"
    folder.mkdir()
    scene = blobs(3, width_m=50, height_m=30)
    save_scene(scene, folder / "flat.npz")
    path = _write(folder, _edit((SCENE, '[scene]\nfile = "flat.npz"\n')))
    mission = load_mission(path)
    assert mission.scene.file == folder / "flat.npz"
    assert mission.scene.generator is None
    loaded = load_mission_scene(mission)
    assert loaded.prior.tobytes() == scene.prior.tobytes()
    assert loaded.targets_xy_m.tobytes() == scene.targets_xy_m.tobytes()


def test_bad_scene_file_gives_scene_file_error(tmp_path: Path) -> None:
    (tmp_path / "bad.npz").write_text("not a zip")
    mission = load_mission(_write(tmp_path, _edit((SCENE, '[scene]\nfile = "bad.npz"\n'))))
    with pytest.raises(SceneFileError) as info:
        load_mission_scene(mission)
    assert str(info.value).startswith(f"{tmp_path / 'bad.npz'}: file: ")


@pytest.mark.parametrize(
    ("x", "y", "k"), [(60.0, 0.5, 1), (-0.1, 1.0, 0), (1.0, 40.0, 1), (1.0, 1e9, 0)]
)
def test_start_outside_scene(tmp_path: Path, x: float, y: float, k: int) -> None:
    old = "start = [20, 0.5]" if k == 1 else "start = [10.0, 0.5]"
    path = _write(tmp_path, _edit((old, f"start = [{x}, {y}]")))
    mission = load_mission(path)
    with pytest.raises(MissionFileError) as info:
        load_mission_scene(mission)
    assert str(info.value).startswith(f"{path}: vehicles[{k}].start: ")
    assert "inside the scene's map [0, 60) x [0, 40) m" in str(info.value)


def test_generator_errors_become_mission_errors(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE)
    mission = load_mission(path)
    bad = dataclasses.replace(
        mission, scene=dataclasses.replace(mission.scene, params={"n_blobs": 0})
    )
    with pytest.raises(MissionFileError) as info:
        load_mission_scene(bad)
    assert str(info.value).startswith(f"{path}: scene.n_blobs: expected an integer from 1")


# (edits to BASE, dotted field, fragment of the reason)
BAD = [
    ([('name = "demo"', 'name = "demo')], "line 2", "TOML syntax error"),
    ([("[sim]", "[sim")], "line 18", "TOML syntax error"),
    ([("seed = 7", "seed = 7\nseed = 8")], "line 20", "TOML syntax error"),
    ([(MISSION, "")], "mission", "missing required table; expected a [mission] table"),
    ([(SCENE, "")], "scene", "missing required table; expected a [scene] table"),
    ([(SEARCH, "")], "search", "missing required table; expected a [search] table"),
    ([(VEHICLES, "")], "vehicles", "missing; expected at least one [[vehicles]]"),
    ([(VEHICLES, ""), (MISSION, "vehicles = []\n" + MISSION)], "vehicles", "got none"),
    ([(VEHICLES, "[vehicles]\nid = 1\n")], "vehicles", "expected an array of tables"),
    ([(VEHICLES, ""), (MISSION, "vehicles = [1, 2]\n" + MISSION)], "vehicles", "got [1, 2]"),
    ([(MISSION, "mission = 3\n")], "mission", "expected a table [mission], got 3"),
    ([(SIM, ""), (MISSION, "sim = 1\n" + MISSION)], "sim", "expected a table [sim], got 1"),
    ([(SIM, SIM + "\n[serach]\nx = 1\n")], "serach", "did you mean 'search'?"),
    (
        [(SIM, SIM + "\n[extra]\nx = 1\n")],
        "extra",
        "unknown table; expected one of [mission], [scene], [search], [sim], [run], [safety], "
        "[network], [zenoh], [[vehicles]]",
    ),
    (
        [("time_budget_s = 3600.0\n", "")],
        "mission.time_budget_s",
        "missing required key; expected a positive number of seconds",
    ),
    ([('name = "demo"\n', "")], "mission.name", "missing required key"),
    ([("time_budget_s = 3600.0", "time_budget_s = -1")], "mission.time_budget_s", "got -1"),
    ([("time_budget_s = 3600.0", "time_budget_s = 0")], "mission.time_budget_s", "positive"),
    ([("time_budget_s = 3600.0", "time_budget_s = true")], "mission.time_budget_s", "got true"),
    ([("time_budget_s = 3600.0", 'time_budget_s = "1h"')], "mission.time_budget_s", 'got "1h"'),
    ([("time_budget_s = 3600.0", "time_budget_s = inf")], "mission.time_budget_s", "got inf"),
    ([('name = "demo"', "name = 3")], "mission.name", "expected a non-empty string, got 3"),
    ([('name = "demo"', 'name = ""')], "mission.name", 'expected a non-empty string, got ""'),
    ([('name = "demo"', 'name = "d"\ntime_budget = 1')], "mission.time_budget", "time_budget_s"),
    ([("vmax_mps = 2.0", "vmax = 2.0")], "search.vmax", "did you mean 'vmax_mps'?"),
    ([("vmax_mps = 2.0", "vmax_mps = -1")], "search.vmax_mps",
     "positive number of m/s, at most 100, got -1"),
    ([("vmax_mps = 2.0", "vmax_mps = true")], "search.vmax_mps", "got true"),
    ([("vmax_mps = 2.0", "vmax_mps = nan")], "search.vmax_mps", "got nan"),
    ([("vmax_mps = 2.0", "vmax_mps = inf")], "search.vmax_mps", "got inf"),
    ([("vmax_mps = 2.0", 'vmax_mps = "2"')], "search.vmax_mps", 'got "2"'),
    (
        [("vmax_mps = 2.0\n", "")],
        "search.vmax_mps",
        "missing required key; expected a positive number of m/s",
    ),
    ([("sensor_side_m = 5.0\n", "")], "search.sensor_side_m", "missing required key"),
    ([('planner = "lookahead"\n', "")], "search.planner", "missing required key"),
    ([('planner = "lookahead"', 'planner = "greedy"')], "search.planner", "one of lookahead"),
    ([('planner = "lookahead"', "planner = 1")], "search.planner", "got 1"),
    ([("lookahead_steps = 5", "lookahead_steps = 5.0")], "search.lookahead_steps", "got 5.0"),
    ([("lookahead_steps = 5", "lookahead_steps = 9")], "search.lookahead_steps", "1 to 8"),
    ([("lookahead_steps = 5", "lookahead_steps = true")], "search.lookahead_steps", "got true"),
    ([("amax_mps2 = 2.0", "amax_mps2 = 0")], "search.amax_mps2", "m/s^2, at most 100, got 0"),
    (
        [("amax_mps2 = 2.0", "amax_mps2 = 2.0\ndetection_probability = true")],
        "search.detection_probability",
        "expected a probability in (0, 1], got true",
    ),
    (
        [("amax_mps2 = 2.0", "amax_mps2 = 2.0\ndetection_probability = 1.5")],
        "search.detection_probability",
        "got 1.5",
    ),
    ([("amax_mps2 = 2.0", "amax_mps2 = 2.0\nn_rays = 32.0")], "search.n_rays", "got 32.0"),
    (
        [("amax_mps2 = 2.0", "amax_mps2 = 2.0\naction_selection = 'best'")],
        "search.action_selection",
        "one of peaks, top",
    ),
    (
        [("amax_mps2 = 2.0", "amax_mps2 = 2.0\nmin_gain_fraction = 1")],
        "search.min_gain_fraction",
        "[0, 1), got 1",
    ),
    ([("width_m = 60", 'width_m = 60\nfile = "x.npz"')], "scene", "got both"),
    ([(SCENE, "[scene]\nseed = 1\n")], "scene", "got neither"),
    ([(SCENE, "[scene]\n")], "scene", "expected exactly one of scene.file or scene.generator"),
    ([(SCENE, '[scene]\nfile = "nope.npz"\n')], "scene.file", "scene file not found"),
    ([(SCENE, "[scene]\nfile = 3\n")], "scene.file", "got 3"),
    ([(SCENE, '[scene]\nfile = "nope.npz"\nseed = 2\n')], "scene.seed", "expected one of file"),
    ([('generator = "blobs"', 'generator = "blbs"')], "scene.generator", "did you mean 'blobs'"),
    ([('generator = "blobs"', 'generator = "tidal"')], "scene.generator", "one of blobs"),
    ([('generator = "blobs"', "generator = 1")], "scene.generator", "got 1"),
    ([("width_m = 60", "width_m = -5")], "scene.width_m", "positive number of metres, got -5"),
    ([("width_m = 60", "width_m = true")], "scene.width_m", "got true"),
    ([("width_m = 60", "wdth_m = 60")], "scene.wdth_m", "did you mean 'width_m'?"),
    ([("width_m = 60", "width_m = 60\nn_blobs = 2.5")], "scene.n_blobs", "got 2.5"),
    ([("seed = 1", "seed = -1")], "scene.seed", "expected a non-negative integer, got -1"),
    ([("seed = 1", "seed = 1.5")], "scene.seed", "got 1.5"),
    ([("dt_s = 0.1", "dt_s = 2.0")], "sim.dt_s", "at most 1, got 2.0"),
    ([("dt_s = 0.1", "dt_s = 0")], "sim.dt_s", "positive number of seconds"),
    ([("dt_s = 0.1", "dt_s = false")], "sim.dt_s", "got false"),
    ([("seed = 7", "seed = 7.0")], "sim.seed", "expected a non-negative integer, got 7.0"),
    ([("seed = 7", "seed = -3")], "sim.seed", "got -3"),
    ([("seed = 7", "sed = 7")], "sim.sed", "did you mean 'seed'?"),
    ([("id = 2", "id = 1")], "vehicles[1].id", "expected a unique id, got 1 again"),
    ([("id = 1", "id = 0")], "vehicles[0].id", "expected an integer from 1 to 250, got 0"),
    ([("id = 2", "id = 251")], "vehicles[1].id", "got 251"),
    ([("id = 2", "id = 2.0")], "vehicles[1].id", "got 2.0"),
    ([("id = 2", "id = true")], "vehicles[1].id", "got true"),
    ([("id = 2\n", "")], "vehicles[1].id", "missing required key"),
    ([("start = [20, 0.5]\n", "")], "vehicles[1].start", "missing required key"),
    ([("start = [20, 0.5]", "strat = [20, 0.5]")], "vehicles[1].strat", "did you mean 'start'?"),
    ([("start = [20, 0.5]", "start = [20]")], "vehicles[1].start", "two finite numbers, got [20]"),
    ([("start = [20, 0.5]", "start = [1, 2, 3]")], "vehicles[1].start", "got [1, 2, 3]"),
    ([("start = [20, 0.5]", 'start = [1, "2"]')], "vehicles[1].start", 'got [1, "2"]'),
    ([("start = [20, 0.5]", "start = [true, 2]")], "vehicles[1].start", "got [true, 2]"),
    ([("start = [20, 0.5]", "start = [nan, 2]")], "vehicles[1].start", "got [nan, 2]"),
    ([("start = [20, 0.5]", "start = 5")], "vehicles[1].start", "expected [x_m, y_m]"),
    ([("start = [20, 0.5]", "start = {x = 1, y = 2}")], "vehicles[1].start", "got a table"),
]


@pytest.mark.parametrize(("edits", "field", "fragment"), BAD)
def test_bad_file_names_the_field(
    tmp_path: Path, edits: list[tuple[str, str]], field: str, fragment: str
) -> None:
    path = _write(tmp_path, _edit(*edits))
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    err = info.value
    assert err.path == path
    assert err.field == field
    assert str(err).startswith(f"{path}: {field}: ")
    assert fragment in err.reason


def test_documented_example_message(tmp_path: Path) -> None:
    path = _write(tmp_path, _edit(("vmax_mps = 2.0", "vmax_mps = -1")))
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    assert str(info.value) == (f"{path}: search.vmax_mps: expected a positive number of m/s, "
                               "at most 100, got -1")


def test_relative_path_appears_as_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "missions").mkdir()
    _write(tmp_path / "missions", _edit(("vmax_mps = 2.0", "vmax_mps = -1")), "x.toml")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissionFileError) as info:
        load_mission("missions/x.toml")
    assert str(info.value).startswith("missions/x.toml: search.vmax_mps: ")


def test_syntax_error_quotes_tomllib(tmp_path: Path) -> None:
    path = _write(tmp_path, _edit(('name = "demo"', "name = ")))
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    assert info.value.field == "line 2"
    assert "(at line 2, column" in info.value.reason


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    assert str(info.value) == f"{path}: file: file not found"


def test_directory_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError) as info:
        load_mission(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: file: expected a TOML file")
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(MissionFileError) as info:
        load_mission(path)
    assert str(info.value).startswith(f"{path}: file: expected UTF-8 text")


def test_error_format_and_pickling() -> None:
    err = MissionFileError("missions/x.toml", "vehicles[1].start", "expected [x_m, y_m]")
    assert str(err) == "missions/x.toml: vehicles[1].start: expected [x_m, y_m]"
    assert str(pickle.loads(pickle.dumps(err))) == str(err)


def test_mission_is_frozen(tmp_path: Path) -> None:
    mission = load_mission(_write(tmp_path, BASE))
    assert isinstance(mission, Mission)
    with pytest.raises(dataclasses.FrozenInstanceError):
        mission.name = "other"  # type: ignore[misc]
