"""Hold the line: the scene where the paper's method thrashed, shrunk to run in about a
second. With the endgame, the default planner must beat zig-zag there with a margin.

The scene (tests/planner/data/thrash.toml) was picked from 8 generator seeds of a small
rough-prior tidal flat as one where the literal method thrashes. Over all 8 seeds we
measured (find-all path / zig-zag's): lookahead-paper 1.51 on average, lookahead 0.80.
"""

from dataclasses import replace
from pathlib import Path

import pytest

from gcs.mission import load_mission, load_mission_scene
from gcs.sim import fleet_for, simulate

MISSION = Path(__file__).parent / "data" / "thrash.toml"


def _fly(planner: str) -> dict:
    mission = load_mission(MISSION)
    scene = load_mission_scene(mission)
    return simulate(
        grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
        settings=replace(mission.search, planner=planner),
        vehicles=fleet_for(mission, scene, None), time_budget_s=mission.time_budget_s,
        dt_s=mission.sim.dt_s, seed=mission.sim.seed, mission_name=mission.name,
    ).metrics


@pytest.fixture(scope="module")
def zigzag() -> dict:
    return _fly("zigzag")


def _path_to_find_all(m: dict) -> float:
    assert m["targets_found"] == m["targets_total"]
    return m["path_at_found_share_m"]["1.0"]


def test_the_paper_method_alone_thrashes_here(zigzag):
    assert _path_to_find_all(_fly("lookahead-paper")) > 1.2 * _path_to_find_all(zigzag)


def test_the_endgame_beats_zigzag_with_a_margin(zigzag):
    assert _path_to_find_all(_fly("lookahead")) < 0.8 * _path_to_find_all(zigzag)
