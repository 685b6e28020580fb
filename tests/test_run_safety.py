"""The safety envelope in a real ``gcs run --sim`` (integration): two vehicles that start
close together inside a concave geofence, both flying ``global-max`` (each to the map's
best box: the same one, so without the envelope they fly as a pair). Every setpoint in
the tlogs, read with pymavlink's own tlog reader, is finite, inside the fence by its
margin, within the altitude limits, and never closer than ``min_separation_m`` to the
other vehicle's setpoint of the same moment."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.geo import GeoOrigin, LocalFrame
from gcs.mission import load_mission, load_mission_scene
from gcs.safety import Fence
from gcs.sim import fleet_for, simulate
from tests.test_run import gcs_run, two_vehicle_mission

pytestmark = pytest.mark.integration

#: a U over the 40 m x 30 m map: the notch x in (15, 25), y > 14 is outside
FENCE = [(0, 0), (40, 0), (40, 30), (25, 30), (25, 14), (15, 14), (15, 30), (0, 30)]
MIN_SEP_M = 4.0
STARTS = ((18.0, 2.5), (22.5, 2.5))  # 4.5 m apart: inside the 5 m guard from the start


def read_tlog(tlog: Path, geo: GeoOrigin) -> dict:
    """Setpoints (time, scene x, y, altitude above home, and whether every field is
    finite) and reported positions (time, scene x, y) from one vehicle's tlog."""
    m = mavutil.mavlink_connection(str(tlog))
    raw, pos, origin = [], [], None
    while (msg := m.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "GPS_GLOBAL_ORIGIN" and origin is None:
            origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            raw.append((m.timestamp, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz,
                        msg.afx, msg.afy, msg.afz))
        elif kind == "LOCAL_POSITION_NED":
            pos.append((m.timestamp, msg.x, msg.y, msg.z))
    assert origin is not None and raw
    frame = LocalFrame.from_wgs84_origin(geo, *origin)
    sp = [(t, *frame.ned_to_scene(x, y, z)[:2], -z, bool(np.isfinite(rest).all()))
          for t, x, y, z, *rest in raw]
    at = [(t, *frame.ned_to_scene(x, y, z)[:2]) for t, x, y, z in pos]
    return {"setpoints": np.array(sp, dtype=float), "positions": np.array(at, dtype=float)}


def same_moment_distances(a: np.ndarray, b: np.ndarray, within_s: float) -> np.ndarray:
    """For each row of ``a``, the distance to ``b``'s latest row at or before it (rows
    of ``b`` older than ``within_s`` are no match)."""
    k = np.searchsorted(b[:, 0], a[:, 0], side="right") - 1
    ok = (k >= 0) & (a[:, 0] - b[np.maximum(k, 0), 0] <= within_s)
    j = k[ok]
    return np.hypot(a[ok, 1] - b[j, 1], a[ok, 2] - b[j, 2])


@pytest.fixture(scope="module")
def close_start(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("close")
    fence = ", ".join(f"[{x}, {y}]" for x, y in FENCE)
    mission = two_vehicle_mission(
        tmp / "close.toml", "close", budget_s=90.0, starts=STARTS,
        tables=f"[safety]\ngeofence = [{fence}]\nmin_separation_m = {MIN_SEP_M}\n")
    mission.write_text(mission.read_text().replace('planner = "lookahead"',
                                                   'planner = "global-max"'))
    out = tmp / "out"
    proc = gcs_run(mission, out)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    m = load_mission(mission)
    geo = GeoOrigin(lat_deg=m.origin[0], lon_deg=m.origin[1], alt_m=m.origin[2])
    logs = {v["id"]: read_tlog(out / f"vehicle{v['id']}.tlog", geo)
            for v in report["vehicle_runs"]}
    return m, report, logs, proc


def test_without_the_envelope_these_two_would_fly_as_a_pair(close_start):
    m, _, _, _ = close_start
    scene = load_mission_scene(m)
    r = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                 settings=m.search, vehicles=fleet_for(m, scene, None),
                 time_budget_s=m.time_budget_s, safety=None)
    a, b = r.tracks[1], r.tracks[2]
    n = min(len(a), len(b))
    assert np.hypot(*(a[:n, 1:] - b[:n, 1:]).T).min() < 1.0


def test_both_vehicles_fly_and_the_envelope_kept_them_apart(close_start):
    _, r, _, proc = close_start
    for v in r["vehicle_runs"]:
        assert v["error"] is None and v["phase"] == "done", v
        assert set(v["safety"]) == {"nonfinite", "fence", "altitude", "speed", "accel",
                                    "separation"}
        assert v["safety"]["nonfinite"] == 0
    assert sum(v["safety"]["separation"] for v in r["vehicle_runs"]) > 0
    assert "safety: separation" in proc.stderr  # logged, one line


def test_every_setpoint_is_finite_inside_the_fence_and_within_the_altitude_limits(close_start):
    m, _, logs, _ = close_start
    fence = Fence.polygon(FENCE, m.safety.fence_margin_m - 1e-3)
    for log in logs.values():
        sp = log["setpoints"]
        assert sp[:, 4].all()  # every field finite
        assert all(fence.allows(p) for p in sp[:, 1:3])
        assert (sp[:, 3] >= m.safety.min_alt_m).all() and (sp[:, 3] <= m.safety.max_alt_m).all()


def test_the_two_vehicles_setpoints_never_come_closer_than_the_minimum_separation(close_start):
    _, r, logs, _ = close_start
    a, b = logs[1]["setpoints"], logs[2]["setpoints"]
    d = np.concatenate([same_moment_distances(a, b, 0.2), same_moment_distances(b, a, 0.2)])
    both = [((x[:, 0] >= y[0, 0]) & (x[:, 0] <= y[-1, 0])).sum() for x, y in ((a, b), (b, a))]
    assert len(d) > 0.9 * sum(both)  # nearly every setpoint sent while both streamed
    assert d.min() >= MIN_SEP_M, d.min()
    # and the vehicles themselves, as they reported their positions during the search
    t0 = r["run"]["search_start_tlog_s"]
    end = t0 + min(v["search_end_t_s"] for v in r["vehicle_runs"])
    pa, pb = (logs[k]["positions"] for k in (1, 2))
    pa, pb = (p[(p[:, 0] >= t0) & (p[:, 0] <= end)] for p in (pa, pb))
    assert same_moment_distances(pa, pb, 0.2).min() >= MIN_SEP_M
