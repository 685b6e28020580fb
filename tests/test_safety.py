import numpy as np
import pytest

from gcs.planner.grid import Grid
from gcs.safety import KeepIn

BOX = KeepIn.of_grid(Grid(30, 40, 1.0), 1.0)  # x in [1, 39], y in [1, 29]


def test_inside_setpoints_pass_unchanged():
    p, v, a = np.array([20.0, 15.0]), np.array([2.0, -1.0]), np.array([0.5, 0.5])
    q, w, b, corrected = BOX.apply(p, v, a)
    assert not corrected
    assert np.array_equal(q, p) and np.array_equal(w, v) and np.array_equal(b, a)


@pytest.mark.parametrize("p, v, expect_p, expect_v", [
    ((41.5, 15.0), (2.0, 1.0), (39.0, 15.0), (0.0, 1.0)),     # east edge: outward vx dropped
    ((-0.5, 15.0), (-1.0, 0.0), (1.0, 15.0), (0.0, 0.0)),     # west edge
    ((20.0, 29.5), (0.0, 1.5), (20.0, 29.0), (0.0, 0.0)),     # north edge
    ((20.0, 0.2), (0.3, -2.0), (20.0, 1.0), (0.3, 0.0)),      # south edge
    ((45.0, -3.0), (2.0, -2.0), (39.0, 1.0), (0.0, 0.0)),     # a corner
    ((41.5, 15.0), (-1.0, 0.0), (39.0, 15.0), (-1.0, 0.0)),   # already heading back in
])
def test_outside_setpoints_are_moved_in_and_stop_heading_out(p, v, expect_p, expect_v):
    q, w, b, corrected = BOX.apply(np.array(p), np.array(v), np.array(v))
    assert corrected
    assert np.allclose(q, expect_p) and np.allclose(w, expect_v) and np.allclose(b, expect_v)


def test_a_map_narrower_than_twice_the_margin_keeps_its_centre_line():
    box = KeepIn.of_grid(Grid(1, 40, 1.0), 1.0)
    q, _, _, _ = box.apply(np.array([10.0, 0.9]), np.zeros(2), np.zeros(2))
    assert q[1] == pytest.approx(0.5)
