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


def test_three_vehicles_sent_to_one_lane_entry_do_not_circle_it_for_ever(monkeypatch):
    """Laying each vehicle's lanes in whichever direction costs less (a variant that was
    measured and not kept: 8% longer single-vehicle paths on scene3) sent all three
    vehicles of scene3, generator seed 26, to one lane's entry at t = 192 s. The
    separation rule then made them circle it: none got within the arrival radius, and
    they circled until the 6000 s budget ran out with a third of the draws' targets
    unfound. The variant is put back here to provoke that convergence: a vehicle that a
    peer is nearer to an entry than must leave it to the peer, so the flight ends."""
    import numpy as np

    import gcs.planner.paper as paper
    from gcs.bench.suite import seeded_mission

    laid = paper.lane_segments

    def cheaper_direction(grid, field, side_m, floor, *, along_x=None):
        ways = [laid(grid, field, side_m, floor, along_x=ax) for ax in (True, False)]
        return min(ways, key=lambda segs: sum(
            float(np.linalg.norm(s.a_xy_m - s.b_xy_m)) + side_m + 6.0 for s in segs))

    monkeypatch.setattr(paper, "lane_segments", cheaper_direction)
    mission = seeded_mission(str(Path(__file__).parents[2] / "missions" / "scene3.toml"), 26)
    scene = load_mission_scene(mission)
    res = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=np.zeros((0, 2)),
                   settings=mission.search, vehicles=fleet_for(mission, scene, 3),
                   time_budget_s=1000.0, dt_s=mission.sim.dt_s, seed=0)
    assert res.metrics["working_time_s"] < 400.0  # every vehicle idle: all searched
    seen = np.zeros(scene.grid.shape, dtype=bool)
    for track in res.tracks.values():
        for _, x, y in track:
            rows, cols = scene.grid.square_slices(x, y, mission.search.sensor_side_m)
            seen[rows, cols] = True
    assert seen.all()
