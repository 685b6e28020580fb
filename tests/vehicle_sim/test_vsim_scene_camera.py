import numpy as np
import pytest

from vehicle_sim.camera import Camera, footprint_side_m, targets_in_footprint
from vehicle_sim.scene import SceneError, load_scene


def write_scene(path, **over):
    arrays = dict(prior=np.ones((20, 30)), cell_size=np.float64(1.0),
                  targets=np.array([[10.2, 5.7], [25.0, 15.0]]), starts=np.array([[1.0, 1.0]]),
                  name=np.str_("t"))
    arrays.update(over)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


def test_load_scene(tmp_path):
    s = load_scene(write_scene(tmp_path / "s.npz"))
    assert (s.width_m, s.height_m, s.name) == (30.0, 20.0, "t")
    assert s.targets_xy_m.shape == (2, 2) and s.starts_xy_m.tolist() == [[1.0, 1.0]]


@pytest.mark.parametrize("over, field", [
    (dict(targets=np.array([[30.0, 1.0]])), "targets"),  # x = W*c is off the half-open map
    (dict(cell_size=np.float64(-1)), "cell_size"),
    (dict(prior=None), "prior"),
    (dict(extra=np.zeros(2)), "extra"),
    (dict(starts=np.array([[np.nan, 1.0]])), "starts"),
    (dict(elevation=np.zeros((3, 3))), "elevation"),
])
def test_bad_scene_names_the_array(tmp_path, over, field):
    with pytest.raises(SceneError) as e:
        load_scene(write_scene(tmp_path / "s.npz", **over))
    assert e.value.field == field


def test_not_a_scene(tmp_path):
    p = tmp_path / "x.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(SceneError):
        load_scene(p)
    with pytest.raises(SceneError):
        load_scene(tmp_path / "missing.npz")


def test_footprint_side_is_2_alt_tan_half_fov():
    assert footprint_side_m(2.5, 90.0) == pytest.approx(5.0)
    assert footprint_side_m(10.0, 60.0) == pytest.approx(2 * 10 * np.tan(np.radians(30)))


def test_edge_rule_uses_the_target_cells_centre_in_a_closed_square():
    targets = np.array([[10.9, 10.1]])  # its cell (10, 10) has centre (10.5, 10.5)
    # footprint side 5 at x = 13.0: covers [10.5, 15.5]; the cell centre is on the edge: seen
    assert targets_in_footprint(targets, 1.0, 13.0, 10.5, 5.0).tolist() == [0]
    # a hair further east: the centre is outside, although the target point (10.9) is inside
    assert targets_in_footprint(targets, 1.0, 13.01, 10.5, 5.0).tolist() == []
    # without cells the point itself is tested
    assert targets_in_footprint(targets, 0.0, 13.3, 10.1, 5.0).tolist() == [0]


def test_camera_reports_each_target_once():
    cam = Camera(targets_xy_m=np.array([[5.0, 5.0], [50.0, 50.0]]), cell_m=1.0)
    d = cam.look(1.0, 5.0, 5.0, 2.5)
    assert [x.target for x in d] == [0] and d[0].index == 0 and d[0].t_s == 1.0
    assert cam.look(2.0, 5.0, 5.0, 2.5) == []
    assert [x.target for x in cam.look(3.0, 50.0, 50.0, 2.5)] == [1]
    assert cam.look(4.0, 20.0, 20.0, 100.0) == []  # all already seen
