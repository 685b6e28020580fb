"""gcs simulate on emulated links (fast time): same results on ideal links, every target
found whatever the loss, no target known twice."""

from __future__ import annotations

import dataclasses

import pytest

from gcs.mission.generators import generate_scene
from gcs.mission.network import NetworkSpec
from gcs.peers.linkmodel import LinkParams, NetworkModel
from gcs.planner.config import SearchSettings
from gcs.sim import SimVehicle, simulate

THREE = [SimVehicle(id=1, start_xy_m=(8.0, 2.0)), SimVehicle(id=2, start_xy_m=(30.0, 2.0)),
         SimVehicle(id=3, start_xy_m=(52.0, 2.0))]


def _scene():
    return generate_scene("blobs", 3, {"width_m": 60.0, "height_m": 45.0, "n_blobs": 3,
                                       "n_targets": 6})


def _run(scene, network=None, vehicles=THREE):
    return simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                    settings=SearchSettings(), vehicles=vehicles, time_budget_s=1500.0,
                    network=network)


def _net(**link) -> NetworkSpec:
    return NetworkSpec(model=NetworkModel(default=LinkParams(**link), seed=1),
                       peer_timeout_s=1e9, extrapolate_max_s=0.0)


def test_ideal_links_give_the_same_run_as_no_network():
    scene = _scene()
    plain = _run(scene)
    ideal = _run(scene, _net())
    net = ideal.metrics.pop("network")
    assert ideal.metrics == plain.metrics
    assert net["messages_sent"] == net["messages_delivered"] > 0
    for vid, track in plain.tracks.items():
        assert (track == ideal.tracks[vid]).all()


def test_total_loss_each_vehicle_searches_alone_and_finds_everything():
    scene = _scene()
    r = _run(scene, _net(drop_probability=1.0))
    m = r.metrics
    assert m["targets_found"] == m["targets_total"] == len(scene.targets_xy_m)
    net = m["network"]
    assert net["messages_delivered"] == 0 and net["lost"]["drop"] == net["messages_sent"]
    # nobody heard anybody: each vehicle knows only its own detections
    assert sum(net["found_known_by_vehicle"].values()) == m["targets_found"]


@pytest.mark.parametrize("link", [dict(drop_probability=0.5, latency_s=0.2, jitter_s=0.1),
                                  dict(drop_probability=0.2, latency_s=1.0, jitter_s=0.5)])
def test_lossy_links_still_find_every_target_once(link):
    scene = _scene()
    a, b = _run(scene, _net(**link)), _run(scene, _net(**link))
    assert a.metrics == b.metrics  # seeded: reproducible
    m = a.metrics
    assert m["targets_found"] == m["targets_total"]
    net = m["network"]
    assert 0 < net["messages_delivered"] < net["messages_sent"]
    assert net["found_known_not_found"] == []
    assert all(0 < n <= m["targets_total"] for n in net["found_known_by_vehicle"].values())


def test_out_of_range_peers_hear_nothing():
    scene = _scene()
    two = [THREE[0], THREE[2]]  # 44 m apart at the start
    r = _run(scene, _net(range_m=5.0), vehicles=two)
    net = r.metrics["network"]
    assert net["lost"]["range"] > 0
    assert r.metrics["targets_found"] == r.metrics["targets_total"]


def test_network_spec_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        _net().bus = "zenoh"
