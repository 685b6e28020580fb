"""The ``intertidal`` generator: a tidal-flat DEM and horseshoe-crab-like targets on it.

Frame as in the scene file: x east, y north, row 0 the southern edge. On a synthetic flat
the land is to the south and the sea to the north. Elevations are metres; slopes m/m.

Elevation (synthetic; :func:`tidal_flat_dem`), the sum of

* a plane ``elevation_top_m - slope * y`` falling toward the sea;
* ``n_channels`` meandering channels cut in from the northern edge, each with ``n_branches``
  tributaries. A channel cuts ``depth(t) * exp(-(d / w(t))**2)``, ``d`` the distance (m)
  to its centreline, ``t`` from 0 at its head to 1 at its mouth, ``depth = channel_depth_m
  * sqrt(t)``, ``w = channel_width_m / 2 * (0.35 + 0.65 t)``; the centreline meanders as
  two sines of amplitude ~``meander_amplitude_m`` and wavelength ~``meander_wavelength_m``;
  a tributary leaves its channel landward, 25-55 degrees off, at 0.6 of its size;
* shore-parallel sand bars ``bar_amplitude_m * envelope * sin(2 pi u / bar_wavelength_m)``
  (``u`` the distance seaward, tilted up to 17 degrees, phase and envelope wavy);
* roughness: white noise Gaussian-filtered at ``roughness_scale_m``, sd ``roughness_m``.

Or a real DEM: ``dem = "file.npy"`` (or ``.npz`` with array ``elevation``) of cell
``dem_cell_m``, resampled to ``cell_m`` by :func:`load_dem`; the map takes its size.

Occurrence (:class:`OccurrenceModel`): an inhomogeneous Poisson process with
``log lambda = b0 + b1 z + b2 z**2 + b3 s``; ``z`` in [0, 1] is the elevation normalised
between the surveyed DEM's 1st and 99th percentiles (clipped), ``s`` in [0, 1] the slope
magnitude over its 99th percentile (clipped). With ``b2 < 0`` it peaks at
``z* = -b1 / (2 b2)``. The defaults b1 = 24, b2 = -24 (z* = 0.5, mid-intertidal; log
lambda 1 below its peak at z = 0.3 and 0.7, 6 below at either end) and b3 = -3 (steep
channel banks avoided) are our own choice, inspired by Koyama et al. 2020 (PLOS ONE
15(12): e0244494), who use normalised elevation and slope as predictors of juvenile
horseshoe crab occurrence; they are not fitted to their data. ``b0`` is not a parameter:
it is set so the map's expected count is ``expected_targets`` (count Poisson) or
``n_targets`` (default 15; the count is then exactly that, points i.i.d. from lambda).

Truth vs prior. The truth evaluates the model on the DEM warped by a smooth random
displacement (sd ``truth_warp_m`` per axis, length scale ``truth_scale_m``) and adds a
smooth random field of sd ``truth_field_sd`` to log lambda. The prior evaluates the model
on the surveyed DEM, averages it over ``prior_block_m`` blocks and multiplies each block by
lognormal noise (log-sd ``prior_noise_sd``). ``prior_mode``: ``"coarse"`` (that),
``"rough"`` (3x the block side, 2x the log-sd) or ``"adversarial"`` (the coarse prior,
and ``round(adversarial_share * N)`` of the N targets drawn from the truth restricted to
the cells whose prior is at or below its ``adversarial_quantile`` quantile).

``n_starts`` starts are spread along the southern edge, 2.5 m in. Randomness: four child
streams of ``numpy.random.SeedSequence(seed)`` (DEM, truth, prior, targets).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from gcs.mission._fields import show
from gcs.mission.generators.common import (
    MAX_CELLS,
    GeneratorParamError,
    Param,
    block_mean,
    check_seed,
    check_value,
    sample_targets,
    upsample,
)
from gcs.mission.scene import MAX_CELL_M, Scene, SceneFileError

PRIOR_MODES = ("coarse", "rough", "adversarial")
_ROUGH_BLOCK_FACTOR, _ROUGH_NOISE_FACTOR = 3.0, 2.0
_START_INSET_M = 2.5


def _num(ok: Any, expected: str, is_int: bool = False) -> Param:
    return Param(is_int=is_int, ok=ok, expected=expected)


_POS_M = _num(lambda v: v > 0, "a positive number of metres")
_NONNEG_M = _num(lambda v: v >= 0, "a number of metres >= 0")
_COEF = _num(lambda v: abs(v) <= 100, "a number from -100 to 100")
_SD = _num(lambda v: 0 <= v <= 5, "a number from 0 to 5")
NUMERIC_PARAMS: dict[str, Param] = {
    "width_m": _POS_M, "height_m": _POS_M, "dem_cell_m": _POS_M,
    "cell_m": _num(lambda v: 0 < v <= MAX_CELL_M,
                   f"a positive number of metres, at most {MAX_CELL_M:g}"),
    "elevation_top_m": _num(lambda v: abs(v) <= 1e4, "a number of metres"),
    "slope": _num(lambda v: 0 <= v <= 0.5, "a slope in m/m from 0 to 0.5"),
    "n_channels": _num(lambda v: 0 <= v <= 8, "an integer from 0 to 8", True),
    "n_branches": _num(lambda v: 0 <= v <= 3, "an integer from 0 to 3", True),
    "channel_depth_m": _NONNEG_M, "channel_width_m": _POS_M,
    "meander_amplitude_m": _NONNEG_M, "meander_wavelength_m": _POS_M,
    "bar_amplitude_m": _NONNEG_M, "bar_wavelength_m": _POS_M,
    "roughness_m": _NONNEG_M, "roughness_scale_m": _POS_M,
    "b1": _COEF,
    "b2": _num(lambda v: -100 <= v < 0, "a negative number from -100 (b2 < 0: a peak)"),
    "b3": _COEF,
    "n_targets": _num(lambda v: 0 <= v <= 100_000, "an integer from 0 to 100000", True),
    "expected_targets": _num(lambda v: 0 <= v <= 100_000, "a number from 0 to 100000"),
    "truth_warp_m": _NONNEG_M, "truth_field_sd": _SD, "truth_scale_m": _POS_M,
    "prior_block_m": _POS_M, "prior_noise_sd": _SD,
    "adversarial_share": _num(lambda v: 0 <= v <= 1, "a share from 0 to 1"),
    "adversarial_quantile": _num(lambda v: 0 < v < 1, "a quantile strictly between 0 and 1"),
    "n_starts": _num(lambda v: 1 <= v <= 64, "an integer from 1 to 64", True),
}
PARAM_NAMES: tuple[str, ...] = ("dem", "prior_mode", *NUMERIC_PARAMS)
#: parameters of the synthetic DEM, refused together with ``dem``
_SYNTHETIC_ONLY = (
    "width_m", "height_m", "elevation_top_m", "slope", "n_channels", "n_branches",
    "channel_depth_m", "channel_width_m", "meander_amplitude_m", "meander_wavelength_m",
    "bar_amplitude_m", "bar_wavelength_m", "roughness_m", "roughness_scale_m",
)
DEFAULTS: dict[str, Any] = {
    "dem": None, "prior_mode": "coarse",
    "width_m": 160.0, "height_m": 120.0, "cell_m": 1.0, "dem_cell_m": None,
    "elevation_top_m": 2.0, "slope": 0.01, "n_channels": 2, "n_branches": 1,
    "channel_depth_m": 0.6, "channel_width_m": 6.0,
    "meander_amplitude_m": 8.0, "meander_wavelength_m": 45.0,
    "bar_amplitude_m": 0.15, "bar_wavelength_m": 30.0,
    "roughness_m": 0.03, "roughness_scale_m": 3.0,
    "b1": 24.0, "b2": -24.0, "b3": -3.0, "n_targets": 15, "expected_targets": None,
    "truth_warp_m": 3.0, "truth_field_sd": 0.5, "truth_scale_m": 12.0,
    "prior_block_m": 10.0, "prior_noise_sd": 0.35,
    "adversarial_share": 0.3, "adversarial_quantile": 0.5, "n_starts": 3,
}


def _check_strings(p: dict[str, Any], given: Mapping[str, Any]) -> None:
    if "dem" in given:
        v = given["dem"]
        if not (isinstance(v, str) and v.lower().endswith((".npy", ".npz"))):
            raise GeneratorParamError("dem", f"expected a .npy or .npz file name, got {show(v)}")
    if p["prior_mode"] not in PRIOR_MODES:
        raise GeneratorParamError(
            "prior_mode", f"expected one of {', '.join(PRIOR_MODES)}, got {show(p['prior_mode'])}"
        )


def _check_combinations(p: dict[str, Any], given: Mapping[str, Any]) -> None:
    def refuse(name: str, reason: str) -> None:
        raise GeneratorParamError(name, reason)

    if "n_targets" in given and "expected_targets" in given:
        refuse("expected_targets", "give n_targets (exact count) or expected_targets, not both")
    if p["dem"] is not None:
        if p["dem_cell_m"] is None:
            refuse("dem_cell_m", "missing; expected the DEM's cell size in metres with dem")
        for name in _SYNTHETIC_ONLY:
            if name in given:
                refuse(name, "not used with dem (the map takes the DEM's size and relief)")
    elif "dem_cell_m" in given:
        refuse("dem_cell_m", "only used with dem")
    if p["prior_mode"] != "adversarial":
        for name in ("adversarial_share", "adversarial_quantile"):
            if name in given:
                refuse(name, 'only used with prior_mode = "adversarial"')
    if p["dem"] is None:
        cell = float(p["cell_m"])
        for side in ("width_m", "height_m"):
            if p[side] < cell:
                refuse(side, f"expected at least cell_m ({cell:g} m), got {show(p[side])}")
        n_cells = round(p["width_m"] / cell) * round(p["height_m"] / cell)
        if n_cells > MAX_CELLS:
            refuse("cell_m", f"expected a map of at most {MAX_CELLS} cells, got {n_cells}")


def check_intertidal(seed: Any, params: Mapping[str, Any]) -> tuple[int, dict[str, Any]]:
    """Checked seed and full parameter set (defaults filled in); GeneratorParamError."""
    seed = check_seed(seed)
    for name in params:
        if name not in PARAM_NAMES:
            reason = "unknown parameter of generator 'intertidal'; expected one of "
            reason += ", ".join(PARAM_NAMES)
            close = difflib.get_close_matches(name, PARAM_NAMES, n=1)
            if close:
                reason += f" (did you mean {close[0]!r}?)"
            raise GeneratorParamError(name, reason)
    p = {**DEFAULTS, **params}
    for name, spec in NUMERIC_PARAMS.items():
        if name in params:
            p[name] = check_value(name, spec, params[name])
    _check_strings(p, params)
    _check_combinations(p, params)
    return seed, p


def resolve_dem_param(params: Mapping[str, Any], base_dir: str | PathLike[str]) -> dict[str, Any]:
    """``params`` with a relative ``dem`` path made relative to ``base_dir`` (the mission
    file's folder); other values unchanged."""
    out = dict(params)
    dem = out.get("dem")
    if isinstance(dem, str) and not Path(dem).is_absolute():
        out["dem"] = str(Path(base_dir) / dem)
    return out


# ---------------------------------------------------------------- DEM: real and synthetic


def _read_elevation(path: Path) -> np.ndarray:
    if not path.is_file():
        raise SceneFileError(path, "file", "DEM file not found" if not path.exists() else
                             "expected a .npy or .npz file, got a directory or device")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as e:  # numpy/zipfile raise many types for bad files
        reason = f"expected a .npy or .npz DEM, could not read: {e}"
        raise SceneFileError(path, "file", reason) from None
    if isinstance(data, np.lib.npyio.NpzFile):
        with data:
            if "elevation" not in data.files:
                raise SceneFileError(path, "elevation", "missing; expected an (H, W) array")
            try:
                data = data["elevation"]
            except Exception as e:
                raise SceneFileError(path, "elevation", f"could not be read: {e}") from None
    return data


def _clean_elevation(path: Path, a: np.ndarray) -> np.ndarray:
    """Float64 (H, W); NaN / inf cells (no data) take the nearest valid cell's value."""
    if a.dtype.kind not in "iuf" or a.ndim != 2 or min(a.shape) < 1:
        raise SceneFileError(
            path, "elevation",
            f"expected a 2-D (H, W) integer or float array, got dtype {a.dtype} shape {a.shape}",
        )
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.all():
        raise SceneFileError(path, "elevation", "expected finite values, got no valid cell")
    if bad.any():
        idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
        a = a[tuple(idx)]
    return a


def load_dem(path: str | PathLike[str], cell_m_src: float, cell_m: float) -> np.ndarray:
    """An (H, W) elevation in metres from ``path`` resampled from ``cell_m_src`` to ``cell_m``.

    ``.npy``: the array itself; ``.npz``: its array ``elevation``. Row 0 must be the
    southern edge (``numpy.flipud`` a north-up raster first). No-data cells (NaN or inf)
    take the nearest valid value. Resampling: if ``cell_m / cell_m_src`` is an integer k
    (within 1e-6) the mean of k x k blocks (rows/columns that do not fill a block are
    dropped); otherwise linear ``scipy.ndimage.zoom`` over cell areas (``grid_mode``),
    after a Gaussian pre-filter of sd 0.4 * ratio source cells when coarsening. Raises
    SceneFileError naming the file for a bad file or a map off the size limits.
    """
    for name, value in (("cell_m_src", cell_m_src), ("cell_m", cell_m)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: expected a positive number of metres, got {value!r}")
    p = Path(path)
    a = _clean_elevation(p, _read_elevation(p))
    ratio = float(cell_m) / float(cell_m_src)
    k = round(ratio)
    blocks = k >= 1 and abs(ratio - k) < 1e-6
    if blocks:
        shape = (a.shape[0] // k, a.shape[1] // k)
    else:
        shape = (round(a.shape[0] / ratio), round(a.shape[1] / ratio))
    if min(shape) < 1 or shape[0] * shape[1] > MAX_CELLS:
        raise SceneFileError(p, "elevation", f"expected 1 to {MAX_CELLS} cells of {cell_m:g} m, "
                             f"got {shape[0]} x {shape[1]} from {a.shape[0]} x {a.shape[1]}")
    if blocks:
        rows, cols = shape[0] * k, shape[1] * k
        out = a[:rows, :cols].reshape(shape[0], k, shape[1], k).mean(axis=(1, 3))
    else:
        src = ndimage.gaussian_filter(a, 0.4 * ratio, mode="nearest") if ratio > 1 else a
        out = ndimage.zoom(src, (shape[0] / a.shape[0], shape[1] / a.shape[1]), order=1,
                           mode="nearest", grid_mode=True)
    return np.ascontiguousarray(out, dtype=np.float64)


def smooth_field(rng: np.random.Generator, shape: tuple[int, int], scale_cells: float
                 ) -> np.ndarray:
    """White noise Gaussian-filtered with sd ``scale_cells``, rescaled to mean 0, sd 1."""
    f = ndimage.gaussian_filter(rng.standard_normal(shape), scale_cells, mode="reflect")
    sd = float(f.std())
    return (f - f.mean()) / sd if sd > 0 else np.zeros(shape)


@dataclass(frozen=True, kw_only=True)
class _Line:
    """A channel centreline sampled densely: points (n, 2) in m, depth and half-width (m)."""

    xy_m: np.ndarray
    depth_m: np.ndarray
    half_width_m: np.ndarray


def _meander(rng: np.random.Generator, p: Mapping[str, Any], along_m: np.ndarray) -> np.ndarray:
    amp = float(p["meander_amplitude_m"]) * rng.uniform(0.7, 1.3)
    wave = float(p["meander_wavelength_m"]) * rng.uniform(0.8, 1.2)
    ph = rng.uniform(0, 2 * np.pi, size=2)
    return amp * (np.sin(2 * np.pi * along_m / wave + ph[0])
                  + 0.35 * np.sin(2 * np.pi * along_m / (0.45 * wave) + ph[1]))


def _channel_lines(rng: np.random.Generator, p: Mapping[str, Any], w_m: float, h_m: float,
                   k: int, step_m: float) -> list[_Line]:
    """The k-th main channel (mouth beyond the northern edge) and its tributaries."""
    n_ch = int(p["n_channels"])
    x0 = (k + rng.uniform(0.25, 0.75)) / n_ch * w_m
    y_head = h_m * (1 - rng.uniform(0.5, 0.9))
    mouth = h_m + float(p["channel_width_m"])
    y = np.arange(y_head, mouth + step_m, step_m)
    t = np.clip((y - y_head) / (mouth - y_head), 0, 1)
    x = x0 + _meander(rng, p, y)
    depth, half = float(p["channel_depth_m"]), 0.5 * float(p["channel_width_m"])
    lines = [_Line(xy_m=np.column_stack([x, y]), depth_m=depth * np.sqrt(t),
                   half_width_m=half * (0.35 + 0.65 * t))]
    for _ in range(int(p["n_branches"])):
        j = int(rng.uniform(0.35, 0.75) * (len(y) - 1))
        angle = -np.pi / 2 + rng.choice([-1, 1]) * np.deg2rad(rng.uniform(25, 55))
        length = rng.uniform(0.3, 0.5) * (mouth - y_head)
        s = np.arange(0.0, length + step_m, step_m)
        lateral = 0.4 * _meander(rng, p, s) * np.minimum(1, s / (0.2 * length + 1e-9))
        d, nrm = np.array([np.cos(angle), np.sin(angle)]), np.array([-np.sin(angle), np.cos(angle)])
        xy = np.array([x[j], y[j]]) + s[:, None] * d + lateral[:, None] * nrm
        tb = np.clip(1 - s / length, 0, 1)
        lines.append(_Line(xy_m=xy, depth_m=0.6 * depth * np.sqrt(t[j] * tb),
                           half_width_m=0.6 * half * (0.35 + 0.65 * t[j] * tb)))
    return lines


def _cut(line: _Line, shape: tuple[int, int], cell_m: float) -> np.ndarray:
    """Depth (m) a channel removes: ``depth * exp(-(d / w)**2)`` from its nearest point."""
    j = np.floor(line.xy_m[:, 0] / cell_m).astype(int)
    i = np.floor(line.xy_m[:, 1] / cell_m).astype(int)
    inside = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    if not inside.any():
        return np.zeros(shape)
    mask = np.ones(shape, dtype=bool)
    depth, half = np.zeros(shape), np.ones(shape)
    mask[i[inside], j[inside]] = False
    depth[i[inside], j[inside]] = line.depth_m[inside]
    half[i[inside], j[inside]] = line.half_width_m[inside]
    dist, idx = ndimage.distance_transform_edt(mask, sampling=cell_m, return_indices=True)
    near = tuple(idx)
    return depth[near] * np.exp(-((dist / half[near]) ** 2))


def _bars(rng: np.random.Generator, p: Mapping[str, Any], x: np.ndarray, y: np.ndarray,
          cell_m: float) -> np.ndarray:
    wave = float(p["bar_wavelength_m"])
    theta = rng.uniform(-0.3, 0.3)
    u = y * np.cos(theta) + x * np.sin(theta)
    wobble = smooth_field(rng, x.shape, wave / cell_m)
    envelope = np.clip(0.7 + 0.3 * smooth_field(rng, x.shape, 2 * wave / cell_m), 0.2, 1.3)
    phase = 2 * np.pi * (u / wave + 0.15 * wobble) + rng.uniform(0, 2 * np.pi)
    return float(p["bar_amplitude_m"]) * envelope * np.sin(phase)


def tidal_flat_dem(rng: np.random.Generator, p: Mapping[str, Any]) -> np.ndarray:
    """The synthetic (H, W) elevation in metres for checked parameters ``p`` (see module)."""
    c = float(p["cell_m"])
    rows, cols = round(p["height_m"] / c), round(p["width_m"] / c)
    x, y = np.meshgrid((np.arange(cols) + 0.5) * c, (np.arange(rows) + 0.5) * c)
    elev = float(p["elevation_top_m"]) - float(p["slope"]) * y
    elev = elev + _bars(rng, p, x, y, c)
    elev = elev + float(p["roughness_m"]) * smooth_field(rng, x.shape, p["roughness_scale_m"] / c)
    cut = np.zeros_like(elev)
    for k in range(int(p["n_channels"])):
        for line in _channel_lines(rng, p, cols * c, rows * c, k, 0.25 * c):
            cut = np.maximum(cut, _cut(line, elev.shape, c))
    return elev - cut


# ---------------------------------------------------------------- occurrence, truth, prior


@dataclass(frozen=True, kw_only=True)
class OccurrenceModel:
    """``log lambda = b0 + b1 z + b2 z**2 + b3 s`` (z, s normalised; b0 set by the count)."""

    b1: float = 24.0
    b2: float = -24.0
    b3: float = -3.0

    @property
    def peak_z(self) -> float:
        """The normalised elevation z* = -b1 / (2 b2) where the intensity peaks."""
        return -self.b1 / (2.0 * self.b2)

    def log_intensity(self, z: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``b1 z + b2 z**2 + b3 s`` (without b0), elementwise."""
        z, s = np.asarray(z, dtype=float), np.asarray(s, dtype=float)
        return self.b1 * z + self.b2 * z * z + self.b3 * s


@dataclass(frozen=True, kw_only=True)
class Normaliser:
    """Maps elevation (m) to z and slope magnitude (m/m) to s, both clipped to [0, 1]."""

    elev_lo_m: float
    elev_hi_m: float
    slope_ref: float
    cell_m: float

    @classmethod
    def of(cls, elev: np.ndarray, cell_m: float) -> Normaliser:
        lo, hi = np.percentile(elev, [1.0, 99.0])
        ref = float(np.percentile(slope_magnitude(elev, cell_m), 99.0))
        return cls(elev_lo_m=float(lo), elev_hi_m=float(hi), slope_ref=ref, cell_m=cell_m)

    def zs(self, elev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        span = self.elev_hi_m - self.elev_lo_m
        z = np.clip((elev - self.elev_lo_m) / span, 0, 1) if span > 0 else np.full(elev.shape, 0.5)
        g = slope_magnitude(elev, self.cell_m)
        s = np.clip(g / self.slope_ref, 0, 1) if self.slope_ref > 0 else np.zeros(elev.shape)
        return z, s


def slope_magnitude(elev: np.ndarray, cell_m: float) -> np.ndarray:
    """|grad elevation| in m/m by central differences (one-sided at the edges)."""
    if min(elev.shape) < 2:
        return np.zeros(elev.shape)
    gy, gx = np.gradient(elev, cell_m)
    return np.hypot(gx, gy)


def _density(log_lam: np.ndarray) -> np.ndarray:
    d = np.exp(log_lam - log_lam.max())
    return d / d.sum()


@dataclass(frozen=True, kw_only=True)
class IntertidalLayers:
    """A generated scene and what lies behind it (for evaluation; planners see the scene).

    ``truth_density``: (H, W), sum 1, the density the targets were drawn from;
    ``low_prior``: (H, W) bool, the cells adversarial targets go to (None unless adversarial);
    ``n_adversarial``: how many targets (the last ones) were drawn there;
    ``habitat_density``: (H, W), sum 1, the density the other targets were drawn from
    (the truth itself unless adversarial).
    """

    scene: Scene
    truth_density: np.ndarray
    habitat_density: np.ndarray
    low_prior: np.ndarray | None
    n_adversarial: int


def _truth_log(rng: np.random.Generator, elev: np.ndarray, p: Mapping[str, Any],
               model: OccurrenceModel, norm: Normaliser) -> np.ndarray:
    c = float(p["cell_m"])
    scale = float(p["truth_scale_m"]) / c
    shift = float(p["truth_warp_m"]) / c
    rows, cols = np.indices(elev.shape, dtype=float)
    di = shift * smooth_field(rng, elev.shape, scale)
    dj = shift * smooth_field(rng, elev.shape, scale)
    warped = ndimage.map_coordinates(elev, [rows + di, cols + dj], order=1, mode="nearest")
    z, s = norm.zs(warped)
    field = float(p["truth_field_sd"]) * smooth_field(rng, elev.shape, scale)
    return model.log_intensity(z, s) + field


def _prior(rng: np.random.Generator, elev: np.ndarray, p: Mapping[str, Any],
           model: OccurrenceModel, norm: Normaliser) -> np.ndarray:
    rough = p["prior_mode"] == "rough"
    block_m = float(p["prior_block_m"]) * (_ROUGH_BLOCK_FACTOR if rough else 1.0)
    sd = float(p["prior_noise_sd"]) * (_ROUGH_NOISE_FACTOR if rough else 1.0)
    block = max(1, round(block_m / float(p["cell_m"])))
    coarse = block_mean(_density(model.log_intensity(*norm.zs(elev))), block)
    coarse = coarse * rng.lognormal(0.0, sd, size=coarse.shape)
    prior = upsample(coarse, block, elev.shape)
    return prior / prior.sum()


def _count(rng: np.random.Generator, p: Mapping[str, Any]) -> int:
    if p["expected_targets"] is not None:
        return int(rng.poisson(float(p["expected_targets"])))
    return int(p["n_targets"])


def _starts(n: int, w_m: float, h_m: float) -> np.ndarray:
    y = min(_START_INSET_M, 0.5 * h_m)
    return np.column_stack([(np.arange(n) + 0.5) * (w_m / n), np.full(n, y)])


def _layers(seed: int, p: Mapping[str, Any]) -> IntertidalLayers:
    dem_rng, truth_rng, prior_rng, target_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)
    )
    c = float(p["cell_m"])
    if p["dem"] is None:
        elev = tidal_flat_dem(dem_rng, p)
    else:
        elev = load_dem(p["dem"], float(p["dem_cell_m"]), c)
    model = OccurrenceModel(b1=float(p["b1"]), b2=float(p["b2"]), b3=float(p["b3"]))
    norm = Normaliser.of(elev, c)
    habitat = _density(_truth_log(truth_rng, elev, p, model, norm))
    prior = _prior(prior_rng, elev, p, model, norm)
    n = _count(target_rng, p)
    low, n_adv = None, 0
    if p["prior_mode"] == "adversarial":
        share = float(p["adversarial_share"])
        low = prior <= np.quantile(prior, float(p["adversarial_quantile"]))
        low_density = habitat * low / float((habitat * low).sum())
        n_adv = math.floor(share * n + 0.5)
        truth = (1 - share) * habitat + share * low_density
        targets = np.vstack([sample_targets(target_rng, habitat, c, n - n_adv),
                             sample_targets(target_rng, low_density, c, n_adv)])
    else:
        truth = habitat
        targets = sample_targets(target_rng, truth, c, n)
    h_m, w_m = elev.shape[0] * c, elev.shape[1] * c
    scene = Scene(prior=prior, cell_m=c, targets_xy_m=targets, elevation_m=elev,
                  starts_xy_m=_starts(int(p["n_starts"]), w_m, h_m),
                  name=f"intertidal seed {seed} ({p['prior_mode']} prior)")
    return IntertidalLayers(scene=scene, truth_density=truth, habitat_density=habitat,
                            low_prior=low, n_adversarial=n_adv)


def intertidal_layers(seed: int, **params: Any) -> IntertidalLayers:
    """The scene of ``intertidal(seed, **params)`` with its truth density and adversarial
    cells. For evaluation only: planners must not see the truth."""
    return _layers(*check_intertidal(seed, params))


def intertidal(seed: int, **params: Any) -> Scene:
    """A tidal-flat scene: elevation, prior, targets and starts (see the module docstring
    for the parameterisation and :data:`DEFAULTS` for the defaults)."""
    return intertidal_layers(seed, **params).scene


def intertidal_truth_density(seed: int, **params: Any) -> np.ndarray:
    """The (H, W) density, sum 1, the targets of ``intertidal(seed, **params)`` were drawn
    from. For evaluation only."""
    return intertidal_layers(seed, **params).truth_density
