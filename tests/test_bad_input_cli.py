"""Bad mission and scene files, tried systematically through the command lines.

Every case must give exactly one line on stderr that names the file and the field and
says what was expected, exit code 2, and no traceback. ``tests/mission/`` checks the
loaders in-process; this table goes through ``gcs simulate``, ``gcs run --sim``,
``gcs agent``, ``gcs scene`` and ``vehicle-sim --scene`` as an operator runs them.

The whole table runs in one extra interpreter (``tests/cli_batch.py`` calls each CLI's
``main(argv)`` with fresh stdout/stderr buffers: one Python start-up instead of one
per case); a handful of the cases also run as their own OS processes
(``python -m gcs.cli``, ``python -m vehicle_sim``), to show the batch sees what an
operator sees.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

MISSION = """\
[mission]
name = "tiny"
time_budget_s = 60.0

[scene]
generator = "blobs"
seed = 2
width_m = 40.0
height_m = 30.0
n_blobs = 2
n_targets = 3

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
start = [15.0, 2.0]
"""
GENERATED_SCENE = MISSION[MISSION.index("[scene]"): MISSION.index("[search]")]
FILE_SCENE = '[scene]\nfile = "s.npz"\n\n'


def _edit(text: str, *pairs: tuple[str, str]) -> str:
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def _good_arrays() -> dict[str, Any]:
    """A 20 x 15 m scene (8 x 6 cells of 2.5 m) with targets and starts."""
    return {
        "prior": np.linspace(0.1, 1.0, 48).reshape(6, 8),
        "cell_size": np.float64(2.5),
        "targets": np.array([[1.0, 1.0], [12.0, 9.0]]),
        "starts": np.array([[2.0, 1.0], [6.0, 1.0]]),
    }


@dataclass(frozen=True)
class Case:
    """One bad input: ``make(tmp)`` writes the files and returns the command line."""

    id: str
    prog: str  # "gcs" or "vehicle-sim"
    make: Callable[[Path], list[str]]
    #: the file named in the line (relative to the case's folder; "": the folder itself;
    #: None: a flag's error, which names no file)
    file: str | None
    #: the field named in the line, as it appears there
    field: str
    #: a fragment of what was expected
    expected: str


# --- builders -------------------------------------------------------------------------

def _mission_file(tmp: Path, text: str, name: str = "m.toml") -> Path:
    path = tmp / name
    path.write_text(text, encoding="utf-8")
    return path


def _npz(tmp: Path, arrays: dict[str, Any], name: str = "s.npz") -> Path:
    path = tmp / name
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def _arrays(**changes: Any) -> dict[str, Any]:
    """The good arrays with some replaced; a value of None drops that array."""
    arrays = _good_arrays()
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    return arrays


def simulate(*edits: tuple[str, str]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["simulate", str(_mission_file(tmp, _edit(MISSION, *edits)))]


def simulate_text(text: str | bytes) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        path = tmp / "m.toml"
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
        return ["simulate", str(path)]

    return make


def _scene_mission(tmp: Path, write_scene: Callable[[Path], None],
                   start: str = "[10.0, 2.0]") -> Path:
    """The mission with ``[scene] file = "s.npz"`` (written by ``write_scene``) and
    vehicle 2 at ``start``."""
    write_scene(tmp / "s.npz")
    text = _edit(MISSION, (GENERATED_SCENE, FILE_SCENE), ("start = [15.0, 2.0]",
                                                          f"start = {start}"))
    return _mission_file(tmp, text)


def _writer(arrays: dict[str, Any] | Callable[[Path], None]) -> Callable[[Path], None]:
    if callable(arrays):
        return arrays
    return lambda path: _npz(path.parent, arrays, path.name)


def simulate_scene(arrays: dict[str, Any] | Callable[[Path], None],
                   start: str = "[10.0, 2.0]") -> Callable[[Path], list[str]]:
    return lambda tmp: ["simulate", str(_scene_mission(tmp, _writer(arrays), start))]


def run_sim(*edits: tuple[str, str]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["run", str(_mission_file(tmp, _edit(MISSION, *edits))), "--sim",
                        "--speedup", "10", "--out", str(tmp / "out")]


def run_sim_scene(arrays: dict[str, Any]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["run", str(_scene_mission(tmp, _writer(arrays))), "--sim",
                        "--out", str(tmp / "out")]


def agent(*edits: tuple[str, str]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["agent", "--mission", str(_mission_file(tmp, _edit(MISSION, *edits))),
                        "--vehicle", "1", "--sim", "--out", str(tmp / "out")]


def scene_info(arrays: dict[str, Any] | Callable[[Path], None]) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        _writer(arrays)(tmp / "s.npz")
        return ["scene", "info", str(tmp / "s.npz")]

    return make


def scene_generate(*edits: tuple[str, str]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["scene", "generate", str(_mission_file(tmp, _edit(MISSION, *edits))),
                        "-o", str(tmp / "out.npz")]


def vsim_scene(arrays: dict[str, Any] | Callable[[Path], None]) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        _writer(arrays)(tmp / "s.npz")
        return ["--scene", str(tmp / "s.npz"), "--connect", "udpin:127.0.0.1:0"]

    return make


def _text_file(path: Path) -> None:
    path.write_text("prior = [[1, 2], [3, 4]]\n")


def _npy_file(path: Path) -> None:
    with open(path, "wb") as f:
        np.save(f, np.ones((6, 8)))


def _truncated(path: Path) -> None:
    _npz(path.parent, _good_arrays(), path.name)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _zip_of_junk(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("prior.npy", "not an array")


def _junk_prior_member(path: Path) -> None:
    """cell_size and targets fine, prior.npy not a .npy at all."""
    _npz(path.parent, _arrays(prior=None), path.name)
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("prior.npy", "not an array")


def _directory(path: Path) -> None:
    path.mkdir()


def _absent(path: Path) -> None:
    pass


_NAN_PRIOR = np.ones((6, 8))
_NAN_PRIOR[3, 4] = np.nan
_INF_TARGETS = np.array([[1.0, 1.0], [np.inf, 2.0]])

# --- the table ------------------------------------------------------------------------

C = Case
CASES = [
    # [mission] and friends: missing keys, wrong types, out-of-range numbers
    C("missing-name", "gcs", simulate(('name = "tiny"\n', "")), "m.toml", "mission.name",
      "missing required key; expected a non-empty string"),
    C("missing-budget", "gcs", simulate(("time_budget_s = 60.0\n", "")), "m.toml",
      "mission.time_budget_s", "expected a positive number of seconds"),
    C("budget-string", "gcs", simulate(("time_budget_s = 60.0", 'time_budget_s = "1 min"')),
      "m.toml", "mission.time_budget_s", 'expected a positive number of seconds, got "1 min"'),
    C("budget-zero", "gcs", simulate(("time_budget_s = 60.0", "time_budget_s = 0")), "m.toml",
      "mission.time_budget_s", "expected a positive number of seconds, got 0"),
    C("budget-negative", "gcs", simulate(("time_budget_s = 60.0", "time_budget_s = -60")),
      "m.toml", "mission.time_budget_s", "got -60"),
    C("budget-nan", "gcs", simulate(("time_budget_s = 60.0", "time_budget_s = nan")),
      "m.toml", "mission.time_budget_s", "got nan"),
    C("missing-search-key", "gcs", simulate(("sensor_side_m = 5.0\n", "")), "m.toml",
      "search.sensor_side_m", "missing required key; expected a positive number of metres"),
    C("vmax-inf", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps = inf")), "m.toml",
      "search.vmax_mps", "expected a positive number of m/s, at most 100, got inf"),
    C("vmax-bool", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps = true")), "m.toml",
      "search.vmax_mps", "got true"),
    C("amax-zero", "gcs", simulate(("amax_mps2 = 2.0", "amax_mps2 = 0")), "m.toml",
      "search.amax_mps2", "expected a positive number of m/s^2, at most 100, got 0"),
    C("sensor-negative", "gcs", simulate(("sensor_side_m = 5.0", "sensor_side_m = -5.0")),
      "m.toml", "search.sensor_side_m",
      "expected a positive number of metres, at most 1000, got -5.0"),
    # absurd magnitudes: finite, but they overflowed the planners or hung the simulator
    C("vmax-huge", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps = 1e308")), "m.toml",
      "search.vmax_mps", "at most 100, got 1e+308"),
    C("amax-huge", "gcs", simulate(("amax_mps2 = 2.0", "amax_mps2 = 1e308")), "m.toml",
      "search.amax_mps2", "at most 100, got 1e+308"),
    C("sensor-huge", "gcs", simulate(("sensor_side_m = 5.0", "sensor_side_m = 1e300")),
      "m.toml", "search.sensor_side_m", "at most 1000, got 1e+300"),
    C("step-huge", "gcs", simulate(("sensor_side_m = 5.0", "sensor_side_m = 5.0\n"
                                    "step_s = 1e300")),
      "m.toml", "search.step_s", "expected a positive number of seconds, at most 60"),
    C("tree-too-big", "gcs", simulate(("lookahead_steps = 5", "lookahead_steps = 8\n"
                                       "n_actions = 8")),
      "m.toml", "search", "expected a lookahead tree of at most 1e+08 cells a level"),
    C("tree-too-far", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps = 60")), "m.toml",
      "search", "expected a lookahead tree of at most 1e+08 cells a level"),
    C("dt-tiny", "gcs", simulate(("[[vehicles]]", "[sim]\ndt_s = 1e-300\n\n[[vehicles]]")),
      "m.toml", "sim.dt_s", "at least 0.001 and at most 1, got 1e-300"),
    C("generator-cell-huge", "gcs", simulate(("width_m = 40.0", "width_m = 1e300\n"
                                              "cell_m = 1e299")),
      "m.toml", "scene.cell_m", "expected a positive number of metres, at most 1000"),
    C("steps-float", "gcs", simulate(("lookahead_steps = 5", "lookahead_steps = 2.5")),
      "m.toml", "search.lookahead_steps", "expected an integer from 1 to 8, got 2.5"),
    C("steps-zero", "gcs", simulate(("lookahead_steps = 5", "lookahead_steps = 0")),
      "m.toml", "search.lookahead_steps", "got 0"),
    C("discount-nan", "gcs", simulate(("sensor_side_m = 5.0", "sensor_side_m = 5.0\n"
                                       "discount = nan")),
      "m.toml", "search.discount", "expected a number in (0, 1], got nan"),
    C("dt-nan", "gcs", simulate(("[[vehicles]]", "[sim]\ndt_s = nan\n\n[[vehicles]]")),
      "m.toml", "sim.dt_s",
      "expected a positive number of seconds, at least 0.001 and at most 1, got nan"),
    C("sim-seed-negative", "gcs", simulate(("[[vehicles]]", "[sim]\nseed = -1\n\n[[vehicles]]")),
      "m.toml", "sim.seed", "expected a non-negative integer, got -1"),
    # vehicles: starts off the map, ids
    C("start-east-of-map", "gcs", simulate(("start = [15.0, 2.0]", "start = [45.0, 2.0]")),
      "m.toml", "vehicles[1].start", "expected a point inside the scene's map [0, 40) x [0, 30)"),
    C("start-south-of-map", "gcs", simulate(("start = [5.0, 2.0]", "start = [5.0, -0.5]")),
      "m.toml", "vehicles[0].start", "expected a point inside the scene's map"),
    C("start-nan", "gcs", simulate(("start = [5.0, 2.0]", "start = [nan, 2.0]")), "m.toml",
      "vehicles[0].start", "expected [x_m, y_m], two finite numbers, got [nan, 2.0]"),
    C("start-one-number", "gcs", simulate(("start = [5.0, 2.0]", "start = [5.0]")), "m.toml",
      "vehicles[0].start", "two finite numbers, got [5.0]"),
    C("duplicate-id", "gcs", simulate(("id = 2", "id = 1")), "m.toml", "vehicles[1].id",
      "expected a unique id, got 1 again (also vehicles[0].id)"),
    C("id-zero", "gcs", simulate(("id = 1", "id = 0")), "m.toml", "vehicles[0].id",
      "expected an integer from 1 to 250, got 0"),
    C("id-string", "gcs", simulate(("id = 2", 'id = "2"')), "m.toml", "vehicles[1].id",
      'expected an integer from 1 to 250, got "2"'),
    C("no-vehicles", "gcs", simulate_text(MISSION[: MISSION.index("[[vehicles]]")]), "m.toml",
      "vehicles", "expected at least one [[vehicles]]"),
    # unknown keys, with a did-you-mean
    C("unknown-search-key", "gcs", simulate(("vmax_mps = 2.0", "vmax = 2.0")), "m.toml",
      "search.vmax", "did you mean 'vmax_mps'?"),
    C("unknown-table", "gcs", simulate(("[search]", "[serach]")), "m.toml", "serach",
      "unknown table; expected one of [mission]"),
    C("unknown-vehicle-key", "gcs", simulate(("start = [15.0, 2.0]", "strat = [15.0, 2.0]")),
      "m.toml", "vehicles[1].strat", "did you mean 'start'?"),
    C("unknown-run-key", "gcs", simulate(("[[vehicles]]", "[run]\nsetpoint_rate = 15\n\n"
                                          "[[vehicles]]")),
      "m.toml", "run.setpoint_rate", "did you mean 'setpoint_hz'?"),
    # broken TOML and unreadable files
    C("toml-unclosed-string", "gcs", simulate(('name = "tiny"', 'name = "tiny')), "m.toml",
      "line 2", "TOML syntax error"),
    C("toml-no-value", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps =")), "m.toml", "line 16",
      "TOML syntax error"),
    C("toml-duplicate-key", "gcs", simulate(("vmax_mps = 2.0", "vmax_mps = 2.0\nvmax_mps = 3")),
      "m.toml", "line 17", "TOML syntax error"),
    C("toml-binary", "gcs", simulate_text(b"\xff\xfe[mission]\n"), "m.toml", "file",
      "expected UTF-8 text"),
    C("mission-missing", "gcs", lambda tmp: ["simulate", str(tmp / "nope.toml")], "nope.toml",
      "file", "file not found"),
    C("mission-directory", "gcs", lambda tmp: ["simulate", str(tmp)], "", "file",
      "expected a TOML file, got a directory"),
    C("scene-file-missing", "gcs", simulate((GENERATED_SCENE, '[scene]\nfile = "none.npz"\n\n')),
      "m.toml", "scene.file", "scene file not found"),
    # generator parameters, [run], [network], [zenoh], flight keys
    C("generator-width-zero", "gcs", simulate(("width_m = 40.0", "width_m = 0")), "m.toml",
      "scene.width_m", "expected a positive number of metres, got 0"),
    C("generator-targets-negative", "gcs", simulate(("n_targets = 3", "n_targets = -3")),
      "m.toml", "scene.n_targets", "got -3"),
    C("setpoint-hz-zero", "gcs", simulate(("[[vehicles]]", "[run]\nsetpoint_hz = 0\n\n"
                                           "[[vehicles]]")),
      "m.toml", "run.setpoint_hz", "expected a number of Hz from 10 to 50, got 0"),
    C("min-battery-nan", "gcs", simulate(("[[vehicles]]", "[run]\nmin_battery = nan\n\n"
                                          "[[vehicles]]")),
      "m.toml", "run.min_battery", "expected a charge fraction in [0, 1], got nan"),
    C("search-alt-below-floor", "gcs", simulate(("[[vehicles]]", "[run]\nsearch_alt_m = 2.6\n\n"
                                                 "[[vehicles]]")),
      "m.toml", "run.search_alt_m", "expected a number of metres above home from 5 to 120, "
      "got 2.6"),
    C("camera-fov-retired", "gcs", simulate(("[[vehicles]]", "[run]\ncamera_fov_deg = 90\n\n"
                                             "[[vehicles]]")),
      "m.toml", "run.camera_fov_deg", "no longer read: the search altitude is run.search_alt_m"),
    C("relaunch-not-bool", "gcs", simulate(("[[vehicles]]", "[run]\nrelaunch_after_failsafe = 1"
                                            "\n\n[[vehicles]]")),
      "m.toml", "run.relaunch_after_failsafe", "expected true or false, got 1"),
    C("provision-signing-not-bool", "gcs",
      simulate(("[[vehicles]]", '[run]\nprovision_signing = "yes"\n\n[[vehicles]]')),
      "m.toml", "run.provision_signing", 'expected true or false, got "yes"'),
    C("provision-signing-without-key", "gcs",
      simulate(("[[vehicles]]", "[run]\nprovision_signing = true\n\n[[vehicles]]")),
      "m.toml", "run.provision_signing", "expected a signing key for every vehicle, but "
      "vehicles[0] has none"),
    C("sim-origin-offset-short", "gcs",
      simulate(("id = 1\n", "id = 1\nsim_origin_offset_m = [1.0, 2.0]\n")),
      "m.toml", "vehicles[0].sim_origin_offset_m", "expected [north_m, east_m, down_m] within "
      "10 km, got [1.0, 2.0]"),
    C("sim-photo-interval-zero", "gcs",
      simulate(("id = 1\n", "id = 1\nsim_photo_interval_s = 0\n")),
      "m.toml", "vehicles[0].sim_photo_interval_s", "expected a number of seconds from 0.1 to "
      "3600, got 0"),
    C("rtl-step-too-big", "gcs", simulate(("[[vehicles]]", "[run]\nrtl_alt_step_m = 50\n\n"
                                           "[[vehicles]]")),
      "m.toml", "run.rtl_alt_step_m", "expected a number of metres from 0 to 20, got 50"),
    C("planner-workers-negative", "gcs", simulate(("[[vehicles]]", "[run]\nplanner_workers = "
                                                   "-1\n\n[[vehicles]]")),
      "m.toml", "run.planner_workers", "expected a whole number of processes from 0 to 256, "
      "got -1"),
    C("planner-workers-text", "gcs", simulate(("[[vehicles]]", "[run]\nplanner_workers = "
                                               "\"auto\"\n\n[[vehicles]]")),
      "m.toml", "run.planner_workers", "expected a whole number of processes from 0 to 256, "
      "got \"auto\""),
    C("drop-probability-above-1", "gcs",
      simulate(("[[vehicles]]", "[network]\ndrop_probability = 1.5\n\n[[vehicles]]")),
      "m.toml", "network.drop_probability", "expected a number from 0 to 1, got 1.5"),
    C("latency-negative", "gcs",
      simulate(("[[vehicles]]", "[network]\nlatency_s = -0.1\n\n[[vehicles]]")),
      "m.toml", "network.latency_s", "expected a number of seconds >= 0, got -0.1"),
    C("peer-timeout-zero", "gcs",
      simulate(("[[vehicles]]", "[network]\npeer_timeout_s = 0\n\n[[vehicles]]")),
      "m.toml", "network.peer_timeout_s", "expected a positive number of seconds, got 0"),
    C("link-unknown-vehicle", "gcs",
      simulate(("[[vehicles]]", "[network]\n[[network.links]]\nfrom = 1\nto = 9\n\n"
                                "[[vehicles]]")),
      "m.toml", "network.links[0].to", "expected a vehicle id of this mission (1, 2), got 9"),
    C("zenoh-mode", "gcs", simulate(("[[vehicles]]", '[zenoh]\nmode = "mesh"\n\n[[vehicles]]')),
      "m.toml", "zenoh.mode", "expected one of 'peer', 'client', 'router', got \"mesh\""),
    C("origin-latitude", "gcs", simulate(('name = "tiny"', 'name = "tiny"\n'
                                          "origin = [95.0, 8.5, 400.0]")),
      "m.toml", "mission.origin", "latitude -90..90"),
    C("autopilot", "gcs", simulate(("id = 2", 'id = 2\nautopilot = "px5"')), "m.toml",
      "vehicles[1].autopilot", "expected one of px4, ardupilot, mavsdk, got \"px5\""),
    C("sim-params-nan", "gcs", simulate(("id = 2", "id = 2\nsim_params = { COM_OF_LOSS_T = nan }")),
      "m.toml", "vehicles[1].sim_params", "expected a table of NAME = number"),
    # scene files (.npz) through a mission
    C("npz-prior-1d", "gcs", simulate_scene(_arrays(prior=np.ones(8))), "s.npz", "prior",
      "expected a 2-D (H, W) array"),
    C("npz-prior-nan", "gcs", simulate_scene(_arrays(prior=_NAN_PRIOR)), "s.npz", "prior",
      "expected finite values, got NaN or infinity"),
    C("npz-prior-negative", "gcs", simulate_scene(_arrays(prior=-np.ones((6, 8)))), "s.npz",
      "prior", "expected values >= 0, got a minimum of -1"),
    C("npz-prior-zero", "gcs", simulate_scene(_arrays(prior=np.zeros((6, 8)))), "s.npz",
      "prior", "expected at least one value > 0"),
    C("npz-missing-targets", "gcs", simulate_scene(_arrays(targets=None)), "s.npz", "targets",
      "missing required array"),
    C("npz-targets-outside", "gcs", simulate_scene(_arrays(targets=np.array([[25.0, 1.0]]))),
      "s.npz", "targets", "expected points inside the map [0, 20) x [0, 15) m"),
    C("npz-targets-inf", "gcs", simulate_scene(_arrays(targets=_INF_TARGETS)), "s.npz",
      "targets", "expected finite values"),
    C("npz-targets-3-columns", "gcs", simulate_scene(_arrays(targets=np.zeros((2, 3)))),
      "s.npz", "targets", "expected shape (n, 2)"),
    C("npz-prior-sum-overflows", "gcs", simulate_scene(_arrays(prior=np.full((6, 8), 1e308))),
      "s.npz", "prior", "expected values with a finite sum"),
    C("npz-cell-huge", "gcs", simulate_scene(_arrays(cell_size=np.float64(1e300))), "s.npz",
      "cell_size", "at most 1000, got 1e+300"),
    C("npz-cell-zero", "gcs", simulate_scene(_arrays(cell_size=np.float64(0))), "s.npz",
      "cell_size", "expected a positive finite number of metres, at most 1000, got 0"),
    C("npz-starts-outside", "gcs", simulate_scene(_arrays(starts=np.array([[1.0, 16.0]]))),
      "s.npz", "starts", "expected points inside the map"),
    C("npz-elevation-shape", "gcs", simulate_scene(_arrays(elevation=np.zeros((8, 6)))),
      "s.npz", "elevation", "expected the prior's shape (6, 8)"),
    C("npz-unknown-array", "gcs", simulate_scene(_arrays(priors=np.ones((6, 8)))), "s.npz",
      "priors", "unknown array; expected one of prior"),
    C("npz-text", "gcs", simulate_scene(_text_file), "s.npz", "file",
      "expected a .npz archive"),
    C("npz-single-npy", "gcs", simulate_scene(_npy_file), "s.npz", "file",
      "expected a .npz archive, got a single .npy array"),
    C("npz-truncated", "gcs", simulate_scene(_truncated), "s.npz", "file",
      "expected a .npz archive"),
    C("npz-start-outside-scene", "gcs", simulate_scene(_good_arrays(), "[25.0, 2.0]"),
      "m.toml", "vehicles[1].start", "expected a point inside the scene's map [0, 20) x [0, 15)"),
    # gcs scene info / generate
    C("info-prior-nan", "gcs", scene_info(_arrays(prior=_NAN_PRIOR)), "s.npz", "prior",
      "expected finite values"),
    C("info-zip-of-junk", "gcs", scene_info(_zip_of_junk), "s.npz", "prior",
      "could not be read"),
    C("info-missing", "gcs", scene_info(_absent), "s.npz", "file", "file not found"),
    C("info-directory", "gcs", scene_info(_directory), "s.npz", "file",
      "expected a .npz file, got a directory"),
    C("generate-start-outside", "gcs", scene_generate(("start = [5.0, 2.0]",
                                                       "start = [5.0, 31.0]")),
      "m.toml", "vehicles[0].start", "expected a point inside the scene's map"),
    C("generate-bad-param", "gcs", scene_generate(("n_blobs = 2", "n_blobs = 0")), "m.toml",
      "scene.n_blobs", "expected an integer from 1"),
    # gcs run --sim and gcs agent --sim refuse before any simulator starts
    C("run-budget-inf", "gcs", run_sim(("time_budget_s = 60.0", "time_budget_s = inf")),
      "m.toml", "mission.time_budget_s", "expected a positive number of seconds, got inf"),
    C("run-duplicate-id", "gcs", run_sim(("id = 2", "id = 1")), "m.toml", "vehicles[1].id",
      "expected a unique id"),
    C("run-start-outside", "gcs", run_sim(("start = [15.0, 2.0]", "start = [15.0, 300.0]")),
      "m.toml", "vehicles[1].start", "expected a point inside the scene's map"),
    C("run-npz-prior-negative", "gcs", run_sim_scene(_arrays(prior=-np.ones((6, 8)))), "s.npz",
      "prior", "expected values >= 0"),
    C("run-connection", "gcs", run_sim(("id = 2", 'id = 2\nconnection = "tcp:127.0.0.1:5760"')),
      "m.toml", "vehicles[1].connection", "udp"),
    C("tcp-connection-without-port", "gcs",
      simulate(("id = 2", 'id = 2\nconnection = "tcp:localhost"')),
      "m.toml", "vehicles[1].connection", "expected tcp:HOST:PORT, got 'tcp:localhost'"),
    C("serial-connection-bad-baud", "gcs",
      simulate(("id = 2", 'id = 2\nconnection = "/dev/ttyUSB0,fast"')),
      "m.toml", "vehicles[1].connection", "expected DEVICE,BAUD with a baud rate"),
    C("run-sim-params-string", "gcs", run_sim(("id = 2", 'id = 2\nsim_params = { X = "1" }')),
      "m.toml", "vehicles[1].sim_params", "expected a table of NAME = number"),
    C("agent-setpoint-hz", "gcs", agent(("[[vehicles]]", "[run]\nsetpoint_hz = 1e9\n\n"
                                         "[[vehicles]]")),
      "m.toml", "run.setpoint_hz", "expected a number of Hz from 10 to 50"),
    # vehicle-sim --scene reads the same files on its own
    C("vsim-prior-nan", "vehicle-sim", vsim_scene(_arrays(prior=_NAN_PRIOR)), "s.npz", "prior",
      "expected finite values"),
    C("vsim-prior-negative", "vehicle-sim", vsim_scene(_arrays(prior=-np.ones((6, 8)))),
      "s.npz", "prior", "expected values >= 0"),
    C("vsim-prior-1d", "vehicle-sim", vsim_scene(_arrays(prior=np.ones(8))), "s.npz", "prior",
      "expected a 2-D (H, W) array"),
    C("vsim-missing-targets", "vehicle-sim", vsim_scene(_arrays(targets=None)), "s.npz",
      "targets", "missing required array"),
    C("vsim-targets-outside", "vehicle-sim",
      vsim_scene(_arrays(targets=np.array([[1.0, 1.0], [1.0, 15.0]]))), "s.npz", "targets",
      "expected points inside the map [0, 20) x [0, 15) m"),
    C("vsim-targets-nan", "vehicle-sim", vsim_scene(_arrays(targets=_INF_TARGETS)), "s.npz",
      "targets", "expected finite"),
    C("vsim-cell-negative", "vehicle-sim", vsim_scene(_arrays(cell_size=np.float64(-1))),
      "s.npz", "cell_size", "expected a positive"),
    C("vsim-starts-outside", "vehicle-sim", vsim_scene(_arrays(starts=np.array([[-1.0, 1.0]]))),
      "s.npz", "starts", "expected points inside the map"),
    C("vsim-elevation-nan", "vehicle-sim",
      vsim_scene(_arrays(elevation=np.full((6, 8), np.nan))), "s.npz", "elevation",
      "expected finite"),
    C("vsim-unknown-array", "vehicle-sim", vsim_scene(_arrays(priors=np.ones((6, 8)))),
      "s.npz", "priors", "unknown array"),
    C("vsim-text", "vehicle-sim", vsim_scene(_text_file), "s.npz", "file",
      "expected a .npz archive"),
    C("vsim-single-npy", "vehicle-sim", vsim_scene(_npy_file), "s.npz", "file",
      "expected a .npz archive"),
    C("vsim-truncated", "vehicle-sim", vsim_scene(_truncated), "s.npz", "file",
      "expected a .npz archive"),
    C("vsim-zip-of-junk", "vehicle-sim", vsim_scene(_zip_of_junk), "s.npz", "prior",
      "could not be read"),
    C("vsim-junk-member", "vehicle-sim", vsim_scene(_junk_prior_member), "s.npz", "prior",
      "could not be read"),
    C("vsim-prior-sum-overflows", "vehicle-sim",
      vsim_scene(_arrays(prior=np.full((6, 8), 1e308))), "s.npz", "prior",
      "expected values with a finite sum"),
    C("vsim-cell-huge", "vehicle-sim", vsim_scene(_arrays(cell_size=np.float64(1e300))),
      "s.npz", "cell_size", "at most 1000"),
    C("vsim-targets-complex", "vehicle-sim",
      vsim_scene(_arrays(targets=np.array([[1.0 + 1j, 1.0]]))), "s.npz", "targets",
      "expected numbers, got dtype complex128"),
    C("vsim-start-outside", "vehicle-sim",
      lambda tmp: [*vsim_scene(_good_arrays())(tmp), "--start", "25,1"], None, "--start",
      "expected a point on the 20 x 15 m scene, got '25,1'"),
    C("vsim-missing", "vehicle-sim", vsim_scene(_absent), "s.npz", "file", "file not found"),
    C("vsim-directory", "vehicle-sim", vsim_scene(_directory), "s.npz", "file",
      "expected a .npz file"),
]
#: these also run as their own OS processes
PROCESS_CASES = ("budget-nan", "duplicate-id", "npz-prior-nan", "run-start-outside",
                 "info-zip-of-junk", "vsim-prior-negative", "vsim-single-npy")
BY_ID = {c.id: c for c in CASES}
assert len(BY_ID) == len(CASES), "case ids must be unique"
PREFIX = {"gcs": "gcs: error: ", "vehicle-sim": "vehicle-sim: error: "}


def _problems(case: Case, tmp: Path, rc: Any, stdout: str, stderr: str) -> list[str]:
    """What is wrong with one case's outcome (empty: nothing)."""
    problems = []
    if "Traceback" in stderr:
        problems.append("a traceback")
    if rc != 2:
        problems.append(f"exit code {rc!r}, expected 2")
    lines = stderr.splitlines()
    if len(lines) != 1 or not stderr.endswith("\n"):
        problems.append(f"{len(lines)} lines on stderr, expected exactly one")
    line = lines[0] if lines else ""
    if not line.startswith(PREFIX[case.prog]):
        problems.append(f"the line does not start with {PREFIX[case.prog]!r}")
    if case.file is None:
        named = line.startswith(f"{PREFIX[case.prog]}{case.field}: ")
    else:
        named = f"{tmp / case.file if case.file else tmp}: {case.field}: " in line
    if not named:
        problems.append(f"the line does not name file {case.file!r} and field {case.field!r}")
    if case.expected not in line:
        problems.append(f"the line does not say {case.expected!r}")
    if problems:
        problems.append(f"stderr: {stderr.strip()}\n    stdout: {stdout.strip()}")
    return problems


