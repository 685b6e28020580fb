"""Two instances at two start points of a mission report their own homes (within 1 m)."""

from __future__ import annotations

from pathlib import Path

import pytest
from sitl_helpers import connect, distance_m, request_interval, wait_message

from gcs.mission import load_mission
from gcs.sitl import mission_homes

pytestmark = pytest.mark.sitl

MISSION = """\
[mission]
name = "two-homes"
time_budget_s = 60.0
origin = [47.3980, 8.5460, 500.0]

[scene]
generator = "blobs"
seed = 1
width_m = 200.0
height_m = 150.0
n_blobs = 2
n_targets = 3

[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0

[[vehicles]]
id = 3
start = [10.0, 5.0]

[[vehicles]]
id = 5
start = [170.0, 120.0]
"""
GLOBAL_POSITION_INT, HOME_POSITION = 33, 242


def _position(msg) -> tuple[float, float, float]:
    if msg.get_type() == "HOME_POSITION":
        return msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
    return msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3


@pytest.mark.parametrize("autopilot,speedup", [("ardupilot", 5), ("px4", 2)])
def test_each_instance_reports_its_requested_home(tmp_path: Path, start_mission_fleet,
                                                  autopilot, speedup):
    path = tmp_path / "two.toml"
    path.write_text(MISSION)
    mission = load_mission(path)
    homes = mission_homes(mission)
    assert distance_m(homes[0].lat_deg, homes[0].lon_deg, homes[1].lat_deg,
                      homes[1].lon_deg) > 150  # two really different points
    fleet = start_mission_fleet(mission, autopilot, speedup=speedup)
    for k, (vehicle, home) in enumerate(zip(mission.vehicles, homes, strict=True)):
        m = connect(fleet.ground_connection(k))
        try:
            def ask(m=m, sysid=vehicle.id):
                if autopilot == "ardupilot":  # no telemetry until asked
                    request_interval(m, sysid, GLOBAL_POSITION_INT, 5)
                    request_interval(m, sysid, HOME_POSITION, 1)
            for kind in ("GLOBAL_POSITION_INT", "HOME_POSITION"):
                msg = wait_message(m, kind, 30.0, sysid=vehicle.id, on_idle=ask,
                                   cond=lambda msg: _position(msg)[0] != 0)
                assert msg is not None, f"vehicle {vehicle.id}: no {kind}"
                lat, lon, alt = _position(msg)
                off = distance_m(lat, lon, home.lat_deg, home.lon_deg)
                assert off < 1.0, f"vehicle {vehicle.id} {kind}: {off:.2f} m from home"
                assert abs(alt - home.alt_m) < 1.0, f"vehicle {vehicle.id} {kind}: alt {alt}"
        finally:
            m.close()
