"""Reading a scene file (``.npz``) for the ground truth the simulated camera sees.

The format is the project's public scene format (docs/mission-file.md, "Scene file"):
``prior`` (H, W), ``cell_size`` (scalar, metres), ``targets`` (K, 2) of [x_m, y_m] in
ENU metres from the map's lower-left corner, optional ``elevation`` (H, W), ``starts``
(n, 2) and ``name``. The map covers [0, W*c) x [0, H*c). This module reads it on its
own (``vehicle_sim`` never imports ``gcs``) and checks what the simulator relies on.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

KNOWN_ARRAYS = frozenset({"prior", "cell_size", "targets", "elevation", "starts", "name"})
#: the largest cell side in metres, as the ground service's scene reader has it
MAX_CELL_M = 1000.0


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
    """Load and check a scene file; raises :class:`SceneError` naming the bad array.

    The checks follow the ground service's reader (docs/mission-file.md's scene format), so a
    file ``gcs`` refuses for its arrays is refused here too.
    """
    p = str(path)
    arrays = _read_arrays(p)
    for name in ("prior", "cell_size", "targets"):
        if name not in arrays:
            raise SceneError(p, name, "missing required array")
    extra = sorted(set(arrays) - KNOWN_ARRAYS)
    if extra:
        raise SceneError(p, extra[0], f"unknown array; expected one of "
                                      f"{', '.join(sorted(KNOWN_ARRAYS))}")
    prior = _prior(p, arrays["prior"])
    rows, cols = prior.shape
    cell_m = _cell_size(p, arrays["cell_size"])
    w_m, h_m = cols * cell_m, rows * cell_m
    targets = _points(p, "targets", arrays["targets"], w_m, h_m)
    starts = _points(p, "starts", arrays.get("starts", np.zeros((0, 2))), w_m, h_m)
    elevation = arrays.get("elevation")
    if elevation is not None:
        if elevation.shape != prior.shape or not _is_numeric(elevation):
            raise SceneError(p, "elevation", f"expected a numeric {prior.shape} array, got "
                                             f"dtype {elevation.dtype} shape {elevation.shape}")
        elevation = elevation.astype(np.float64)
        if not np.isfinite(elevation).all():
            raise SceneError(p, "elevation", "expected finite metres, got NaN or inf")
    name = str(arrays["name"]) if "name" in arrays else Path(p).stem
    return SceneTruth(
        name=name, cell_m=cell_m, rows=rows, cols=cols, targets_xy_m=targets,
        starts_xy_m=starts, elevation_m=elevation,
    )


def _read_arrays(p: str) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``p``; any other file is a SceneError on ``file``."""
    if not os.path.exists(p):
        raise SceneError(p, "file", "file not found")
    if not os.path.isfile(p):
        raise SceneError(p, "file", "expected a .npz file, got a directory or device")
    try:
        z = np.load(p, allow_pickle=False)
    except OSError as e:
        raise SceneError(p, "file", f"could not be read: {e.strerror or e}") from None
    except Exception:  # numpy and zipfile raise many types for files of other kinds
        raise SceneError(p, "file", "expected a .npz archive, got something else") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise SceneError(p, "file", "expected a .npz archive, got a single .npy array")
    arrays: dict[str, np.ndarray] = {}
    with z:
        for key in z.files:
            try:
                a = z[key]
            except Exception as e:  # corrupt members, object (pickled) arrays
                raise SceneError(p, key, f"could not be read: {e}") from None
            if not isinstance(a, np.ndarray):  # a member that is not a .npy
                raise SceneError(p, key, "could not be read: expected a .npy array member")
            arrays[key] = a
    return arrays


def _is_numeric(a: np.ndarray) -> bool:
    """Integer or float (never bool or complex)."""
    return a.dtype.kind in "iuf"


def _prior(path: str, a: np.ndarray) -> np.ndarray:
    if not _is_numeric(a):
        raise SceneError(path, "prior", f"expected an integer or float array, got dtype {a.dtype}")
    if a.ndim != 2 or min(a.shape) < 1:
        raise SceneError(path, "prior", f"expected a 2-D (H, W) array with H, W >= 1, got "
                                        f"shape {a.shape}")
    prior = a.astype(np.float64)
    if not np.isfinite(prior).all():
        raise SceneError(path, "prior", "expected finite values, got NaN or infinity")
    if (prior < 0).any():
        raise SceneError(path, "prior", f"expected values >= 0, got a minimum of "
                                        f"{float(prior.min()):g}")
    if not (prior > 0).any():
        raise SceneError(path, "prior", "expected at least one value > 0, got all zeros")
    with np.errstate(over="ignore"):
        total = prior.sum()
    if not np.isfinite(total):
        raise SceneError(path, "prior", "expected values with a finite sum, got a sum of inf")
    return prior


def _cell_size(path: str, a: np.ndarray) -> float:
    if a.size != 1 or not _is_numeric(a):
        raise SceneError(path, "cell_size", f"expected a scalar number of metres, got dtype "
                                            f"{a.dtype} shape {a.shape}")
    c = float(a.reshape(()))
    if not (np.isfinite(c) and 0 < c <= MAX_CELL_M):
        raise SceneError(path, "cell_size", f"expected a positive number of metres, at most "
                                            f"{MAX_CELL_M:g}, got {c:g}")
    return c


def _points(path: str, field: str, a: np.ndarray, w_m: float, h_m: float) -> np.ndarray:
    if not _is_numeric(a):
        raise SceneError(path, field, f"expected numbers, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 2:
        raise SceneError(path, field, f"expected shape (n, 2) of [x_m, y_m] rows, got shape "
                                      f"{a.shape}")
    pts = a.astype(np.float64)
    if not np.isfinite(pts).all():
        raise SceneError(path, field, "expected finite metres, got NaN or inf")
    off = (pts[:, 0] < 0) | (pts[:, 0] >= w_m) | (pts[:, 1] < 0) | (pts[:, 1] >= h_m)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise SceneError(path, field, f"expected points inside the map [0, {w_m:g}) x "
                                      f"[0, {h_m:g}) m, row {k} is {pts[k].tolist()}")
    return pts