def _report(results: list[tuple[Case, list[str]]]) -> str:
    bad = [(c, p) for c, p in results if p]
    return f"{len(bad)} of {len(results)} cases failed:\n" + "\n".join(
        f"- {c.id} ({c.prog}): " + "; ".join(p[:-1]) + "\n    " + p[-1] for c, p in bad)


def _case_dirs(root: Path, cases: list[Case]) -> list[tuple[Case, Path, list[str]]]:
    out = []
    for case in cases:
        tmp = root / case.id
        tmp.mkdir()
        out.append((case, tmp, case.make(tmp)))
    return out


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.mark.integration
def test_every_bad_input_is_one_line_naming_the_field(tmp_path: Path) -> None:
    runs = _case_dirs(tmp_path, CASES)
    calls = tmp_path / "calls.json"
    calls.write_text(json.dumps([[case.prog, argv] for case, _, argv in runs]))
    results = tmp_path / "results.json"
    with open(calls, "rb") as stdin:
        proc = subprocess.run([sys.executable, str(ROOT / "tests" / "cli_batch.py"),
                               str(results)], stdin=stdin, capture_output=True, text=True,
                              cwd=ROOT, env=_env(), timeout=600)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(results.read_text())
    assert len(got) == len(runs)
    outcomes = [(case, _problems(case, tmp, r["rc"], r["stdout"], r["stderr"]))
                for (case, tmp, _), r in zip(runs, got, strict=True)]
    assert all(not p for _, p in outcomes), _report(outcomes)


@pytest.mark.integration
@pytest.mark.parametrize("case_id", PROCESS_CASES)
def test_bad_input_as_its_own_process(tmp_path: Path, case_id: str) -> None:
    case = BY_ID[case_id]
    ((_, tmp, argv),) = _case_dirs(tmp_path, [case])
    module = {"gcs": "gcs.cli", "vehicle-sim": "vehicle_sim"}[case.prog]
    proc = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True,
                          text=True, cwd=ROOT, env=_env(), timeout=120)
    problems = _problems(case, tmp, proc.returncode, proc.stdout, proc.stderr)
    assert not problems, _report([(case, problems)])


def test_the_table_is_big_enough() -> None:
    assert len(CASES) >= 30
    assert set(PROCESS_CASES) <= set(BY_ID)
