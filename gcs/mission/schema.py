"""Mission files: TOML read with the standard library's ``tomllib``.

```toml
[mission]
name = "demo"                 # required, a non-empty string
time_budget_s = 3600.0        # required, a positive number of seconds

[scene]                       # exactly one of file / generator
file = "scene.npz"            # relative to this file's folder (see gcs.mission.scene)
# generator = "blobs"         # or a generator (gcs.mission.generators),
# seed = 1                    #   its seed (a non-negative integer, default 0)
# width_m = 120               #   and its parameters as further keys

[search]                      # gcs.planner.config.SearchSettings fields
planner = "lookahead"         # these five are required, the other fields optional
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0

[sim]                         # optional
seed = 0                      # a non-negative integer, default 0
dt_s = 0.2                    # simulation tick, in [0.001, 1] seconds, default 0.2

[safety]                      # optional: the setpoint envelope (gcs.mission.safety)

[[vehicles]]                  # at least one
id = 1                        # unique integers from 1 to 250
start = [10.0, 0.5]           # [x_m, y_m] inside the scene's map
```

Every error is a :class:`MissionFileError` whose text is ``"{path}: {field}: {reason}"``:
the file as given, the dotted field (``search.vmax_mps``, ``vehicles[1].start``, ``scene``;
``file`` for the file as a whole, ``line N`` for a TOML syntax error) and what was
expected. Integers are accepted for number fields; floats are refused for integer fields;
booleans are never numbers.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from os import PathLike
from pathlib import Path
from typing import Any

from gcs.mission._fields import (
    MissionFileError,
    check_keys,
    integer_field,
    number_field,
    point_field,
    show,
    string_field,
)
from gcs.mission.flight import (
    DEFAULT_ORIGIN,
    RunSpec,
    check_shared_keys,
    parse_origin,
    parse_run,
    parse_vehicle_flight,
)
from gcs.mission.generators import GeneratorParamError, check_generator_params, generate_scene
from gcs.mission.generators.intertidal import resolve_dem_param
from gcs.mission.network import NetworkSpec, ZenohSpec, parse_network, parse_zenoh
from gcs.mission.safety import (
    SafetySpec,
    check_safety_mission,
    check_safety_scene,
    parse_safety,
)
from gcs.mission.scene import Scene, load_scene
from gcs.planner.config import SearchSettings, check_field
from gcs.planner.lookahead import MAX_LEVEL_CELLS, level_cells

TABLES = ("mission", "scene", "search", "sim", "run", "safety", "network", "zenoh", "vehicles")
#: [[vehicles]] is required too, and checked with the vehicles
_REQUIRED_TABLES = {t: f"a [{t}] table" for t in ("mission", "scene", "search")}
_TABLES_SHOWN = ("[mission]", "[scene]", "[search]", "[sim]", "[run]", "[safety]", "[network]",
                 "[zenoh]", "[[vehicles]]")
REQUIRED_SEARCH_KEYS = ("planner", "lookahead_steps", "vmax_mps", "amax_mps2", "sensor_side_m")
MAX_VEHICLE_ID = 250
MAX_DT_S = 1.0
#: a smaller tick would make a simulation of any length run for ever
MIN_DT_S = 0.001
_MISSION_KEYS = {"name": "a non-empty string", "time_budget_s": "a positive number of seconds"}
_MISSION_OPTIONAL = ("origin",)
_VEHICLE_KEYS = {
    "id": f"an integer from 1 to {MAX_VEHICLE_ID}",
    "start": "[x_m, y_m], two finite numbers",
}
_VEHICLE_OPTIONAL = ("autopilot", "connection", "sim_params", "signing_key_file",
                     "sim_link_outages", "sim_origin_offset_m", "sim_photo_interval_s")
#: planners that expand the lookahead tree (gcs.planner.registry)
TREE_PLANNERS = ("lookahead", "lookahead-paper")


@dataclass(frozen=True, kw_only=True)
class VehicleSpec:
    id: int
    start_xy_m: tuple[float, float]
    #: "px4", "ardupilot" or "mavsdk" (gcs.mission.flight)
    autopilot: str = "px4"
    #: the ground side's connection string; None: a free loopback port with --sim
    connection: str | None = None
    sim_params: dict[str, float] = field(default_factory=dict)
    #: this vehicle's MAVLink signing key file, instead of [run]'s (gcs.mission.flight)
    signing_key_file: Path | None = None
    #: --sim fault injection: (start, duration) of simulated time with the link cut
    sim_link_outages: tuple[tuple[float, float], ...] = ()
    #: --sim: the simulated EKF origin relative to the start point (home), NED metres
    sim_origin_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: --sim: the simulated camera also takes a photo this often (s; None: no photos)
    sim_photo_interval_s: float | None = None


@dataclass(frozen=True, kw_only=True)
class SceneSpec:
    """Where the scene comes from: a file (resolved against the mission's folder) or a
    generator with its seed and parameters (exactly one of ``file`` / ``generator``)."""

    file: Path | None
    generator: str | None
    seed: int
    params: dict[str, Any]


@dataclass(frozen=True, kw_only=True)
class SimSpec:
    seed: int = 0
    dt_s: float = 0.2


@dataclass(frozen=True, kw_only=True)
class Mission:
    path: Path
    name: str
    time_budget_s: float
    scene: SceneSpec
    search: SearchSettings
    sim: SimSpec
    vehicles: tuple[VehicleSpec, ...]
    #: WGS84 (lat_deg, lon_deg, alt_m) of the scene origin
    origin: tuple[float, float, float] = DEFAULT_ORIGIN
    run: RunSpec = field(default_factory=RunSpec)
    #: None when the mission has no [network] table: ideal links (gcs.mission.network)
    network: NetworkSpec | None = None
    zenoh: ZenohSpec = field(default_factory=ZenohSpec)
    #: the safety envelope's settings (gcs.mission.safety, gcs.safety)
    safety: SafetySpec = field(default_factory=SafetySpec)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise MissionFileError(path, "file", "file not found") from None
    except IsADirectoryError:
        raise MissionFileError(path, "file", "expected a TOML file, got a directory") from None
    except OSError as e:
        raise MissionFileError(path, "file", f"could not be read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MissionFileError(path, "file", f"expected UTF-8 text: {e}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        where = f"line {m.group(1)}" if m else "file"
        raise MissionFileError(path, where, f"TOML syntax error: {e}") from None


def _table(path: Path, data: Mapping[str, Any], name: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise MissionFileError(path, name, f"expected a table [{name}], got {show(value)}")
    return value


def _parse_mission_table(path: Path, table: dict[str, Any]) -> tuple[str, float]:
    check_keys(path, "mission", table, tuple(_MISSION_KEYS) + _MISSION_OPTIONAL, _MISSION_KEYS)
    name = string_field(path, "mission.name", table["name"], _MISSION_KEYS["name"])
    budget = number_field(
        path,
        "mission.time_budget_s",
        table["time_budget_s"],
        _MISSION_KEYS["time_budget_s"],
        lambda v: v > 0,
    )
    return name, budget


def _parse_scene(path: Path, table: dict[str, Any]) -> SceneSpec:
    has_file, has_generator = "file" in table, "generator" in table
    if has_file == has_generator:
        got = "both" if has_file else "neither"
        raise MissionFileError(
            path, "scene", f"expected exactly one of scene.file or scene.generator, got {got}"
        )
    if has_file:
        check_keys(path, "scene", table, ("file",), {})
        name = string_field(path, "scene.file", table["file"], "a file name (a string)")
        file = path.parent / name
        if not file.is_file():
            raise MissionFileError(path, "scene.file", f"scene file not found: {file}")
        return SceneSpec(file=file, generator=None, seed=0, params={})
    generator = string_field(
        path, "scene.generator", table["generator"], "a generator name (a string)"
    )
    seed = table.get("seed", 0)
    params = {k: v for k, v in table.items() if k not in ("generator", "seed")}
    params = resolve_dem_param(params, path.parent)
    try:
        check_generator_params(generator, seed, params)
    except GeneratorParamError as e:
        raise MissionFileError(path, f"scene.{e.param}", e.reason) from None
    return SceneSpec(file=None, generator=generator, seed=seed, params=params)


def _search_value(path: Path, name: str, value: Any, kind: str) -> Any:
    expected = check_field(name, None) or {"int": "an integer", "str": "a string"}.get(
        kind, "a number"
    )
    field = f"search.{name}"
    if kind == "int":
        return integer_field(path, field, value, expected, lambda v: check_field(name, v) is None)
    if kind == "float":
        return number_field(path, field, value, expected, lambda v: check_field(name, v) is None)
    if kind == "str":
        if not isinstance(value, str) or check_field(name, value) is not None:
            raise MissionFileError(path, field, f"expected {expected}, got {show(value)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise MissionFileError(path, field, f"expected true or false, got {show(value)}")
        return value
    raise MissionFileError(path, field, f"cannot be set from a mission file (type {kind})")


def _parse_search(path: Path, table: dict[str, Any]) -> SearchSettings:
    kinds = {
        f.name: f.type if isinstance(f.type, str) else f.type.__name__
        for f in fields(SearchSettings)
    }
    required = {k: check_field(k, None) or "" for k in REQUIRED_SEARCH_KEYS}
    check_keys(path, "search", table, tuple(kinds), required)
    values = {k: _search_value(path, k, v, kinds[k]) for k, v in table.items()}
    try:
        return SearchSettings(**values)
    except (TypeError, ValueError) as e:
        raise MissionFileError(path, "search", str(e)) from None


def _parse_sim(path: Path, table: dict[str, Any]) -> SimSpec:
    check_keys(path, "sim", table, ("seed", "dt_s"), {})
    seed = integer_field(
        path, "sim.seed", table.get("seed", 0), "a non-negative integer", lambda v: v >= 0
    )
    dt_s = number_field(
        path,
        "sim.dt_s",
        table.get("dt_s", 0.2),
        f"a positive number of seconds, at least {MIN_DT_S:g} and at most {MAX_DT_S:g}",
        lambda v: MIN_DT_S <= v <= MAX_DT_S,
    )
    return SimSpec(seed=seed, dt_s=dt_s)


def _parse_vehicles(path: Path, data: Mapping[str, Any]) -> tuple[VehicleSpec, ...]:
    if "vehicles" not in data:
        raise MissionFileError(path, "vehicles", "missing; expected at least one [[vehicles]]")
    value = data["vehicles"]
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise MissionFileError(
            path, "vehicles", f"expected an array of tables [[vehicles]], got {show(value)}"
        )
    if not value:
        raise MissionFileError(path, "vehicles", "expected at least one [[vehicles]], got none")
    seen: dict[int, int] = {}
    out: list[VehicleSpec] = []
    for k, table in enumerate(value):
        prefix = f"vehicles[{k}]"
        check_keys(path, prefix, table, tuple(_VEHICLE_KEYS) + _VEHICLE_OPTIONAL, _VEHICLE_KEYS)
        vid = integer_field(
            path,
            f"{prefix}.id",
            table["id"],
            f"an integer from 1 to {MAX_VEHICLE_ID}",
            lambda v: 1 <= v <= MAX_VEHICLE_ID,
        )
        if vid in seen:
            raise MissionFileError(
                path,
                f"{prefix}.id",
                f"expected a unique id, got {vid} again (also vehicles[{seen[vid]}].id)",
            )
        seen[vid] = k
        start = point_field(path, f"{prefix}.start", table["start"])
        flight = parse_vehicle_flight(path, prefix, table)
        out.append(VehicleSpec(id=vid, start_xy_m=start, **flight))
    return tuple(out)


def load_mission(path: str | PathLike[str]) -> Mission:
    """Read and check a mission file; raise MissionFileError on the first problem.

    A scene file is only checked for existence here; :func:`load_mission_scene` reads it.
    """
    p = Path(path)
    data = _read_toml(p)
    check_keys(p, "", data, TABLES, _REQUIRED_TABLES, what="table", shown=_TABLES_SHOWN)
    name, budget = _parse_mission_table(p, _table(p, data, "mission"))
    scene = _parse_scene(p, _table(p, data, "scene"))
    search = _parse_search(p, _table(p, data, "search"))
    sim = _parse_sim(p, _table(p, data, "sim"))
    vehicles = _parse_vehicles(p, data)
    mission_table = _table(p, data, "mission")
    origin = (parse_origin(p, mission_table["origin"]) if "origin" in mission_table
              else DEFAULT_ORIGIN)
    run = parse_run(p, _table(p, data, "run"))
    check_shared_keys(p, run, vehicles)
    safety = parse_safety(p, _table(p, data, "safety"))
    check_safety_mission(p, safety, run, [v.start_xy_m for v in vehicles])
    network = (parse_network(p, data["network"], {v.id for v in vehicles})
               if "network" in data else None)
    zenoh = parse_zenoh(p, data.get("zenoh", {}))
    return Mission(
        safety=safety,
        network=network,
        zenoh=zenoh,
        origin=origin,
        run=run,
        path=p,
        name=name,
        time_budget_s=budget,
        scene=scene,
        search=search,
        sim=sim,
        vehicles=vehicles,
    )


def load_mission_scene(mission: Mission) -> Scene:
    """The mission's scene: its file read (SceneFileError) or its generator run
    (MissionFileError on ``scene.<param>``); every vehicle start must be on the map
    (MissionFileError on ``vehicles[k].start``).
    """
    spec = mission.scene
    if spec.file is not None:
        scene = load_scene(spec.file)
    else:
        try:
            scene = generate_scene(spec.generator or "", spec.seed, spec.params)
        except GeneratorParamError as e:
            raise MissionFileError(mission.path, f"scene.{e.param}", e.reason) from None
    grid = scene.grid
    for k, vehicle in enumerate(mission.vehicles):
        x, y = vehicle.start_xy_m
        if not grid.contains(x, y):
            raise MissionFileError(
                mission.path,
                f"vehicles[{k}].start",
                f"expected a point inside the scene's map [0, {grid.width_m:g}) x "
                f"[0, {grid.height_m:g}) m, got [{x:g}, {y:g}]",
            )
    check_tree_size(mission.path, mission.search, scene.cell_m)
    check_safety_scene(mission.path, mission.safety, grid.width_m, grid.height_m,
                       [v.start_xy_m for v in mission.vehicles])
    return scene


def check_tree_size(path: Path, search: SearchSettings, cell_m: float) -> None:
    """Refuse search settings whose lookahead tree would not fit in memory on this
    scene's cells (a MemoryError deep in a flight otherwise)."""
    if search.planner not in TREE_PLANNERS:
        return
    s = search
    cells = level_cells(depth=s.lookahead_steps, n_actions=s.n_actions, step_s=s.step_s,
                        vmax_mps=s.vmax_mps, sensor_side_m=s.sensor_side_m, cell_m=cell_m)
    if cells > MAX_LEVEL_CELLS:
        reach = s.lookahead_steps * s.step_s * s.vmax_mps
        raise MissionFileError(
            path, "search",
            f"expected a lookahead tree of at most {MAX_LEVEL_CELLS:.0e} cells a level, got "
            f"{cells:.2g}: {s.n_actions}^{s.lookahead_steps} edges (n_actions^lookahead_steps)"
            f" over a window reaching {reach:g} m (lookahead_steps x step_s x vmax_mps) on "
            f"{cell_m:g} m cells; lower one of these",
        )
