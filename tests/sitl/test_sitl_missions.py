"""Whole missions flown by ``gcs run`` against real autopilot firmware.

Three ArduCopter SITL instances (5x) or three PX4 SITL SIH instances (2x), each with a
``vehicle-sim detector`` on the autopilot's companion link (ArduPilot SERIAL1 on TCP
5762 + 10 N, PX4's onboard link on UDP 14030 + N): the detector asks the autopilot for
its position on its own link and reports the scene's targets it sees as
CAMERA_TRACKING_GEO_STATUS, which the autopilot forwards to the ground. Nothing of the
ground's own simulator is in the loop: preflight, streams, arming, takeoff, setpoints,
detections and the return are the firmware's.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from sitl_helpers import FIRST_INSTANCE, connect, request_interval, wait_message

from gcs.mission import load_mission, load_mission_scene, save_scene
from gcs.sitl import mission_homes

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.sitl, pytest.mark.integration]
#: speed-ups that three instances keep up with on two cores (benchmarks/results/sitl_speed.md)
SPEEDUP = {"ardupilot": 5.0, "px4": 2.0}
SEARCH_ALT_M = 10.0


def mission_text(autopilot: str, connections: list[str] | None, run: str = "") -> str:
    """A 40 m x 30 m scene with 3 targets and three vehicles of ``autopilot``."""
    starts = ((8.0, 2.5), (20.0, 2.5), (32.0, 2.5))
    vehicles = ""
    for k, (x, y) in enumerate(starts):
        vehicles += f'\n[[vehicles]]\nid = {k + 1}\nautopilot = "{autopilot}"\n'
        vehicles += f"start = [{x!r}, {y!r}]\n"
        if connections is not None:
            vehicles += f'connection = "{connections[k]}"\n'
    return f"""
[mission]
name = "sitl-{autopilot}"
time_budget_s = 900.0
origin = [47.397742, 8.545594, 488.0]
[scene]
generator = "blobs"
seed = 3
width_m = 40.0
height_m = 30.0
n_blobs = 2
n_targets = 3
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
[run]
search_alt_m = {SEARCH_ALT_M!r}
{run}
{vehicles}"""


def detector(fleet, k: int, mission, scene_path: Path, speedup: float,
             key_file: Path | None = None) -> subprocess.Popen:
    lat, lon, alt = mission.origin
    v = mission.vehicles[k]
    cmd = [sys.executable, "-m", "vehicle_sim", "detector", "--scene", str(scene_path),
           "--connect", fleet.companion_connection(k), "--sysid", str(v.id),
           "--home", f"{lat},{lon},{alt}",
           "--fov", repr(mission.run.sim_fov_deg(mission.search.sensor_side_m)),
           "--speedup", repr(speedup)]
    if key_file is not None:
        cmd += ["--signing-key-file", str(key_file)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def stop_all(procs: list[subprocess.Popen]) -> list[str]:
    outs = []
    for p in procs:
        if p.poll() is None:
            p.terminate()
        try:
            outs.append(p.communicate(timeout=10)[0])
        except subprocess.TimeoutExpired:
            p.kill()
            outs.append(p.communicate()[0])
    return outs


def gcs_run(mission_path: Path, out: Path, speedup: float, timeout_s: float):
    return subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(mission_path), "--out",
                           str(out), "--speedup", repr(speedup)],
                          capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)


def tlog_messages(path: Path, kinds: list[str]) -> list:
    m = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := m.recv_match(type=kinds)) is not None:
        out.append(msg)
    return out


def in_rtl(autopilot: str, custom_mode: int) -> bool:
    """ArduCopter mode 6 RTL; PX4 main mode 4 (AUTO), sub mode 5 (RTL)."""
    if autopilot == "ardupilot":
        return custom_mode == 6
    return (custom_mode >> 16) & 0xFF == 4 and custom_mode >> 24 == 5


def prepare(tmp_path: Path, autopilot: str, start_mission_fleet, run: str = "", **fleet_kw):
    """The mission, its scene file and a started fleet at its start points; then the
    mission again with the fleet's connection strings."""
    draft = tmp_path / "draft.toml"
    draft.write_text(mission_text(autopilot, None, run))
    m = load_mission(draft)
    scene_path = tmp_path / "scene.npz"
    save_scene(load_mission_scene(m), scene_path)
    fleet = start_mission_fleet(m, autopilot, speedup=SPEEDUP[autopilot],
                                first_instance=FIRST_INSTANCE, **fleet_kw)
    assert mission_homes(m) == [i.home for i in fleet]
    path = tmp_path / "mission.toml"
    path.write_text(mission_text(autopilot, [fleet.ground_connection(k) for k in range(3)], run))
    return load_mission(path), path, scene_path, fleet


