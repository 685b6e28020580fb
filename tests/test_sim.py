import numpy as np
import pytest

from gcs.mission.generators import generate_scene
from gcs.planner.config import SearchSettings
from gcs.sim import SimVehicle, simulate


def _small_scene(seed: int = 3):
    return generate_scene(
        "blobs", seed, {"width_m": 60.0, "height_m": 45.0, "n_blobs": 3, "n_targets": 6}
    )


def _run(scene, vehicles, **kw):
    return simulate(
        grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
        settings=kw.pop("settings", SearchSettings()), vehicles=vehicles,
        time_budget_s=kw.pop("time_budget_s", 1200.0), **kw,
    )


TWO = [SimVehicle(id=1, start_xy_m=(10.0, 2.0)), SimVehicle(id=2, start_xy_m=(50.0, 2.0))]


def test_simulation_is_bit_for_bit_deterministic():
    scene = _small_scene()
    a, b = _run(scene, TWO, seed=5), _run(scene, TWO, seed=5)
    assert a.metrics == b.metrics
    for vid in a.tracks:
        assert np.array_equal(a.tracks[vid], b.tracks[vid])


def test_a_small_mission_finds_every_target_within_the_limits():
    scene = _small_scene()
    res = _run(scene, TWO)
    m = res.metrics
    assert m["targets_found"] == m["targets_total"] == 6
    assert len({f["target"] for f in m["found"]}) == 6  # each found once
    assert m["working_time_s"] == max(f["t_s"] for f in m["found"])
    for vid, tr in res.tracks.items():
        t, xy = tr[:, 0], tr[:, 1:]
        speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.diff(t)
        assert speed.max() <= 2.0 + 1e-6, vid
        accel = np.linalg.norm(np.diff(xy, 2, axis=0), axis=1) / np.diff(t)[1:] ** 2
        assert accel.max() <= 2.0 * 1.05, vid  # second differences over 0.2 s ticks
        # the map is the search area, not a geofence: turning back at the edge may
        # overshoot it, but by less than one footprint
        assert (xy >= -5).all() and (xy[:, 0] <= 65).all() and (xy[:, 1] <= 50).all()
    total = sum(v["path_length_m"] for v in m["vehicles"])
    assert m["total_path_length_m"] == pytest.approx(total)


def test_detections_use_the_actual_position_and_the_time_budget_ends_the_run():
    scene = _small_scene()
    res = _run(scene, TWO[:1], time_budget_s=20.0)
    m = res.metrics
    assert m["working_time_s"] == 20.0
    assert m["targets_found"] < 6
    tr = res.tracks[1]
    for f in m["found"]:
        x, y = tr[np.searchsorted(tr[:, 0], f["t_s"]), 1:]
        tx, ty = scene.targets_xy_m[f["target"]]
        assert abs(tx - x) <= 2.5 + 1.0 and abs(ty - y) <= 2.5 + 1.0  # within S/2 + a cell


def test_two_vehicles_split_the_work():
    scene = _small_scene()
    m = _run(scene, TWO).metrics
    finders = {f["vehicle"] for f in m["found"]}
    assert finders == {1, 2}
    one = _run(scene, TWO[:1]).metrics
    assert m["working_time_s"] < one["working_time_s"]


def test_partial_detection_draws_follow_the_seed():
    scene = _small_scene()
    s = SearchSettings(detection_probability=0.6)
    a = _run(scene, TWO, settings=s, seed=1, time_budget_s=300.0).metrics
    b = _run(scene, TWO, settings=s, seed=1, time_budget_s=300.0).metrics
    c = _run(scene, TWO, settings=s, seed=2, time_budget_s=300.0).metrics
    assert a == b
    assert a["found"] != c["found"]
