"""The simulated camera component: detections as CAMERA_TRACKING_GEO_STATUS and interval
photos as CAMERA_IMAGE_CAPTURED, over real UDP (the rules: vehicle_sim/detection.py,
vehicle_sim/camera_link.py); and the reporting rule itself on a manual timeline."""

import math

import numpy as np
import pytest
from vsim_helpers import (
    M,
    Timeline,
    arm_and_takeoff_px4,
    request_rates,
    send_position,
    stream_for,
)

from vehicle_sim.detection import DetectionReporter, Target
from vehicle_sim.geo import DEFAULT_ORIGIN
from vehicle_sim.scene import load_scene

ACTIVE, IDLE = M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, M.CAMERA_TRACKING_STATUS_FLAGS_IDLE
SPEEDUP = 5.0


def test_reporter_reports_at_once_tracks_at_4_hz_for_3_s_then_idles():
    sent = []
    rep = DetectionReporter(lambda m: sent.append((t, m)), DEFAULT_ORIGIN, lambda: (0, 0, 10))
    a = Target(index=3, x_m=0.0, y_m=0.0, z_m=0.0)
    t = 0.0
    rep.tick(t)
    assert [m.tracking_status for _, m in sent] == [IDLE]
    t = 0.5
    assert rep.frame(t, [a]) == [a]  # new: at once
    assert sent[-1][1].tracking_status == ACTIVE and sent[-1][1].dist == pytest.approx(10.0)
    while t < 1.5:  # in view for 1 s more
        t = round(t + 0.02, 2)
        if round(t * 10) == t * 10:
            assert rep.frame(t, [a]) == []  # seen again: not new
        rep.tick(t)
    while t < 6.0:  # out of view
        t = round(t + 0.02, 2)
        rep.tick(t)
    active = [ts for ts, m in sent if m.tracking_status == ACTIVE]
    idle = [ts for ts, m in sent if m.tracking_status == IDLE and ts > 0]
    gaps = np.diff(active)
    assert np.allclose(gaps, 0.25, atol=0.021)  # 4 Hz
    assert active[-1] == pytest.approx(1.5 + 3.0, abs=0.26)  # until 3 s after the last sighting
    assert idle[0] == pytest.approx(active[-1], abs=0.05) and np.allclose(np.diff(idle), 1.0)
    assert rep.reported == [3]


def test_reporter_miss_probability_is_seeded():
    def run(seed):
        rep = DetectionReporter(lambda m: None, DEFAULT_ORIGIN, lambda: (0, 0, 0),
                                p_detect=0.3, seed=seed)
        rep.frame(0.1, [Target(index=k, x_m=k, y_m=0.0, z_m=0.0) for k in range(20)])
        return rep.reported
    assert run(1) == run(1) and run(1) != run(2)
    assert 2 <= len(run(1)) <= 12


def scene(tmp_path):
    p = tmp_path / "s.npz"
    # target 0 right under the start (10, 10); target 1 4 m east: outside the 5 m footprint
    # of a hover at 2.5 m (its cell centre 14.5 is 4.5 m away, more than 2.5)
    np.savez(p, prior=np.ones((20, 30)), cell_size=np.float64(1.0),
             targets=np.array([[10.3, 10.2], [14.0, 10.0]]), starts=np.array([[10.0, 10.0]]))
    return load_scene(p)


