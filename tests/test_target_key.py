"""Which target a camera detection counts as (gcs.run.target_key_for)."""

import numpy as np

from gcs.link.camera import CameraDetection
from gcs.mission.scene import Scene
from gcs.run import target_key_for


def _scene() -> Scene:
    return Scene(prior=np.ones((20, 30)), cell_m=1.0,
                 targets_xy_m=np.array([[5.5, 5.5], [20.5, 10.5]]))


def _det(label: str) -> CameraDetection:
    return CameraDetection(sysid=1, index=0, boot_t_s=1.0, lat_deg=0.0, lon_deg=0.0,
                           alt_amsl_m=10.0, label=label)


def test_a_label_naming_one_of_the_targets_is_that_target():
    key = target_key_for(_scene())
    assert key(_det("vsim:target=1"), (0.5, 0.5, 0.0)) == 1


def test_a_label_naming_no_target_falls_back_to_the_position_and_makes_no_phantom():
    key = target_key_for(_scene())
    # out of range, negative, not a number: judged by where it was seen instead
    for label in ("vsim:target=7", "vsim:target=-1", "vsim:target=x"):
        assert key(_det(label), (20.4, 10.6, 0.0)) == 1  # within a cell of target 1
        far = key(_det(label), (15.5, 15.5, 0.0))  # near no target: its cell, negative
        assert far == -(1 + 15 * 30 + 15)
    # so however many such labels arrive, they name at most the scene's targets and cells
    keys = {key(_det(f"vsim:target={k}"), (5.5, 5.5, 0.0)) for k in range(2, 50)}
    assert keys == {0}
