"""The simulated camera component reports detections over MAVLink (real UDP)."""

import math

import numpy as np
import pytest
from vsim_helpers import M, arm_and_takeoff_px4, wait_for

from vehicle_sim.geo import DEFAULT_ORIGIN
from vehicle_sim.scene import load_scene

pytestmark = pytest.mark.integration


def test_target_under_the_vehicle_is_reported_and_one_outside_never(start_sim, tmp_path):
    p = tmp_path / "s.npz"
    # target 0 right under the start (10, 10); target 1 4 m east: outside the 5 m footprint
    # of a hover at 2.5 m (its cell centre 14.5 is 4.5 m away, more than 2.5)
    np.savez(p, prior=np.ones((20, 30)), cell_size=np.float64(1.0),
             targets=np.array([[10.3, 10.2], [14.0, 10.0]]), starts=np.array([[10.0, 10.0]]))
    scene = load_scene(p)
    sim = start_sim(profile="px4", speedup=5.0, scene=scene, starts=[(10.0, 10.0)])
    c = start_sim.client(sim.ports()[0])
    c.recv("HEARTBEAT", cond=lambda h: h.get_srcComponent() == M.MAV_COMP_ID_CAMERA
           and h.type == M.MAV_TYPE_CAMERA)
    arm_and_takeoff_px4(c)
    cap = c.recv("CAMERA_TRACKING_GEO_STATUS", timeout=5.0)
    assert cap.get_srcSystem() == 1 and cap.get_srcComponent() == M.MAV_COMP_ID_CAMERA
    assert cap.tracking_status == M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    lat, lon, _ = DEFAULT_ORIGIN.enu_to_wgs84(10.3, 10.2, 0.0)
    assert cap.lat == round(lat * 1e7) and cap.lon == round(lon * 1e7)
    # hover 3 s more: target 1 is never reported
    t0 = c.recv("LOCAL_POSITION_NED", fresh=True).time_boot_ms
    wait_for(c, lambda m: m.time_boot_ms > t0 + 3000, "3 s", 5.0, "LOCAL_POSITION_NED")
    lat1, lon1, _ = DEFAULT_ORIGIN.enu_to_wgs84(14.0, 10.0, 0.0)
    assert all(m.lat != round(lat1 * 1e7) for m in c.box.get("CAMERA_TRACKING_GEO_STATUS", []))
    v = sim.running.vehicles[0]
    assert [d.target for d in v.camera.detections] == [0]
    side = 2 * v.state().alt_m * math.tan(math.radians(45))
    assert side == pytest.approx(5.0, abs=0.2)