@pytest.mark.integration
def test_a_target_is_reported_tracked_for_3_s_after_its_last_sighting_then_idle(start_sim,
                                                                                 tmp_path):
    sim = start_sim(profile="px4", speedup=SPEEDUP, scene=scene(tmp_path),
                    starts=[(10.0, 10.0)])
    c = start_sim.client(sim.ports()[0])
    c.recv("HEARTBEAT", cond=lambda h: h.get_srcComponent() == M.MAV_COMP_ID_CAMERA
           and h.type == M.MAV_TYPE_CAMERA)
    request_rates(c, {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0})
    arm_and_takeoff_px4(c)
    tl = Timeline(c)
    first, _ = tl.take("CAMERA_TRACKING_GEO_STATUS", 3.0, lambda m: m.tracking_status == ACTIVE)
    assert first.get_srcSystem() == 1 and first.get_srcComponent() == M.MAV_COMP_ID_CAMERA
    lat, lon, _ = DEFAULT_ORIGIN.enu_to_wgs84(10.3, 10.2, 0.0)
    assert (first.lat, first.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert first.alt == pytest.approx(488.0)  # the target's AMSL altitude (flat scene)
    assert (first.h_acc, first.v_acc, first.vel_n, first.vel_e, first.vel_d) == \
        (0.5, 0.5, 0.0, 0.0, 0.0)
    assert math.isnan(first.vel_acc) and math.isnan(first.hdg) and math.isnan(first.hdg_acc)
    assert first.camera_device_id == 0
    assert 0.3 < first.dist < 2.6  # detected on the way up: slant range then
    # hovering over it: tracked at 4 Hz
    rec = tl.record(2.0 / SPEEDUP)
    t = [ts for ts, m in rec if m.get_type() == "CAMERA_TRACKING_GEO_STATUS"]
    assert all(m.tracking_status == ACTIVE for _, m in rec
               if m.get_type() == "CAMERA_TRACKING_GEO_STATUS")
    assert len(t) == pytest.approx(8, abs=2)
    # fly 8 m north: out of view when north of 3 m (the cell centre 10.5 leaves the
    # footprint's 2.5 m half side); reports go on for 3 s after the last sighting
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    send_position(c, 8.0, 0.0, -2.5)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
    rec = []
    for _ in range(40):
        send_position(c, 8.0, 0.0, -2.5)
        rec += tl.record(0.1)
        if any(m.get_type() == "CAMERA_TRACKING_GEO_STATUS" and m.tracking_status == IDLE
               for _, m in rec[-50:]):
            break
    rec += tl.record(2.2 / SPEEDUP)
    last_in_view = max(m.time_boot_ms for _, m in rec
                       if m.get_type() == "LOCAL_POSITION_NED" and m.x <= 3.0)
    geo = [(ts, m) for ts, m in rec if m.get_type() == "CAMERA_TRACKING_GEO_STATUS"]
    last_active = max(ts for ts, m in geo if m.tracking_status == ACTIVE)
    assert last_active - last_in_view == pytest.approx(3000, abs=400)
    idle = [ts for ts, m in geo if m.tracking_status == IDLE]
    assert idle and all(ts > last_active for ts in idle)
    assert all(m.lat == 0 and math.isnan(m.alt) for _, m in geo if m.tracking_status == IDLE)
    if len(idle) >= 2:
        assert idle[1] - idle[0] == pytest.approx(1000, abs=150)  # 1 Hz
    # target 1 was never in view
    lat1, lon1, _ = DEFAULT_ORIGIN.enu_to_wgs84(14.0, 10.0, 0.0)
    assert not any(m.lat == round(lat1 * 1e7) for _, m in geo)
    v = sim.running.vehicles[0]
    assert [d.target for d in v.camera.detections] == [0]
    side = 2 * 2.5 * math.tan(math.radians(45))
    assert side == pytest.approx(5.0)


@pytest.mark.integration
def test_interval_photos_are_captured_images_not_detections(start_sim, tmp_path):
    sim = start_sim(profile="px4", speedup=SPEEDUP, scene=scene(tmp_path),
                    starts=[(10.0, 10.0)], photo_interval_s=1.0)
    c = start_sim.client(sim.ports()[0])
    request_rates(c)
    st = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS,
                   comp=M.MAV_COMP_ID_CAMERA)
    assert st.result == M.MAV_RESULT_ACCEPTED
    assert c.recv("CAMERA_CAPTURE_STATUS").image_count == 0  # none on the ground
    arm_and_takeoff_px4(c)
    stream_for(c, 3.0 / SPEEDUP, 10, lambda: None)
    photos = list(c.box.get("CAMERA_IMAGE_CAPTURED", []))
    assert len(photos) >= 3
    assert [p.image_index for p in photos] == list(range(len(photos)))
    assert [p.file_url for p in photos[:2]] == ["photo_0000.jpg", "photo_0001.jpg"]
    assert all(p.capture_result == 1 and p.get_srcComponent() == M.MAV_COMP_ID_CAMERA
               for p in photos)
    gaps = np.diff([p.time_boot_ms for p in photos])
    assert np.allclose(gaps, 1000, atol=21)
    gpi = c.recv("GLOBAL_POSITION_INT", fresh=True)
    last = photos[-1]
    assert abs(last.lat - gpi.lat) < 5 and abs(last.lon - gpi.lon) < 5  # the vehicle's own
    assert last.relative_alt == pytest.approx(2500, abs=100)
    status = c.recv("CAMERA_CAPTURE_STATUS", fresh=True)
    assert status.image_count >= len(photos) and status.image_interval == 1.0
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED, 1,
                    comp=M.MAV_COMP_ID_CAMERA)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    again = c.recv("CAMERA_IMAGE_CAPTURED", cond=lambda p: p.image_index == 1)
    assert (again.lat, again.time_boot_ms) == (photos[1].lat, photos[1].time_boot_ms)
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED, 500,
                    comp=M.MAV_COMP_ID_CAMERA)
    assert ack.result == M.MAV_RESULT_DENIED
    # the target under the start was detected, and reported as tracking, not as a photo
    assert sim.running.cameras[0].reporter.reported == [0]
