"""Mission keys for MAVLink signing: ``[run] signing_key_file`` for the fleet and
``[[vehicles]] signing_key_file`` for one vehicle, read and checked when the mission loads."""

from __future__ import annotations

import secrets
from pathlib import Path

import pytest

from gcs.mission import MissionFileError, load_mission
from gcs.mission.flight import vehicle_key_file

BASE = """
[mission]
name = "keys"
time_budget_s = 60.0
[scene]
generator = "blobs"
seed = 1
[search]
planner = "lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
{run}
[[vehicles]]
id = 1
start = [10.0, 2.5]
{v1}
[[vehicles]]
id = 2
start = [30.0, 2.5]
{v2}
"""


def mission(tmp_path: Path, run: str = "", v1: str = "", v2: str = "") -> Path:
    p = tmp_path / "keys.toml"
    p.write_text(BASE.format(run=run, v1=v1, v2=v2))
    return p


def key(tmp_path: Path, name: str, text: str | None = None) -> str:
    (tmp_path / name).write_text(secrets.token_hex(32) + "\n" if text is None else text)
    return text or ""


def test_the_fleet_key_and_a_vehicle_override_resolve_beside_the_mission(tmp_path):
    (tmp_path / "keys").mkdir()
    key(tmp_path / "keys", "fleet.key")
    key(tmp_path, "two.key")
    m = load_mission(mission(tmp_path, run='[run]\nsigning_key_file = "keys/fleet.key"',
                             v2='signing_key_file = "two.key"'))
    assert m.run.signing_key_file == tmp_path / "keys" / "fleet.key"
    v1, v2 = m.vehicles
    assert vehicle_key_file(m.run, v1) == tmp_path / "keys" / "fleet.key"
    assert vehicle_key_file(m.run, v2) == tmp_path / "two.key"


def test_no_key_means_no_signing(tmp_path):
    m = load_mission(mission(tmp_path))
    assert m.run.signing_key_file is None
    assert all(vehicle_key_file(m.run, v) is None for v in m.vehicles)


@pytest.mark.parametrize("where, field", [("run", "run.signing_key_file"),
                                          ("v2", "vehicles[1].signing_key_file")])
@pytest.mark.parametrize("content, reason", [
    ("abc123\n", "expected 64 hex characters (a 32-byte key), got 6 characters"),
    (None, "key file not found"),
    ("00" * 32, "all zeros"),
])
def test_a_bad_key_is_a_one_line_error_naming_the_field(tmp_path, where, field, content, reason):
    if content is not None:
        key(tmp_path, "bad.key", content)
    line = 'signing_key_file = "bad.key"'
    kw = {"run": "[run]\n" + line} if where == "run" else {"v2": line}
    with pytest.raises(MissionFileError) as info:
        load_mission(mission(tmp_path, **kw))
    e = info.value
    assert e.field == field and reason in e.reason and "\n" not in str(e)


def test_the_error_never_quotes_a_long_key_like_file(tmp_path):
    text = secrets.token_hex(40)  # 80 hex characters: a key pasted twice, say
    key(tmp_path, "long.key", text)
    with pytest.raises(MissionFileError) as info:
        load_mission(mission(tmp_path, run='[run]\nsigning_key_file = "long.key"'))
    assert text[:10] not in str(info.value) and "got 80 characters" in str(info.value)


def test_the_key_file_must_be_a_string(tmp_path):
    with pytest.raises(MissionFileError, match=r"run\.signing_key_file: expected a key file"):
        load_mission(mission(tmp_path, run="[run]\nsigning_key_file = 5"))


def test_vehicles_sharing_a_connection_must_share_a_key(tmp_path):
    key(tmp_path, "a.key")
    key(tmp_path, "b.key")
    conn = 'connection = "udpin:0.0.0.0:14550"\n'
    ok = load_mission(mission(tmp_path, run='[run]\nsigning_key_file = "a.key"', v1=conn,
                              v2=conn + 'signing_key_file = "a.key"'))
    assert {vehicle_key_file(ok.run, v) for v in ok.vehicles} == {tmp_path / "a.key"}
    with pytest.raises(MissionFileError) as info:
        load_mission(mission(tmp_path, run='[run]\nsigning_key_file = "a.key"', v1=conn,
                             v2=conn + 'signing_key_file = "b.key"'))
    assert info.value.field == "vehicles[1].signing_key_file"
    assert "vehicles[0]" in info.value.reason
    with pytest.raises(MissionFileError, match="shares its connection"):
        load_mission(mission(tmp_path, v1=conn, v2=conn + 'signing_key_file = "b.key"'))
