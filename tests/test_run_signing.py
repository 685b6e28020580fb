"""``gcs run`` with a mission signing key: a bad key is one line and exit 2, and a signed
``gcs run --sim`` flies end to end with the key nowhere in its output, tlogs or reports."""

from __future__ import annotations

import json
import secrets
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from test_run import gcs_run, two_vehicle_mission

from gcs.cli import main
from gcs.link.codec import M

KEY_TABLE = '[run]\nsigning_key_file = "fleet.key"\n'


def signed_mission(tmp_path: Path, key_text: str, name: str = "signed", **kw) -> Path:
    (tmp_path / "fleet.key").write_text(key_text)
    return two_vehicle_mission(tmp_path / f"{name}.toml", name, tables=KEY_TABLE, **kw)


@pytest.mark.parametrize("command", ["run", "agent"])
def test_a_bad_mission_key_is_one_line_exit_2(tmp_path, capsys, command):
    mission = signed_mission(tmp_path, "not a key\n")
    argv = ["run", str(mission)] if command == "run" else [
        "agent", "--mission", str(mission), "--vehicle", "1"]
    assert main([*argv, "--sim", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"gcs: error: {mission}: run.signing_key_file: expected 64 hex "
                          "characters")
    assert "not a key" not in err and not (tmp_path / "out").exists()


def test_an_unreadable_timestamp_state_stops_the_run_before_anything_flies(tmp_path, capsys,
                                                                         monkeypatch):
    monkeypatch.setattr(sys, "setswitchinterval", lambda s: None)  # the runner's, in-process
    mission = signed_mission(tmp_path, secrets.token_hex(32))
    (tmp_path / "fleet.key.timestamp").write_text("garbage\n")
    assert main(["run", str(mission), "--sim", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run.signing_key_file: signing timestamps" in err
    assert not list((tmp_path / "out").glob("vehicle-sim*.log"))  # no simulator started


def key_forms(key_hex: str) -> list[bytes]:
    """Every way the key could leak into a file: hex either case, and raw bytes."""
    return [key_hex.encode(), key_hex.upper().encode(), bytes.fromhex(key_hex)]


@pytest.mark.integration
def test_a_signed_mission_flies_and_the_key_appears_nowhere(tmp_path):
    """Two vehicles, one on the mavsdk adapter (MAVSDK does not sign: our link signs
    what it sends and checks what it gets), both simulators started with the key."""
    key_hex = secrets.token_hex(32)
    mission = signed_mission(tmp_path, key_hex + "\n", budget_s=400.0,
                             vehicle2='autopilot = "mavsdk"\n')
    out = tmp_path / "out"
    proc = gcs_run(mission, out, timeout_s=150)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == r["targets_total"] == 3
    key_ids = set()
    for v in r["vehicle_runs"]:
        assert v["error"] is None and v["landed_at_end"] and not v["armed_at_end"], v
        s = v["link"]["signing"]
        key_ids.add(s["key_id"])
        assert s["signed_in"] > 500 and s["rejected"] == 0 and s["unsigned"] == 0
        assert s["connection_signed_out"] > 100 and s["timestamp_write_errors"] == 0
    assert len(key_ids) == 1 and v["link"]["adapter"]["from_mavsdk"] > 100
    (key_id,) = key_ids
    assert f"MAVLink signing: on for vehicle(s) 1, 2 (key id {key_id})" in \
        (out / "report.md").read_text()
    # each simulator signed with the same key and refused nothing
    for vid in (1, 2):
        log = (out / f"vehicle-sim{vid}.log").read_text()
        assert f"signed (key id {key_id})" in log and ", 0 rejected" in log, log
    # the tlogs hold every frame, readable by mavutil, with no signature blocks
    for vid in (1, 2):
        m = mavutil.mavlink_connection(str(out / f"vehicle{vid}.tlog"))
        n, sources = 0, set()
        while (msg := m.recv_match()) is not None:
            assert not msg.get_header().incompat_flags & M.MAVLINK_IFLAG_SIGNED
            n += 1
            sources.add(msg.get_srcSystem())
        assert n > 1000 and vid in sources
    # the key itself: nowhere in what the run wrote or printed
    files = [p for p in out.iterdir() if p.is_file()]
    assert {"report.json", "report.md", "vehicle1.tlog", "vehicle2.tlog"} <= {p.name for p in files}
    blobs = [p.read_bytes() for p in files] + [proc.stdout.encode(), proc.stderr.encode()]
    for form in key_forms(key_hex):
        assert not any(form in b for b in blobs)
    # the timestamps were kept beside the key, ahead of the last one used
    assert int((tmp_path / "fleet.key.timestamp").read_text()) > 0


def test_provision_signing_puts_the_key_on_each_vehicle_then_flies_signed(tmp_path):
    """run.provision_signing: the simulators (ArduPilot profile) start without a key, the
    ground sends each its key with SETUP_SIGNING before preflight, and the mission flies
    signed on both sides."""
    key_hex = secrets.token_hex(32)
    (tmp_path / "fleet.key").write_text(key_hex + "\n")
    mission = two_vehicle_mission(
        tmp_path / "prov.toml", "prov", budget_s=400.0,
        tables=KEY_TABLE + "provision_signing = true\n",
        vehicle2='autopilot = "ardupilot"\n')
    text = mission.read_text().replace("id = 1\n", 'id = 1\nautopilot = "ardupilot"\n', 1)
    mission.write_text(text)
    out = tmp_path / "out"
    proc = gcs_run(mission, out, timeout_s=150)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads((out / "report.json").read_text())
    assert r["targets_found"] == r["targets_total"] == 3
    for v in r["vehicle_runs"]:
        assert v["autopilot"] == "ardupilot" and v["error"] is None, v
        assert v["landed_at_end"] and not v["armed_at_end"], v
        s = v["link"]["signing"]
        assert s["signed_in"] > 500 and s["rejected"] == 0, s
        log = (out / f"vehicle-sim{v['id']}.log").read_text()
        # started unsigned (no key on its command line), ended signing with the key
        assert "signed (key id" not in log.splitlines()[0] and "signed in" in log, log
        store = out / f"vehicle-sim{v['id']}-signing" / f"sysid-{v['id']}.key"
        assert store.read_text().strip() == key_hex
    blobs = [proc.stdout.encode(), proc.stderr.encode(), (out / "report.md").read_bytes()]
    for form in key_forms(key_hex):
        assert not any(form in b for b in blobs)
