from dataclasses import replace
from pathlib import Path

from gcs.mission import load_mission, load_mission_scene
from gcs.run import make_searcher

DEMO = Path(__file__).resolve().parents[1] / "missions" / "demo.toml"


def test_an_agent_flying_one_vehicle_still_knows_the_fleets_start_points():
    """`gcs agent` flies one vehicle of a mission; its planner ranks the endgame's work
    bands by every vehicle's start point, so it must know the whole fleet's."""
    whole = load_mission(DEMO)
    one = replace(whole, vehicles=whole.vehicles[1:2])
    scene = load_mission_scene(one)
    vid = one.vehicles[0].id
    alone = make_searcher(one, scene, vid)
    fleet = make_searcher(one, scene, vid, whole)
    assert set(alone.planner.starts_xy_m) == {vid}
    assert set(fleet.planner.starts_xy_m) == {v.id for v in whole.vehicles}
