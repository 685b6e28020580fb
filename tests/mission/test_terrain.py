"""The "intertidal" generator: DEM, occurrence model, prior vs truth, DEM files, params."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.mission import (
    GENERATOR_NAMES,
    GeneratorParamError,
    MissionFileError,
    SceneFileError,
    check_generator_params,
    generate_scene,
    load_mission,
    load_mission_scene,
)
from gcs.mission.generators.intertidal import (
    DEFAULTS,
    Normaliser,
    OccurrenceModel,
    intertidal,
    intertidal_layers,
    intertidal_truth_density,
    load_dem,
    resolve_dem_param,
)

SMALL: dict[str, Any] = {"width_m": 60.0, "height_m": 40.0}
MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _arrays(seed: int, **params: Any) -> list[np.ndarray]:
    layers = intertidal_layers(seed, **params)
    s = layers.scene
    assert s.elevation_m is not None and s.starts_xy_m is not None
    return [s.prior, s.targets_xy_m, s.elevation_m, s.starts_xy_m, layers.truth_density]


@pytest.mark.parametrize("mode", ["coarse", "rough", "adversarial"])
def test_same_seed_same_scene_different_seed_different(mode: str) -> None:
    a, b = _arrays(4, prior_mode=mode, **SMALL), _arrays(4, prior_mode=mode, **SMALL)
    for x, y in zip(a, b, strict=True):
        assert x.dtype == np.float64 and x.tobytes() == y.tobytes()
    c = _arrays(5, prior_mode=mode, **SMALL)
    for x, y in zip(a[:3], c[:3], strict=True):
        assert not np.array_equal(x, y)


def test_defaults_and_dispatch() -> None:
    assert "intertidal" in GENERATOR_NAMES and "blobs" in GENERATOR_NAMES
    scene = generate_scene("intertidal", 0, {})
    assert scene.prior.shape == (120, 160) and scene.cell_m == 1.0
    assert scene.targets_xy_m.shape == (DEFAULTS["n_targets"], 2)
    assert scene.starts_xy_m is not None and scene.starts_xy_m.shape == (3, 2)
    assert scene.elevation_m is not None and scene.elevation_m.shape == (120, 160)
    np.testing.assert_array_equal(scene.prior, intertidal(0).prior)
    assert np.isclose(scene.prior.sum(), 1.0)


def test_dem_falls_toward_the_sea_and_has_channels() -> None:
    elev = intertidal(1, n_branches=2).elevation_m
    assert elev is not None
    rows = elev.mean(axis=1)
    assert rows[:10].mean() > rows[-10:].mean() + 0.5  # 1% slope over 120 m, sea north
    flat = intertidal(1, n_channels=0).elevation_m
    assert flat is not None
    assert (flat - elev).max() > 0.3  # channels cut in up to channel_depth_m (0.6 m)
    assert np.all(np.isfinite(elev))


@pytest.mark.parametrize(("b1", "b2"), [(24.0, -24.0), (6.0, -10.0), (20.0, -12.5)])
def test_intensity_rises_toward_peak_from_both_sides(b1: float, b2: float) -> None:
    model = OccurrenceModel(b1=b1, b2=b2, b3=-3.0)
    z = np.linspace(0.0, 1.0, 201)
    lam = model.log_intensity(z, np.zeros_like(z))
    below, above = z < model.peak_z, z > model.peak_z
    assert np.all(np.diff(lam[below]) > 0)
    assert np.all(np.diff(lam[above]) < 0)
    assert np.isclose(model.peak_z, -b1 / (2 * b2))


def test_intensity_decreases_with_slope_when_b3_negative() -> None:
    s = np.linspace(0.0, 1.0, 11)
    for b3, sign in ((-3.0, -1), (2.0, 1)):
        lam = OccurrenceModel(b3=b3).log_intensity(np.full_like(s, 0.5), s)
        assert np.all(np.sign(np.diff(lam)) == sign)


def test_unperturbed_truth_is_the_model_on_the_dem() -> None:
    params = {**SMALL, "truth_warp_m": 0.0, "truth_field_sd": 0.0}
    layers = intertidal_layers(2, **params)
    elev = layers.scene.elevation_m
    assert elev is not None
    log_lam = OccurrenceModel().log_intensity(*Normaliser.of(elev, 1.0).zs(elev))
    expected = np.exp(log_lam - log_lam.max())
    np.testing.assert_allclose(layers.truth_density, expected / expected.sum(), rtol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prior_differs_from_truth_but_correlates(seed: int) -> None:
    layers = intertidal_layers(seed)
    prior, truth = layers.scene.prior, layers.truth_density
    assert not np.allclose(prior, truth, rtol=0.1, atol=0)
    assert np.corrcoef(prior.ravel(), truth.ravel())[0, 1] > 0.3
    assert np.isclose(truth.sum(), 1.0) and np.all(truth > 0)


def test_prior_is_blocky_and_rough_is_coarser() -> None:
    coarse = intertidal(3, **SMALL).prior
    rough = intertidal(3, prior_mode="rough", **SMALL).prior
    for prior, block in ((coarse, 10), (rough, 30)):
        assert np.all(prior[:block, :block] == prior[0, 0])
        assert prior[0, 0] != prior[0, block] or prior[0, 0] != prior[block, 0]
    assert len(np.unique(rough)) < len(np.unique(coarse))


@pytest.mark.parametrize(
    "params",
    [
        {},
        {**SMALL, "n_targets": 400},
        {"width_m": 37, "height_m": 23, "cell_m": 2.0, "prior_block_m": 7, "n_targets": 300},
        {"width_m": 3, "height_m": 90, "cell_m": 0.5, "n_targets": 50, "n_starts": 5},
        {**SMALL, "n_targets": 0},
        {**SMALL, "prior_mode": "adversarial", "n_targets": 101},
    ],
)
def test_targets_and_starts_inside_map(params: dict[str, Any]) -> None:
    scene = intertidal(6, **params)
    grid = scene.grid
    assert scene.targets_xy_m.shape == (params.get("n_targets", DEFAULTS["n_targets"]), 2)
    for points in (scene.targets_xy_m, scene.starts_xy_m):
        assert points is not None
        x, y = points[:, 0], points[:, 1]
        assert np.all((x >= 0) & (x < grid.width_m) & (y >= 0) & (y < grid.height_m))


def test_expected_targets_gives_a_reproducible_poisson_count() -> None:
    tiny = {"width_m": 20.0, "height_m": 15.0, "expected_targets": 12.0}
    counts = [len(intertidal(s, **tiny).targets_xy_m) for s in range(40)]
    assert len(set(counts)) > 3  # a random count, not a fixed one
    assert 9.0 < np.mean(counts) < 15.0  # sd of the mean of 40: 0.55
    assert counts[7] == len(intertidal(7, **tiny).targets_xy_m)


@pytest.mark.parametrize("share", [0.3, 0.6])
def test_adversarial_puts_the_share_in_low_prior_cells(share: float) -> None:
    n = 400
    params = {**SMALL, "n_targets": n, "adversarial_share": share, "prior_mode": "adversarial"}
    layers = intertidal_layers(8, **params)
    low = layers.low_prior
    assert low is not None and 0.45 < low.mean() < 0.65  # at or below the median
    ij = np.floor(layers.scene.targets_xy_m[:, ::-1]).astype(int)
    in_low = low[ij[:, 0], ij[:, 1]]
    assert layers.n_adversarial == round(share * n)
    assert np.all(in_low[n - layers.n_adversarial :])  # the adversarial ones, last
    assert share - 0.02 <= in_low.mean() <= share + 0.25
    coarse = intertidal(8, **{**SMALL, "n_targets": n})
    ij = np.floor(coarse.targets_xy_m[:, ::-1]).astype(int)
    assert low[ij[:, 0], ij[:, 1]].mean() < in_low.mean() - 0.15
    np.testing.assert_array_equal(coarse.prior, layers.scene.prior)  # same prior as coarse


def _dem_file(tmp_path: Path, name: str, a: np.ndarray) -> Path:
    path = tmp_path / name
    if name.endswith(".npz"):
        np.savez(path, elevation=a)
    else:
        np.save(path, a)
    return path


def test_load_dem_block_averages_integer_ratios(tmp_path: Path) -> None:
    a = np.arange(35, dtype=float).reshape(5, 7)
    for name in ("dem.npy", "dem.npz"):
        out = load_dem(_dem_file(tmp_path, name, a), 0.5, 1.0)
        np.testing.assert_allclose(out, a[:4, :6].reshape(2, 2, 3, 2).mean(axis=(1, 3)))
    np.testing.assert_array_equal(load_dem(_dem_file(tmp_path, "i.npy", a.astype(int)), 1, 1), a)


def test_load_dem_zooms_other_ratios(tmp_path: Path) -> None:
    y, x = np.mgrid[0:30, 0:45]
    a = 0.02 * x - 0.01 * y
    path = _dem_file(tmp_path, "dem.npy", a)
    out = load_dem(path, 1.0, 1.5)
    assert out.shape == (20, 30)
    assert a.min() - 1e-9 <= out.min() and out.max() <= a.max() + 1e-9
    up = load_dem(path, 2.0, 1.0)
    assert up.shape == (60, 90) and abs(up.mean() - a.mean()) < 0.01


def test_load_dem_fills_no_data(tmp_path: Path) -> None:
    a = np.ones((4, 4))
    a[1, 2] = np.nan
    out = load_dem(_dem_file(tmp_path, "dem.npy", a), 1.0, 1.0)
    np.testing.assert_array_equal(out, np.ones((4, 4)))


@pytest.mark.parametrize(
    ("name", "content", "field"),
    [
        ("missing.npy", None, "file"),
        ("junk.npy", b"not numpy", "file"),
        ("bad.npz", {"height": np.ones((3, 3))}, "elevation"),
        ("cube.npy", np.ones((2, 2, 2)), "elevation"),
        ("text.npy", np.array(["a", "b"]), "elevation"),
        ("nan.npy", np.full((3, 3), np.nan), "elevation"),
        ("obj.npy", np.array([1, "x"], dtype=object), "file"),
        ("tiny.npy", np.ones((1, 1)), "elevation"),
    ],
)
def test_bad_dem_file_names_the_file(tmp_path: Path, name: str, content: Any, field: str) -> None:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, dict):
        np.savez(path, **content)
    elif content is not None:
        np.save(path, content, allow_pickle=True)
    with pytest.raises(SceneFileError) as e:
        load_dem(path, 1.0, 4.0 if name == "tiny.npy" else 1.0)
    assert e.value.field == field and str(path) in str(e.value)


def test_generator_uses_a_dem_file(tmp_path: Path) -> None:
    dem = intertidal(1, **SMALL).elevation_m
    assert dem is not None
    path = _dem_file(tmp_path, "flat.npz", np.kron(dem, np.ones((2, 2))))
    scene = intertidal(3, dem=str(path), dem_cell_m=0.5, n_targets=9)
    assert scene.prior.shape == (40, 60) and len(scene.targets_xy_m) == 9
    assert scene.elevation_m is not None
    np.testing.assert_allclose(scene.elevation_m, dem)
    rel = resolve_dem_param({"dem": "flat.npz", "seed": 1}, tmp_path)
    assert rel == {"dem": str(tmp_path / "flat.npz"), "seed": 1}
    assert resolve_dem_param({"dem": str(path)}, "/elsewhere") == {"dem": str(path)}


@pytest.mark.parametrize(
    ("params", "param"),
    [
        ({"width_m": -1}, "width_m"),
        ({"cell_m": 0}, "cell_m"),
        ({"slope": 0.9}, "slope"),
        ({"n_channels": 2.0}, "n_channels"),
        ({"n_branches": 9}, "n_branches"),
        ({"b2": 1.0}, "b2"),
        ({"b2": 0}, "b2"),
        ({"b1": float("nan")}, "b1"),
        ({"b3": True}, "b3"),
        ({"n_targets": -1}, "n_targets"),
        ({"n_targets": 3, "expected_targets": 3.0}, "expected_targets"),
        ({"prior_mode": "fine"}, "prior_mode"),
        ({"prior_block_m": 0}, "prior_block_m"),
        ({"adversarial_share": 0.5}, "adversarial_share"),
        ({"prior_mode": "adversarial", "adversarial_share": 1.5}, "adversarial_share"),
        ({"prior_mode": "adversarial", "adversarial_quantile": 1.0}, "adversarial_quantile"),
        ({"dem": 3}, "dem"),
        ({"dem": "x.tif", "dem_cell_m": 1.0}, "dem"),
        ({"dem": "x.npy"}, "dem_cell_m"),
        ({"dem_cell_m": 1.0}, "dem_cell_m"),
        ({"dem": "x.npy", "dem_cell_m": 1.0, "width_m": 50}, "width_m"),
        ({"width_m": 0.5}, "width_m"),
        ({"width_m": 1e5, "height_m": 1e5}, "cell_m"),
        ({"slop": 0.1}, "slop"),
    ],
)
def test_bad_params_name_the_param(params: dict[str, Any], param: str) -> None:
    with pytest.raises(GeneratorParamError) as e:
        check_generator_params("intertidal", 0, params)
    assert e.value.param == param and str(e.value).startswith(f"{param}: ")
    with pytest.raises(GeneratorParamError):
        intertidal(0, **params)


def test_bad_seed_and_suggestion() -> None:
    with pytest.raises(GeneratorParamError, match="^seed: "):
        generate_scene("intertidal", -1, {})
    with pytest.raises(GeneratorParamError, match="did you mean 'slope'"):
        generate_scene("intertidal", 0, {"slop": 0.1})


def test_truth_density_helper_matches_layers() -> None:
    layers = intertidal_layers(9, **SMALL)
    np.testing.assert_array_equal(intertidal_truth_density(9, **SMALL), layers.truth_density)


def test_mission_file_errors_name_scene_param(tmp_path: Path) -> None:
    text = (MISSIONS / "scene3.toml").read_text().replace("n_targets = 10", "n_targets = -2")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(MissionFileError) as e:
        load_mission(path)
    assert e.value.field == "scene.n_targets"


@pytest.mark.parametrize(
    ("name", "shape", "n", "mode"),
    [
        ("scene1", (120, 160), 15, "coarse"),
        ("scene2", (150, 230), 20, "coarse"),
        ("scene3", (68, 80), 10, "coarse"),
        ("rough", (120, 160), 15, "rough"),
        ("adversarial", (120, 160), 15, "adversarial"),
    ],
)
def test_mission_files_load(name: str, shape: tuple[int, int], n: int, mode: str) -> None:
    mission = load_mission(MISSIONS / f"{name}.toml")
    scene = load_mission_scene(mission)
    assert scene.prior.shape == shape and len(scene.targets_xy_m) == n
    assert mission.scene.generator == "intertidal"
    assert mission.scene.params.get("prior_mode") == mode
    assert len({v.start_xy_m for v in mission.vehicles}) == len(mission.vehicles) == 3
    assert all(v.start_xy_m[1] <= 5.0 for v in mission.vehicles)  # near the southern edge
    assert mission.time_budget_s >= 3600
