"""Reading a scene file (``.npz``) for the ground truth the simulated camera sees.

The format is the project's public scene format (see the README): ``prior`` (H, W),
``cell_size`` (scalar, metres), ``targets`` (K, 2) of [x_m, y_m] in ENU metres from the
map's lower-left corner, optional ``elevation`` (H, W), ``starts`` (n, 2) and ``name``.
The map covers [0, W*c) x [0, H*c). This module reads it on its own (``vehicle_sim``
never imports ``gcs``) and checks what the simulator relies on.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

KNOWN_ARRAYS = frozenset({"prior", "cell_size", "targets", "elevation", "starts", "name"})


class SceneError(ValueError):
    """A scene file that cannot be used; names the file, the array and what was expected."""

    def __init__(self, path: str, field: str, reason: str) -> None:
        super().__init__(f"{path}: {field}: {reason}")
        self.path = path
        self.field = field
        self.reason = reason


@dataclass(frozen=True, kw_only=True)
class SceneTruth:
    """What the simulator needs from a scene: its bounds, targets and suggested starts."""

    name: str
    cell_m: float
    rows: int
    cols: int
    targets_xy_m: np.ndarray
    starts_xy_m: np.ndarray
    elevation_m: np.ndarray | None = None

    @property
    def width_m(self) -> float:
        return self.cols * self.cell_m

    @property
    def height_m(self) -> float:
        return self.rows * self.cell_m

    def ground_m(self, x_m: float, y_m: float) -> float:
        """Terrain elevation at a scene point (0 without an elevation array)."""
        if self.elevation_m is None:
            return 0.0
        j = min(max(int(x_m // self.cell_m), 0), self.cols - 1)
        i = min(max(int(y_m // self.cell_m), 0), self.rows - 1)
        return float(self.elevation_m[i, j])


def load_scene(path: str | Path) -> SceneTruth:
    """Load and check a scene file; raises :class:`SceneError` naming the bad array."""
    p = str(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise SceneError(p, "file", "no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise SceneError(p, "file", f"not a readable .npz scene ({e})") from None
    for name in ("prior", "cell_size", "targets"):
        if name not in arrays:
            raise SceneError(p, name, "required array is missing")
    extra = sorted(set(arrays) - KNOWN_ARRAYS)
    if extra:
        raise SceneError(p, extra[0], f"unknown array (expected only {sorted(KNOWN_ARRAYS)})")
    prior = arrays["prior"]
    if prior.ndim != 2 or min(prior.shape) < 1:
        raise SceneError(p, "prior", f"expected a 2-D (H, W) array, got shape {prior.shape}")
    rows, cols = prior.shape
    cell_m = _cell_size(p, arrays["cell_size"])
    w_m, h_m = cols * cell_m, rows * cell_m
    targets = _points(p, "targets", arrays["targets"], w_m, h_m)
    starts = _points(p, "starts", arrays.get("starts", np.zeros((0, 2))), w_m, h_m)
    elevation = arrays.get("elevation")
    if elevation is not None:
        if elevation.shape != prior.shape or not np.issubdtype(elevation.dtype, np.number):
            raise SceneError(p, "elevation", f"expected a numeric {prior.shape} array")
        elevation = elevation.astype(np.float64)
        if not np.isfinite(elevation).all():
            raise SceneError(p, "elevation", "expected finite metres, found NaN or inf")
    name = str(arrays["name"]) if "name" in arrays else Path(p).stem
    return SceneTruth(
        name=name, cell_m=cell_m, rows=rows, cols=cols, targets_xy_m=targets,
        starts_xy_m=starts, elevation_m=elevation,
    )


def _cell_size(path: str, a: np.ndarray) -> float:
    if a.size != 1 or not np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_:
        raise SceneError(path, "cell_size", "expected a scalar number of metres")
    c = float(a.reshape(()))
    if not (np.isfinite(c) and c > 0):
        raise SceneError(path, "cell_size", f"expected a positive number of metres, got {c}")
    return c


def _points(path: str, field: str, a: np.ndarray, w_m: float, h_m: float) -> np.ndarray:
    if not np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_:
        raise SceneError(path, field, "expected numbers")
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise SceneError(path, field, f"expected an (n, 2) array of [x_m, y_m], got {a.shape}")
    pts = a.astype(np.float64)
    if not np.isfinite(pts).all():
        raise SceneError(path, field, "expected finite metres, found NaN or inf")
    off = (pts[:, 0] < 0) | (pts[:, 0] >= w_m) | (pts[:, 1] < 0) | (pts[:, 1] >= h_m)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise SceneError(path, field, f"point {k} {pts[k].tolist()} is off the "
                         f"[0, {w_m:g}) x [0, {h_m:g}) m map")
    return pts
