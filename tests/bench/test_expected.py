"""Expected find-all over target draws (gcs.bench.expected): the closed form agrees with
drawing the targets, and flying on for it leaves the real targets' metrics alone."""

import numpy as np
import pytest

from gcs.bench.expected import (
    RESIDUAL,
    FirstLook,
    Stratum,
    expected_find_all,
    scene_strata,
)
from gcs.mission.generators import generate_scene
from gcs.mission.generators.intertidal import intertidal_layers
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.sim import SimVehicle, simulate


def _lawnmower(grid: Grid, side: float, speed: float = 2.0, dt: float = 0.2):
    """(k, 3) rows of t, x, y: lanes S apart along x, at ``speed``."""
    pts, y, right = [], 0.5 * side, True
    while y < grid.height_m:
        xs = np.arange(0.0, grid.width_m, speed * dt)
        pts += [(x if right else grid.width_m - x, y) for x in xs]
        y, right = y + side, not right
    xy = np.asarray(pts)
    return np.column_stack([np.arange(len(xy)) * dt, xy])


def _first_look(grid, strata, track, side):
    first = FirstLook(grid, strata, side)
    for t, x, y in track:
        first.look(float(t), float(x), float(y))
    return first


def _draw_find_all(first, strata, track, rng, draws):
    """Monte Carlo: draw the targets, find-all = the latest first look among their cells."""
    t_flat = first.t_s.ravel()
    cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(track[:, 1]), np.diff(track[:, 2])))]
    times = np.empty(draws)
    for k in range(draws):
        cells = np.concatenate([rng.choice(s.density.size, size=s.count, p=s.density.ravel())
                                for s in strata])
        times[k] = t_flat[cells].max()
    return times, np.interp(times, track[:, 0], cum)


@pytest.mark.parametrize("stratified", [False, True])
def test_the_closed_form_matches_drawing_the_targets(stratified):
    grid = Grid(rows=30, cols=40, cell_m=1.0)
    rng = np.random.default_rng(7)
    density = rng.gamma(0.5, size=grid.shape)
    density /= density.sum()
    strata = [Stratum(density=density, count=8)]
    if stratified:  # as the adversarial scenes: some targets from the low half
        low = density * (density <= np.median(density))
        strata = [Stratum(density=density, count=6), Stratum(density=low / low.sum(), count=2)]
    track = _lawnmower(grid, 5.0)
    first = _first_look(grid, strata, track, 5.0)
    got = expected_find_all(first, {1: track})
    times, paths = _draw_find_all(first, strata, track, np.random.default_rng(1), 4000)
    # agreement within 4 standard errors of the Monte Carlo mean
    assert got["time_s"] == pytest.approx(times.mean(), abs=4 * times.std() / np.sqrt(4000))
    assert got["path_m"] == pytest.approx(paths.mean(), abs=4 * paths.std() / np.sqrt(4000))
    assert got["p_unfound"] == pytest.approx(0.0, abs=1e-12)  # the lawnmower saw every cell


def test_an_area_never_looked_at_leaves_the_expectation_undefined():
    grid = Grid(rows=30, cols=40, cell_m=1.0)
    density = np.full(grid.shape, 1.0 / grid.shape[0] / grid.shape[1])
    track = _lawnmower(grid, 5.0)
    half = track[track[:, 2] < 15.0]  # the southern half only
    first = _first_look(grid, [Stratum(density=density, count=4)], half, 5.0)
    got = expected_find_all(first, {1: half})
    assert got["time_s"] is None and got["path_m"] is None
    assert got["p_unfound"] == pytest.approx(1.0 - 0.5**4)
    assert not first.done()


def test_the_running_stop_test_agrees_with_the_exact_sums():
    grid = Grid(rows=30, cols=40, cell_m=1.0)
    density = np.random.default_rng(3).random(grid.shape)
    density /= density.sum()
    first = _first_look(grid, [Stratum(density=density, count=5)], _lawnmower(grid, 5.0), 5.0)
    assert first.done() and first.p_all_seen() == pytest.approx(1.0)
    assert 1.0 - first.p_all_seen() <= RESIDUAL


def _small():
    scene = generate_scene("blobs", 3, {"width_m": 60.0, "height_m": 45.0, "n_blobs": 3,
                                         "n_targets": 6})
    strata = scene_strata("blobs", 3, {"width_m": 60.0, "height_m": 45.0, "n_blobs": 3,
                                       "n_targets": 6}, 6)
    return scene, strata


def _fly(scene, **kw):
    return simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                    settings=kw.pop("settings", SearchSettings()),
                    vehicles=[SimVehicle(id=1, start_xy_m=(10.0, 2.0)),
                              SimVehicle(id=2, start_xy_m=(50.0, 2.0))],
                    time_budget_s=1200.0, **kw)


def test_flying_on_for_the_expectation_keeps_the_real_targets_metrics():
    scene, strata = _small()
    plain, judged = _fly(scene), _fly(scene, truth=strata)
    expected = judged.metrics.pop("expected_find_all")
    assert judged.metrics == plain.metrics
    assert expected["p_unfound"] <= RESIDUAL
    assert 0.0 < expected["time_s"] < 1200.0 and expected["path_m"] > 0.0
    # it flew on after the last real target, and what it flew before is the same flight
    a, b = plain.tracks[1], judged.tracks[1]
    assert len(b) >= len(a) and np.array_equal(b[: len(a)], a)


def test_the_expectation_needs_a_flight_that_does_not_depend_on_the_targets():
    scene, strata = _small()
    with pytest.raises(ValueError, match="detection rate 1"):
        _fly(scene, truth=strata, settings=SearchSettings(detection_probability=0.8))


def test_adversarial_strata_are_the_two_densities_the_targets_came_from():
    params = {"width_m": 60.0, "height_m": 40.0, "n_targets": 10,
              "prior_mode": "adversarial", "adversarial_share": 0.3}
    strata = scene_strata("intertidal", 4, params, 10)
    layers = intertidal_layers(4, **params)
    assert [s.count for s in strata] == [7, 3]
    assert all(s.density.sum() == pytest.approx(1.0) for s in strata)
    assert strata[1].density[~layers.low_prior].sum() == 0.0
    mix = 0.7 * strata[0].density + 0.3 * strata[1].density
    assert np.allclose(mix, layers.truth_density)
    assert scene_strata(None, 0, {}, 3) is None
