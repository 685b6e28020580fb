"""The [safety] table: defaults, a geofence polygon, and one-line errors naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.mission import MissionFileError, load_mission, load_mission_scene
from gcs.mission.safety import SafetySpec
from gcs.safety import mission_fence

BASE = """\
[mission]
name = "fence"
time_budget_s = 600.0
[scene]
generator = "blobs"
seed = 1
width_m = 60
height_m = 40
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
{safety}
[[vehicles]]
id = 1
start = [10.0, 2.5]
[[vehicles]]
id = 2
start = [{x2}, 2.5]
"""
L_SHAPE = "[[0, 0], [60, 0], [60, 20], [20, 20], [20, 40], [0, 40]]"


def _load(tmp_path: Path, safety: str = "", x2: float = 20.0, scene: bool = False):
    path = tmp_path / "mission.toml"
    path.write_text(BASE.format(safety=safety, x2=x2))
    mission = load_mission(path)
    return (mission, load_mission_scene(mission)) if scene else mission


def test_defaults_without_a_safety_table(tmp_path: Path) -> None:
    m = _load(tmp_path)
    assert m.safety == SafetySpec() == SafetySpec(geofence=None, fence_margin_m=1.0,
                                                  min_alt_m=1.0, max_alt_m=120.0,
                                                  min_separation_m=3.0)


def test_a_geofence_polygon_and_its_settings_load(tmp_path: Path) -> None:
    m, scene = _load(tmp_path, f"[safety]\ngeofence = {L_SHAPE}\nfence_margin_m = 2\n"
                               "min_alt_m = 2\nmax_alt_m = 50\nmin_separation_m = 4.5",
                     scene=True)
    assert m.safety.geofence == ((0, 0), (60, 0), (60, 20), (20, 20), (20, 40), (0, 40))
    assert m.safety.fence_margin_m == 2.0 and m.safety.min_separation_m == 4.5
    fence = mission_fence(m.safety, scene.grid)
    assert fence.allows((10.0, 30.0)) and not fence.allows((40.0, 30.0))
    assert not fence.allows((10.0, 1.0))  # within the 2 m margin


def test_a_closed_ring_drops_its_repeated_vertex(tmp_path: Path) -> None:
    m = _load(tmp_path, "[safety]\ngeofence = [[0, 0], [60, 0], [60, 40], [0, 0]]")
    assert m.safety.geofence == ((0, 0), (60, 0), (60, 40))


@pytest.mark.parametrize("safety, x2, field, fragment", [
    ("geofence = [[0, 0], [60, 0]]", 20.0, "safety.geofence", "at least 3 vertices"),
    ("geofence = [[0, 0], [60, 40], [60, 0], [0, 40]]", 20.0, "safety.geofence",
     "simple polygon"),
    ("geofence = [[0, 0], [60, 0], [nan, 40]]", 20.0, "safety.geofence", "finite"),
    ("geofence = [[0, 0], [60, 0], [inf, 40]]", 20.0, "safety.geofence", "finite"),
    ("geofence = [[0, 0], [60, 0], [true, 40]]", 20.0, "safety.geofence", "[x_m, y_m]"),
    ("geofence = [[0, 0, 1], [60, 0], [0, 40]]", 20.0, "safety.geofence", "[x_m, y_m]"),
    ("geofence = 'map'", 20.0, "safety.geofence", "[x_m, y_m]"),
    ("geofence = [[0, 0], [60, 0], [60, 1.5], [0, 1.5]]", 20.0, "safety.geofence",
     "too narrow"),
    ("fence_margin_m = -1", 20.0, "safety.fence_margin_m", "0 to 100"),
    ("min_separation_m = 0", 20.0, "safety.min_separation_m", "positive"),
    ("min_separation_m = nan", 20.0, "safety.min_separation_m", "positive"),
    ("min_alt_m = 5\nmax_alt_m = 4", 20.0, "safety.max_alt_m", "more than safety.min_alt_m"),
    ("min_alt_m = 16", 20.0, "safety.min_alt_m", "search altitude 15 m"),
    ("max_alt_m = 12", 20.0, "safety.max_alt_m", "search altitude 15 m"),
    ("max_alt_m = 22", 20.0, "run.rtl_alt_m", "highest return altitude (25 m for 2"),
    ("speed_limit = 3", 20.0, "safety.speed_limit", "unknown key"),
    ("", 12.0, "vehicles[1].start", "at least safety.min_separation_m = 3 m"),
])
def test_bad_safety_keys_are_one_line_errors_naming_the_field(tmp_path, safety, x2, field,
                                                             fragment) -> None:
    with pytest.raises(MissionFileError) as info:
        _load(tmp_path, "[safety]\n" + safety, x2=x2)
    err = info.value
    assert err.field == field and fragment in err.reason, str(err)
    assert "\n" not in str(err)


@pytest.mark.parametrize("fence, field, fragment", [
    ("[[0, 0], [70, 0], [70, 40], [0, 40]]", "safety.geofence", "on the scene's map"),
    ("[[15, 0], [60, 0], [60, 40], [15, 40]]", "vehicles[0].start", "inside safety.geofence"),
])
def test_a_geofence_off_the_map_or_without_the_starts_is_refused(tmp_path, fence, field,
                                                                 fragment) -> None:
    with pytest.raises(MissionFileError) as info:
        _load(tmp_path, f"[safety]\ngeofence = {fence}", scene=True)
    assert info.value.field == field and fragment in info.value.reason, str(info.value)
