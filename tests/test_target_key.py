"""Which target a detection counts as (gcs.run.target_key_for)."""

import numpy as np

from gcs.link.detections import Detection
from gcs.mission.scene import Scene
from gcs.run import target_key_for


def _scene() -> Scene:
    return Scene(prior=np.ones((20, 30)), cell_m=1.0,
                 targets_xy_m=np.array([[5.5, 5.5], [20.5, 10.5]]))


def _det() -> Detection:
    return Detection(sysid=1, component=100, lat_deg=0.0, lon_deg=0.0, alt_amsl_m=10.0,
                     h_acc_m=0.5)


def test_a_detection_within_a_cell_and_a_half_of_a_known_target_is_that_target():
    key = target_key_for(_scene())
    assert key(_det(), (20.4, 10.6, 0.0)) == 1
    assert key(_det(), (5.5 + 1.4, 5.5, 0.0)) == 0


def test_a_detection_near_no_known_target_is_its_cell_and_never_a_phantom_target():
    key = target_key_for(_scene())
    far = key(_det(), (15.5, 15.5, 0.0))  # near no target: its cell, negative
    assert far == -(1 + 15 * 30 + 15)
    # however many detections arrive, they name the scene's targets or cells, never more
    keys = {key(_det(), (x + 0.5, y + 0.5, 0.0)) for x in range(30) for y in range(20)}
    assert {k for k in keys if k >= 0} == {0, 1}
