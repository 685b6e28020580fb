"""Scenes: the map prior, the ground-truth targets and optional extras, and their ``.npz`` file.

Scene file format
=================

A scene file is a NumPy ``.npz`` archive (``numpy.savez`` / ``numpy.savez_compressed``;
object arrays are refused, the file is read with ``allow_pickle=False``). Frames are
ENU metres from the map's lower-left corner: x east, y north. The map has ``H`` rows and
``W`` columns of square cells of side ``c`` metres; cell ``(i, j)`` (row ``i``, column
``j``) covers ``x`` in ``[j*c, (j+1)*c)`` and ``y`` in ``[i*c, (i+1)*c)``, so row 0 is
the southern edge. The map covers ``[0, W*c) x [0, H*c)``.

Arrays (any other array name is refused):

``prior`` (required)
    shape ``(H, W)``, ``H, W >= 1``, integer or float, finite, every value ``>= 0`` and
    at least one value ``> 0``, with a finite sum. Any scale: only ratios matter
    (planners normalise it).
    This is the belief the planners start from.
``cell_size`` (required)
    0-d (scalar) integer or float: the cell side ``c`` in metres, finite, ``> 0`` and at
    most 1000.
``targets`` (required)
    shape ``(K, 2)`` with ``K >= 0`` (use shape ``(0, 2)`` for none), integer or float,
    finite: one row ``[x_m, y_m]`` per ground-truth target, each inside the map
    (``0 <= x < W*c``, ``0 <= y < H*c``). Planners never see these.
``elevation`` (optional)
    shape ``(H, W)``, integer or float, finite: ground elevation in metres per cell.
``starts`` (optional)
    shape ``(n, 2)``, integer or float, finite: suggested vehicle start points
    ``[x_m, y_m]``, each inside the map.
``name`` (optional)
    0-d unicode string array (``numpy.array("name")``): a human-readable scene name.

All numeric arrays are converted to float64 on loading. Booleans and complex numbers are
not numeric here. :func:`save_scene` writes float64 arrays, so ``load_scene(save_scene(s))``
gives back exactly the same values.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission.errors import FieldError
from gcs.planner.grid import Grid

REQUIRED_ARRAYS = ("prior", "cell_size", "targets")
#: the largest cell side (metres); far larger cells put goals so far away that the
#: trajectory maths overflows
MAX_CELL_M = 1000.0
OPTIONAL_ARRAYS = ("elevation", "starts", "name")


class SceneFileError(FieldError):
    """A scene file that cannot be used: ``str(e) == f"{path}: {field}: {reason}"``."""


class _Invalid(Exception):
    """An array that breaks the format; carries the array's name and what was expected."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(name, reason)
        self.name = name
        self.reason = reason


@dataclass(frozen=True, kw_only=True, eq=False)
class Scene:
    """A search scene. Arrays are float64 read-only copies; see the module docstring."""

    #: (H, W) prior intensity >= 0, any scale, not all zero; row i = y, column j = x
    prior: np.ndarray
    cell_m: float
    #: (K, 2) ground-truth target positions [x_m, y_m]; planners never see them
    targets_xy_m: np.ndarray
    #: (H, W) ground elevation in metres
    elevation_m: np.ndarray | None = None
    #: (n, 2) suggested vehicle starts [x_m, y_m]
    starts_xy_m: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        try:
            checked = _check_all(
                {
                    "prior": self.prior,
                    "cell_m": self.cell_m,
                    "targets_xy_m": self.targets_xy_m,
                    "elevation_m": self.elevation_m,
                    "starts_xy_m": self.starts_xy_m,
                },
                names=("prior", "cell_m", "targets_xy_m", "elevation_m", "starts_xy_m"),
            )
        except _Invalid as e:
            raise ValueError(f"{e.name}: {e.reason}") from None
        if not isinstance(self.name, str):
            raise ValueError(f"name: expected a string, got {self.name!r}")
        for key, value in checked.items():
            object.__setattr__(self, key, value)

    @cached_property
    def grid(self) -> Grid:
        rows, cols = self.prior.shape
        return Grid(rows, cols, self.cell_m)


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def _numeric(name: str, value: Any) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise _Invalid(name, f"expected a numeric array, could not convert: {e}") from None
    kind = a.dtype.kind
    if kind not in "iuf":
        raise _Invalid(name, f"expected an integer or float array, got dtype {a.dtype}")
    if not np.all(np.isfinite(a)):
        raise _Invalid(name, "expected finite values, got NaN or infinity")
    return a


def _points(name: str, value: Any, width_m: float, height_m: float) -> np.ndarray:
    a = _numeric(name, value)
    if a.ndim != 2 or a.shape[1] != 2:
        raise _Invalid(name, f"expected shape (n, 2) of [x_m, y_m] rows, got shape {a.shape}")
    x, y = a[:, 0], a[:, 1]
    outside = np.flatnonzero((x < 0) | (x >= width_m) | (y < 0) | (y >= height_m))
    if outside.size:
        k = int(outside[0])
        raise _Invalid(
            name,
            f"expected points inside the map [0, {width_m:g}) x [0, {height_m:g}) m, "
            f"row {k} is [{float(x[k]):g}, {float(y[k]):g}] "
            f"({outside.size} of {a.shape[0]} outside)",
        )
    return a


