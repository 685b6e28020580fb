"""The synthetic "blobs" scene generator: determinism, targets, prior, parameter checks."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.mission import (
    GENERATOR_NAMES,
    GeneratorParamError,
    Scene,
    blobs,
    blobs_truth_density,
    check_generator_params,
    generate_scene,
)


def _arrays(scene: Scene) -> list[np.ndarray]:
    assert scene.starts_xy_m is not None
    return [scene.prior, scene.targets_xy_m, scene.starts_xy_m]


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_same_seed_gives_identical_scene(seed: int) -> None:
    a, b = blobs(seed), blobs(seed)
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        assert x.dtype == y.dtype == np.float64
        assert x.tobytes() == y.tobytes()
    assert a.cell_m == b.cell_m
    assert a.name == b.name
    np.testing.assert_array_equal(blobs_truth_density(seed), blobs_truth_density(seed))


@pytest.mark.parametrize("seeds", [(0, 1), (1, 2), (7, 8)])
def test_different_seed_gives_different_scene(seeds: tuple[int, int]) -> None:
    a, b = (blobs(s) for s in seeds)
    assert not np.array_equal(a.prior, b.prior)
    assert not np.array_equal(a.targets_xy_m, b.targets_xy_m)
    assert not np.array_equal(*(blobs_truth_density(s) for s in seeds))


def test_generate_scene_dispatches_to_blobs() -> None:
    params = {"width_m": 60, "height_m": 40, "n_targets": 5}
    a = generate_scene("blobs", 3, params)
    b = blobs(3, width_m=60.0, height_m=40.0, n_targets=5)
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        np.testing.assert_array_equal(x, y)
    assert "blobs" in GENERATOR_NAMES


def test_defaults() -> None:
    scene = blobs(0)
    assert scene.prior.shape == (90, 120)
    assert scene.cell_m == 1.0
    assert scene.targets_xy_m.shape == (12, 2)
    assert scene.starts_xy_m is not None and scene.starts_xy_m.shape == (3, 2)
    assert scene.elevation_m is None


@pytest.mark.parametrize(
    ("seed", "params"),
    [
        (0, {}),
        (1, {"n_targets": 500}),
        (2, {"width_m": 37, "height_m": 23, "cell_m": 2.0, "prior_block_m": 7, "n_targets": 300}),
        (3, {"width_m": 10, "height_m": 200, "cell_m": 0.5, "n_blobs": 1, "n_targets": 200}),
        (4, {"n_targets": 0}),
    ],
)
def test_targets_and_starts_inside_map(seed: int, params: dict) -> None:
    scene = generate_scene("blobs", seed, params)
    grid = scene.grid
    n = params.get("n_targets", 12)
    assert scene.targets_xy_m.shape == (n, 2)
    for points in (scene.targets_xy_m, scene.starts_xy_m):
        assert points is not None
        x, y = points[:, 0], points[:, 1]
        assert np.all((x >= 0) & (x < grid.width_m) & (y >= 0) & (y < grid.height_m))
    assert scene.starts_xy_m is not None
    starts_y = scene.starts_xy_m[:, 1]
    assert np.all(starts_y < grid.cell_m)  # along the bottom edge
    assert len(np.unique(scene.starts_xy_m[:, 0])) == len(scene.starts_xy_m)


def test_map_size_follows_params() -> None:
    scene = blobs(2, width_m=37, height_m=23, cell_m=2.0)
    assert scene.prior.shape == (12, 18)  # round(23 / 2), round(37 / 2)
    assert scene.cell_m == 2.0


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_prior_is_coarse_and_imperfect_but_informative(seed: int) -> None:
    scene = blobs(seed)
    truth = blobs_truth_density(seed)
    prior = scene.prior
    assert truth.shape == prior.shape
    assert np.all(prior > 0)
    assert prior.sum() == pytest.approx(1.0)
    assert truth.sum() == pytest.approx(1.0)
    # differs from the truth-derived density ...
    total_variation = 0.5 * np.abs(prior - truth).sum()
    assert total_variation > 0.05
    # ... but still points the right way
    assert np.corrcoef(prior.ravel(), truth.ravel())[0, 1] > 0.5
    # constant over 10 m x 10 m blocks, unlike the truth
    assert np.all(prior[:10, :10] == prior[0, 0])
    assert np.all(prior[80:90, 110:120] == prior[80, 110])
    assert len(np.unique(prior)) == 9 * 12
    assert len(np.unique(truth)) > 1000


def test_targets_follow_the_truth() -> None:
    scene = blobs(4, n_targets=2000)
    truth = blobs_truth_density(4, n_targets=2000)
    cols = np.floor(scene.targets_xy_m[:, 0] / scene.cell_m).astype(int)
    rows = np.floor(scene.targets_xy_m[:, 1] / scene.cell_m).astype(int)
    # cells drawn with probability t have E[t] = sum(t^2); a uniform draw would give mean(t)
    at_targets = truth[rows, cols].mean()
    assert at_targets == pytest.approx((truth**2).sum(), rel=0.1)
    assert at_targets > 2.0 * truth.mean()


@pytest.mark.parametrize(
    ("params", "param", "fragment"),
    [
        ({"width_m": -1}, "width_m", "expected a positive number of metres, got -1"),
        ({"width_m": True}, "width_m", "got true"),
        ({"width_m": "wide"}, "width_m", 'got "wide"'),
        ({"width_m": float("nan")}, "width_m", "got nan"),
        ({"height_m": 0}, "height_m", "expected a positive number of metres"),
        ({"cell_m": float("inf")}, "cell_m", "got inf"),
        ({"cell_m": 0.01}, "cell_m", "at most 9000000 cells"),
        ({"width_m": 0.5}, "width_m", "expected at least cell_m (1 m)"),
        ({"n_blobs": 2.0}, "n_blobs", "expected an integer from 1 to 64, got 2.0"),
        ({"n_blobs": 0}, "n_blobs", "from 1 to 64"),
        ({"n_targets": -1}, "n_targets", "from 0 to 100000"),
        ({"n_targets": False}, "n_targets", "got false"),
        ({"prior_block_m": 0}, "prior_block_m", "positive"),
        ({"n_starts": 0}, "n_starts", "from 1 to 64"),
        ({"wdth_m": 5}, "wdth_m", "did you mean 'width_m'?"),
        ({"colour": 5}, "colour", "unknown parameter of generator 'blobs'; expected one of"),
    ],
)
def test_bad_params_name_the_param(params: dict, param: str, fragment: str) -> None:
    with pytest.raises(GeneratorParamError) as info:
        generate_scene("blobs", 0, params)
    assert info.value.param == param
    assert str(info.value).startswith(f"{param}: ")
    assert fragment in str(info.value)
    with pytest.raises(GeneratorParamError):
        check_generator_params("blobs", 0, params)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "1"])
def test_bad_seed(seed: object) -> None:
    with pytest.raises(GeneratorParamError) as info:
        generate_scene("blobs", seed, {})  # type: ignore[arg-type]
    assert info.value.param == "seed"
    assert "expected a non-negative integer" in info.value.reason


def test_blobs_checks_its_own_arguments() -> None:
    with pytest.raises(ValueError, match="^n_blobs: "):
        blobs(0, n_blobs=100)


@pytest.mark.parametrize(("name", "hint"), [("blbos", "did you mean 'blobs'?"), ("tidal", "")])
def test_unknown_generator_lists_known_names(name: str, hint: str) -> None:
    with pytest.raises(ValueError) as info:
        generate_scene(name, 0, {})
    text = str(info.value)
    assert text.startswith("generator: unknown scene generator: expected one of blobs")
    assert hint in text
    assert isinstance(info.value, GeneratorParamError)
    assert info.value.param == "generator"
