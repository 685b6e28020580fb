"""``gcs scene``: write a generated scene file, or describe one.

```
gcs scene generate --generator intertidal --seed 3 [--param key=value ...] -o scene.npz
gcs scene generate missions/scene1.toml [--seed S] [--param key=value ...] -o scene.npz
gcs scene info scene.npz
```

``--param`` values are read as TOML values (``n_targets=12``, ``slope=0.005``,
``prior_mode="rough"``); a value that is not valid TOML is taken as a bare string
(``prior_mode=rough``, ``dem=flat.npy``). With a mission file, ``--seed`` and ``--param``
override its ``[scene]`` keys. A relative ``dem`` in a mission file is taken from the
mission's folder; one given with ``--param``, from the current folder.

Handlers return an exit code. Bad input raises :class:`MissionFileError` (mission file),
:class:`SceneFileError` (scene or DEM file) or :class:`GeneratorParamError` (a
``ValueError``; its field is ``--generator``, ``--seed``, ``--param`` or ``--param KEY``).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission._fields import MissionFileError, show
from gcs.mission.generators import GENERATOR_NAMES, GeneratorParamError, generate_scene
from gcs.mission.generators.intertidal import resolve_dem_param
from gcs.mission.scene import Scene, SceneFileError, load_scene, save_scene
from gcs.mission.schema import Mission, load_mission, load_mission_scene


def add_parser(subparsers: Any) -> None:
    """Add ``scene`` (with ``generate`` and ``info``) to an argparse subparsers object."""
    scene = subparsers.add_parser("scene", help="generate or describe scene files (.npz)")
    sub = scene.add_subparsers(dest="scene_command", required=True)
    g = sub.add_parser("generate", help="write a generated scene (.npz)")
    g.add_argument("mission", nargs="?", type=Path,
                   help="mission file (TOML) whose [scene] to write, instead of --generator")
    g.add_argument("--generator", help=f"scene generator ({', '.join(GENERATOR_NAMES)})")
    g.add_argument("--seed", type=int, help="generator seed (default 0, or the mission's)")
    g.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="a generator parameter (repeatable); the value is read as TOML")
    g.add_argument("-o", "--output", type=Path, required=True, help="scene file to write")
    g.set_defaults(func=cmd_scene_generate)
    i = sub.add_parser("info", help="print a scene file's size, cell, targets and prior")
    i.add_argument("scene", type=Path, help="scene file (.npz)")
    i.set_defaults(func=cmd_scene_info)


def parse_param(text: str) -> tuple[str, Any]:
    """``"key=value"`` as ``(key, value)``, the value read as TOML or else a bare string."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise GeneratorParamError("--param", f"expected KEY=VALUE, got {show(text)}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _params(texts: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for text in texts:
        key, value = parse_param(text)
        if key in ("generator", "seed"):
            raise GeneratorParamError("--param", f"use --{key}, not --param {key}=...")
        if key in out:
            raise GeneratorParamError(f"--param {key}", "given twice")
        out[key] = value
    return out


def _generate(generator: str, seed: int, params: dict[str, Any], given: set[str]) -> Scene:
    """Run a generator; an error on a parameter from the command line names its flag."""
    try:
        return generate_scene(generator, seed, params)
    except GeneratorParamError as e:
        if e.param in given:
            raise GeneratorParamError(f"--param {e.param}", e.reason) from None
        if e.param in ("generator", "seed"):
            raise GeneratorParamError(f"--{e.param}", e.reason) from None
        raise


def _mission_scene(mission: Mission, seed: int | None, overrides: dict[str, Any]) -> Scene:
    spec = mission.scene
    if spec.generator is None:
        if seed is not None or overrides:
            raise GeneratorParamError(
                "--param" if overrides else "--seed",
                f"the mission's scene is a file ({spec.file}), not a generator",
            )
        return load_mission_scene(mission)
    params = {**resolve_dem_param(spec.params, mission.path.parent), **overrides}
    try:
        scene = _generate(spec.generator, spec.seed if seed is None else seed, params,
                          set(overrides))
    except GeneratorParamError as e:
        if e.param.startswith("--"):
            raise
        raise MissionFileError(mission.path, f"scene.{e.param}", e.reason) from None
    grid = scene.grid
    for k, v in enumerate(mission.vehicles):
        if not grid.contains(*v.start_xy_m):
            raise MissionFileError(
                mission.path, f"vehicles[{k}].start",
                f"expected a point inside the scene's map [0, {grid.width_m:g}) x "
                f"[0, {grid.height_m:g}) m, got [{v.start_xy_m[0]:g}, {v.start_xy_m[1]:g}]",
            )
    return scene


def _write(scene: Scene, path: Path) -> None:
    try:
        save_scene(scene, path)
    except OSError as e:
        raise SceneFileError(path, "file", f"could not be written: {e.strerror or e}") from None


def cmd_scene_generate(args: argparse.Namespace) -> int:
    """``gcs scene generate``: write the scene of a generator or of a mission file."""
    overrides = _params(list(args.param))
    if args.mission is not None:
        if args.generator is not None:
            raise GeneratorParamError(
                "--generator", "give a mission file or --generator, not both"
            )
        scene = _mission_scene(load_mission(args.mission), args.seed, overrides)
    else:
        if args.generator is None:
            raise GeneratorParamError("--generator", "missing; give --generator or a mission file")
        seed = 0 if args.seed is None else args.seed
        scene = _generate(args.generator, seed, overrides, set(overrides))
    _write(scene, args.output)
    rows, cols = scene.prior.shape
    print(f"wrote {args.output}: {cols} x {rows} cells of {scene.cell_m:g} m, "
          f"{len(scene.targets_xy_m)} targets")
    return 0


def _stats(a: np.ndarray) -> str:
    return f"min {a.min():.4g}, mean {a.mean():.4g}, max {a.max():.4g}"


def info_lines(scene: Scene) -> list[str]:
    """A human description of a scene: size, cell, targets, starts, prior and elevation."""
    rows, cols = scene.prior.shape
    grid = scene.grid
    p = scene.prior / scene.prior.sum()
    ranked = np.sort(p.ravel())[::-1]
    top = float(ranked[: max(1, ranked.size // 10)].sum())
    lines = [
        f"name: {scene.name or '(none)'}",
        f"size: {cols} x {rows} cells, {grid.width_m:g} m x {grid.height_m:g} m "
        f"({grid.width_m * grid.height_m:g} m^2)",
        f"cell: {scene.cell_m:g} m",
        f"targets: {len(scene.targets_xy_m)}",
        f"prior (normalised to sum 1): {_stats(p)}; top 10% of cells hold {top:.1%}",
    ]
    if len(scene.targets_xy_m):
        ij = [grid.cell_of(float(x), float(y)) for x, y in scene.targets_xy_m]
        at = np.array([p[i, j] for i, j in ij])
        lines.append(f"prior at targets: mean {at.mean() * p.size:.3g} x uniform")
    if scene.starts_xy_m is not None:
        starts = ", ".join(f"[{x:g}, {y:g}]" for x, y in scene.starts_xy_m)
        lines.append(f"starts: {len(scene.starts_xy_m)}: {starts}")
    if scene.elevation_m is not None:
        lines.append(f"elevation (m): {_stats(scene.elevation_m)}")
    return lines


def cmd_scene_info(args: argparse.Namespace) -> int:
    """``gcs scene info``: print :func:`info_lines` of a scene file."""
    print("\n".join(info_lines(load_scene(args.scene))))
    return 0
