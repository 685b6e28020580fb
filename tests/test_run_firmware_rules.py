"""``gcs run --sim`` against the firmware's rules that the ground once assumed away: an
EKF origin that is not home, an ArduPilot that streams nothing until asked and is not
ready to arm for ~41 s after boot, a battery without a current sensor (-1), a camera
taking interval photos next to its detections, and the camera's own heartbeat on the
vehicle's system."""

from __future__ import annotations

import json
import statistics

from pymavlink import mavutil
from test_run import gcs_run, two_vehicle_mission

SEARCH_ALT_M = 12.0


def test_a_mission_flies_by_the_firmwares_rules(tmp_path):
    mission = two_vehicle_mission(
        tmp_path / "rules.toml", "rules", budget_s=600.0,
        tables=f"[run]\nsearch_alt_m = {SEARCH_ALT_M}\n",
        vehicle2='autopilot = "ardupilot"\nsim_params = { BATT_MONITOR = 3 }\n')
    text = mission.read_text().replace(
        "id = 1\n", "id = 1\nsim_origin_offset_m = [3.0, -2.0, -1.5]\n"
                    "sim_photo_interval_s = 1.0\n", 1)
    mission.write_text(text)
    out = tmp_path / "out"
    proc = gcs_run(mission, out, timeout_s=200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == r["targets_total"] == 3
    runs = {v["id"]: v for v in r["vehicle_runs"]}
    for v in runs.values():
        assert v["error"] is None and v["phase"] == "done", v
        assert v["landed_at_end"] and not v["armed_at_end"], v
        # the camera's HEARTBEAT (component 100) was seen and kept apart from the vehicle
        assert v["link"]["components"].get("100") == "CAMERA", v["link"]["components"]
        # every stream the ground relies on was asked for and granted
        assert set(v["link"]["stream_requests"].values()) == {"ACCEPTED"}, v["link"]
    # ArduPilot: nothing streamed until asked, and arming refused until its EKF is ready
    # (the ground waited and tried again instead of failing)
    ap = runs[2]
    m = mavutil.mavlink_connection(str(out / "vehicle2.tlog"))
    first_hb = armed = None
    while (msg := m.recv_match(type=["HEARTBEAT", "COMMAND_ACK"])) is not None:
        if msg.get_srcSystem() != 2 or msg.get_srcComponent() != 1:
            continue
        if msg.get_type() == "HEARTBEAT" and first_hb is None:
            first_hb = msg._timestamp
        if msg.get_type() == "COMMAND_ACK" and msg.command == 400 and msg.result == 0:
            armed = msg._timestamp
            break
    # tlog stamps are mission time: the arm was taken only once the EKF was ready
    assert first_hb is not None and armed is not None and armed - first_hb > 30.0
    assert any("battery charge unknown" in n for n in ap["notes"]), ap["notes"]
    # photos every second: counted, never detections; detections are the true targets
    px4 = runs[1]
    assert px4["link"]["detector"]["photos"] > 20, px4["link"]["detector"]
    keys = [d["target"] for d in px4["detections"]]
    assert len(keys) == len(set(keys)) <= 3
    # the origin 1.5 m above home: the vehicle still searched at the search altitude
    # above home (GLOBAL_POSITION_INT.relative_alt), not 1.5 m off
    m = mavutil.mavlink_connection(str(out / "vehicle1.tlog"))
    t0 = r["run"]["search_start_tlog_s"]
    alts = []
    while (msg := m.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        if msg.get_srcComponent() == 1 and t0 + 5 < msg._timestamp < t0 + px4["search_end_t_s"]:
            alts.append(msg.relative_alt / 1000.0)
    assert len(alts) > 30
    assert abs(statistics.median(alts) - SEARCH_ALT_M) < 0.3, statistics.median(alts)