def _cell(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise _Invalid(name, f"expected a positive finite number of metres, got {value!r}")
    a = _numeric(name, value)
    if a.ndim != 0:
        raise _Invalid(name, f"expected a scalar (0-d array), got shape {a.shape}")
    c = float(a)
    if not 0 < c <= MAX_CELL_M:
        raise _Invalid(name, f"expected a positive finite number of metres, at most "
                             f"{MAX_CELL_M:g}, got {c:g}")
    return c


def _prior(name: str, value: Any) -> np.ndarray:
    a = _numeric(name, value)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise _Invalid(name, f"expected a 2-D (H, W) array with H, W >= 1, got shape {a.shape}")
    if np.any(a < 0):
        raise _Invalid(name, f"expected values >= 0, got a minimum of {float(a.min()):g}")
    if not np.any(a > 0):
        raise _Invalid(name, "expected at least one value > 0, got all zeros")
    with np.errstate(over="ignore"):
        total = float(np.sum(a, dtype=np.float64))
    if not np.isfinite(total):
        raise _Invalid(name, f"expected values with a finite sum (it is normalised to 1), "
                             f"got a sum of {total:g}")
    return a


def _check_all(values: dict[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """Check scene arrays given under attribute keys; ``names`` are the names errors use
    for prior, cell size, targets, elevation and starts. Return float64 read-only arrays.
    """
    n_prior, n_cell, n_targets, n_elev, n_starts = names
    prior = _prior(n_prior, values["prior"])
    cell_m = _cell(n_cell, values["cell_m"])
    height_m, width_m = prior.shape[0] * cell_m, prior.shape[1] * cell_m
    targets = _points(n_targets, values["targets_xy_m"], width_m, height_m)
    out: dict[str, Any] = {
        "prior": _readonly(prior),
        "cell_m": cell_m,
        "targets_xy_m": _readonly(targets),
        "elevation_m": None,
        "starts_xy_m": None,
    }
    if values["elevation_m"] is not None:
        elev = _numeric(n_elev, values["elevation_m"])
        if elev.shape != prior.shape:
            raise _Invalid(
                n_elev, f"expected the prior's shape {prior.shape}, got shape {elev.shape}"
            )
        out["elevation_m"] = _readonly(elev)
    if values["starts_xy_m"] is not None:
        starts = _points(n_starts, values["starts_xy_m"], width_m, height_m)
        out["starts_xy_m"] = _readonly(starts)
    return out


def _read_archive(path: Path) -> dict[str, np.ndarray]:
    """Every array of the archive at ``path``, or SceneFileError; nothing raw escapes."""
    if not path.exists():
        raise SceneFileError(path, "file", "file not found")
    if not path.is_file():
        raise SceneFileError(path, "file", "expected a .npz file, got a directory or device")
    try:
        archive = np.load(path, allow_pickle=False)
    except OSError as e:
        raise SceneFileError(path, "file", f"could not be read: {e.strerror or e}") from None
    except Exception:  # zipfile/numpy raise many types for bad files
        raise SceneFileError(path, "file", "expected a .npz archive, got something else") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise SceneFileError(path, "file", "expected a .npz archive, got a single .npy array")
    arrays: dict[str, np.ndarray] = {}
    with archive:
        for key in archive.files:
            try:
                arrays[key] = archive[key]
            except ValueError as e:
                if "pickle" in str(e):
                    reason = "expected a numeric array, got an object (pickled) array"
                else:
                    reason = f"could not be read: {e}"
                raise SceneFileError(path, key, reason) from None
            except Exception as e:  # corrupt archive members
                raise SceneFileError(path, key, f"could not be read: {e}") from None
            if not isinstance(arrays[key], np.ndarray):
                raise SceneFileError(path, key, "could not be read: expected a .npy array member")
    return arrays


def _scene_name(path: Path, arrays: dict[str, np.ndarray]) -> str:
    if "name" not in arrays:
        return ""
    value = arrays["name"]
    if value.ndim != 0 or value.dtype.kind != "U":
        raise SceneFileError(
            path,
            "name",
            f"expected a 0-d string array, got dtype {value.dtype} shape {value.shape}",
        )
    return str(value)


def load_scene(path: str | PathLike[str]) -> Scene:
    """Read a scene ``.npz`` file (format in the module docstring).

    Raises SceneFileError naming the array (or ``file``) and what was expected.
    """
    p = Path(path)
    arrays = _read_archive(p)
    for key in REQUIRED_ARRAYS:
        if key not in arrays:
            raise SceneFileError(p, key, "missing required array")
    unknown = sorted(set(arrays) - set(REQUIRED_ARRAYS) - set(OPTIONAL_ARRAYS))
    if unknown:
        allowed = ", ".join(REQUIRED_ARRAYS + OPTIONAL_ARRAYS)
        raise SceneFileError(p, unknown[0], f"unknown array; expected one of {allowed}")
    name = _scene_name(p, arrays)
    values = {
        "prior": arrays["prior"],
        "cell_m": arrays["cell_size"],
        "targets_xy_m": arrays["targets"],
        "elevation_m": arrays.get("elevation"),
        "starts_xy_m": arrays.get("starts"),
    }
    try:
        checked = _check_all(values, names=("prior", "cell_size", "targets", "elevation", "starts"))
    except _Invalid as e:
        raise SceneFileError(p, e.name, e.reason) from None
    return Scene(**checked, name=name)


def save_scene(scene: Scene, path: str | PathLike[str]) -> None:
    """Write ``scene`` to ``path`` exactly (no ``.npz`` suffix is added)."""
    arrays: dict[str, np.ndarray] = {
        "prior": np.asarray(scene.prior, dtype=np.float64),
        "cell_size": np.asarray(scene.cell_m, dtype=np.float64),
        "targets": np.asarray(scene.targets_xy_m, dtype=np.float64).reshape(-1, 2),
    }
    if scene.elevation_m is not None:
        arrays["elevation"] = np.asarray(scene.elevation_m, dtype=np.float64)
    if scene.starts_xy_m is not None:
        arrays["starts"] = np.asarray(scene.starts_xy_m, dtype=np.float64).reshape(-1, 2)
    if scene.name:
        arrays["name"] = np.asarray(scene.name, dtype=np.str_)
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