def check_flown(r: dict, out: Path, autopilot: str, proc) -> None:
    """Every target found by the detectors, every vehicle back, landed and disarmed, every
    stream granted and the unread ones stopped, the return altitudes staggered, the
    report and tlogs complete."""
    why = proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.returncode == 0, why
    assert r["targets_total"] == 3 and r["targets_found"] == 3, why
    rtl = []
    for v in r["vehicle_runs"]:
        assert v["error"] is None and v["autopilot"] == autopilot, v
        assert v["phase"] == "done" and v["landed_at_end"] and not v["armed_at_end"], v
        assert v["link"]["stream_requests"] and set(v["link"]["stream_requests"].values()) == {
            "ACCEPTED"}, v["link"]["stream_requests"]
        # the unread streams are switched off (ArduCopter has no ALTITUDE to switch off)
        off = {k: a for k, a in v["link"]["streams_off"].items() if k != "ALTITUDE"}
        assert off and set(off.values()) == {"ACCEPTED"}, v["link"]["streams_off"]
        # the detections came from the companion's camera component, through the autopilot
        assert all(d["component"] == 100 for d in v["detections"]), v["detections"]
        assert v["link"]["components"].get("100") == "CAMERA", v["link"]["components"]
        ratio = v["vehicle_clock_ratio"]
        assert ratio is not None and 0.5 < ratio < 1.5, ratio
        rtl.append(v["rtl_alt_m"])
    assert sorted(rtl) == [SEARCH_ALT_M + 5.0, SEARCH_ALT_M + 10.0, SEARCH_ALT_M + 15.0]
    # between them the vehicles' own detections are the three targets (two vehicles may
    # each see one; the team's found set counts it once)
    assert {d["target"] for v in r["vehicle_runs"] for d in v["detections"]} == {0, 1, 2}
    assert sorted(f["target"] for f in r["found"]) == [0, 1, 2]
    for name in ("report.md", "map.png", "detections.geojson", "paths.geojson"):
        assert (out / name).stat().st_size > 0, name
    param = "RTL_ALT" if autopilot == "ardupilot" else "RTL_RETURN_ALT"
    scale = 100.0 if autopilot == "ardupilot" else 1.0
    for v in r["vehicle_runs"]:
        msgs = tlog_messages(out / f"vehicle{v['id']}.tlog",
                             ["PARAM_VALUE", "SET_POSITION_TARGET_LOCAL_NED", "HEARTBEAT",
                              "GLOBAL_POSITION_INT", "ATTITUDE"])
        # the firmware stopped ATTITUDE on the ground's link: none once setpoints flow
        first_sp = next(k for k, msg in enumerate(msgs)
                        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
        assert not [msg for msg in msgs[first_sp:] if msg.get_type() == "ATTITUDE"
                    and msg.get_srcComponent() == 1]
        # the return climbed to its own altitude (the cone off: RTL_CONE_SLOPE / _ANG 0)
        cone = "RTL_CONE_SLOPE" if autopilot == "ardupilot" else "RTL_CONE_ANG"
        assert [msg.param_value for msg in msgs if msg.get_type() == "PARAM_VALUE"
                and msg.param_id == cone][-1:] == [0.0], cone
        returning, top = False, 0.0
        for msg in msgs:
            if msg.get_srcComponent() != 1:
                continue
            if msg.get_type() == "HEARTBEAT":
                returning = returning or in_rtl(autopilot, msg.custom_mode)
            elif msg.get_type() == "GLOBAL_POSITION_INT" and returning:
                top = max(top, msg.relative_alt / 1000.0)
        # within half the 5 m step of its own altitude (climbs overshoot a little), so
        # no two returns share an altitude band
        assert abs(top - v["rtl_alt_m"]) < 2.5, (v["id"], top, v["rtl_alt_m"])
        values = [msg.param_value for msg in msgs if msg.get_type() == "PARAM_VALUE"
                  and msg.param_id == param]
        # the vehicle answered the PARAM_SET with the new return altitude
        assert values and abs(values[-1] - v["rtl_alt_m"] * scale) < 1e-3, (param, values)
        setpoints = [msg for msg in msgs if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        # every setpoint sent is in the tlog (a vehicle that arrived when the others had
        # nearly finished may have sent few)
        assert len(setpoints) == v["link"]["setpoints_sent"] > 0


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_gcs_run_flies_a_whole_mission_on_real_firmware(tmp_path, autopilot, start_mission_fleet):
    m, path, scene_path, fleet = prepare(tmp_path, autopilot, start_mission_fleet)
    speedup = SPEEDUP[autopilot]
    dets = [detector(fleet, k, m, scene_path, speedup) for k in range(3)]
    try:
        out = tmp_path / "out"
        proc = gcs_run(path, out, speedup, timeout_s=420)
    finally:
        det_out = stop_all(dets)
    assert (out / "report.json").exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads((out / "report.json").read_text())
    check_flown(r, out, autopilot, proc)
    # between them the detectors saw every target (two may report the same one: the
    # ground counts it once)
    seen = set()
    for text in det_out:
        found = re.search(r"detections reported \(targets ([0-9, ]+)\)", text)
        seen |= {int(k) for k in found.group(1).split(",")} if found else set()
    assert seen == {0, 1, 2}, det_out


def unsigned_refused_signed_accepted(conn_text: str, sysid: int, key: bytes) -> None:
    """On the companion link (ArduPilot SERIAL1, which, unlike SERIAL0, drops unsigned
    input once signing is on), an unsigned request gets no answer; a signed one does."""
    m = connect(conn_text)
    try:
        def ask() -> None:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            request_interval(m, sysid, mavutil.mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0)

        ack = wait_message(m, "COMMAND_ACK", 6.0, on_idle=ask)
        assert ack is None, "an unsigned command was answered"
        m.setup_signing(key, sign_outgoing=True, link_id=7)
        ack = wait_message(m, "COMMAND_ACK", 10.0, on_idle=ask,
                           cond=lambda a: a.command == 511)
        assert ack is not None and ack.result == 0 and ack.get_signed()
    finally:
        m.close()


def test_a_signed_mission_on_arducopter(tmp_path, start_mission_fleet):
    """run.provision_signing puts the fleet key on each ArduCopter with SETUP_SIGNING; then
    unsigned commands are refused on the vehicle's other links, and the mission is
    flown signed, detectors included."""
    key = secrets.token_bytes(32)
    key_file = tmp_path / "fleet.key"
    key_file.write_text(key.hex() + "\n")
    run = 'signing_key_file = "fleet.key"\nprovision_signing = true'
    m, path, scene_path, fleet = prepare(tmp_path, "ardupilot", start_mission_fleet, run)
    speedup = SPEEDUP["ardupilot"]
    dets = []
    try:
        # the detectors sign with the same key, each with its own copy and timestamp
        # state, as on a companion computer of its own
        copies = []
        for k in range(3):
            (tmp_path / f"companion-{k}").mkdir()
            copies.append(tmp_path / f"companion-{k}" / "fleet.key")
            copies[-1].write_text(key_file.read_text())
        dets = [detector(fleet, k, m, scene_path, speedup, copies[k]) for k in range(3)]
        out = tmp_path / "out"
        proc = gcs_run(path, out, speedup, timeout_s=420)
        assert (out / "report.json").exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
        r = json.loads((out / "report.json").read_text())
        check_flown(r, out, "ardupilot", proc)
        for v in r["vehicle_runs"]:
            s = v["link"]["signing"]
            assert s is not None and s["key_id"], v["link"]
        stop_all(dets)
        dets = []
        # after the mission: signing stays on in the vehicle
        unsigned_refused_signed_accepted(fleet.companion_connection(0), 1, key)
    finally:
        stop_all(dets)
