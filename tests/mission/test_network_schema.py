"""The [network] and [zenoh] mission tables: defaults, overrides, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.mission import MissionFileError, load_mission

BASE = """\
[mission]
name = "demo"
time_budget_s = 600.0

[scene]
generator = "blobs"
seed = 1
width_m = 60
height_m = 40

[search]
planner = "lookahead"
lookahead_steps = 3
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0

[[vehicles]]
id = 1
start = [5.0, 1.0]

[[vehicles]]
id = 2
start = [50.0, 1.0]
"""


def _load(tmp_path: Path, extra: str):
    p = tmp_path / "m.toml"
    p.write_text(BASE + extra)
    return load_mission(p)


def test_no_network_table_means_ideal_links(tmp_path):
    m = _load(tmp_path, "")
    assert m.network is None
    assert m.zenoh.mode == "peer" and m.zenoh.key_prefix == "search"


def test_network_table_with_burst_and_per_link_override(tmp_path):
    m = _load(tmp_path, """
[network]
bus = "zenoh"
seed = 4
drop_probability = 0.2
latency_s = 0.2
jitter_s = 0.05
bandwidth_bps = 20000
range_m = 80
peer_timeout_s = 3

[network.burst]
p_good_to_bad = 0.05
p_bad_to_good = 0.25

[[network.links]]
from = 1
to = 2
drop_probability = 1.0
""")
    net = m.network
    assert net.bus == "zenoh" and net.peer_timeout_s == 3.0
    d = net.model.default
    assert (d.drop_probability, d.latency_s, d.bandwidth_bps, d.range_m) == (0.2, 0.2, 2e4, 80.0)
    assert d.burst.p_good_to_bad == 0.05 and d.burst.loss_bad == 1.0
    over = net.model.params(1, 2)
    assert over.drop_probability == 1.0 and over.latency_s == 0.2  # the rest inherited
    assert net.model.params(2, 1) is d
    assert net.model.seed == 4


@pytest.mark.parametrize("extra, field, words", [
    ("[network]\ndrop_probability = 1.5\n", "network.drop_probability", "from 0 to 1"),
    ("[network]\nlatency_s = -1\n", "network.latency_s", ">= 0"),
    ("[network]\nbandwidth_bps = 0\n", "network.bandwidth_bps", "positive"),
    ("[network]\nrange_m = true\n", "network.range_m", "positive"),
    ("[network]\nbus = \"udp\"\n", "network.bus", "'memory'"),
    ("[network]\ndrop_probabilty = 0.1\n", "network.drop_probabilty", "did you mean"),
    ("[network.burst]\np_good_to_bad = 0.1\n", "network.burst.p_bad_to_good", "missing"),
    ("[network.burst]\np_good_to_bad = 2\np_bad_to_good = 0.1\n",
     "network.burst.p_good_to_bad", "from 0 to 1"),
    ("[[network.links]]\nfrom = 1\nto = 9\n", "network.links[0].to", "vehicle id"),
    ("[[network.links]]\nfrom = 1\nto = 1\n", "network.links[0].to", "another vehicle"),
    ("[[network.links]]\nfrom = 1\n", "network.links[0].to", "missing"),
    ("[[network.links]]\nfrom = 1\nto = 2\njitter_s = -2\n", "network.links[0].jitter_s", ">= 0"),
    ("[[network.links]]\nfrom = 1\nto = 2\n[[network.links]]\nfrom = 1\nto = 2\n",
     "network.links[1]", "twice"),
    ("[zenoh]\nmode = \"server\"\n", "zenoh.mode", "'peer'"),
    ("[zenoh]\nlisten = \"tcp/127.0.0.1:7447\"\n", "zenoh.listen", "list of endpoints"),
    ("[zenoh]\nkey_prefix = \"a/*\"\n", "zenoh.key_prefix", "wildcards"),
    ("[zenoh]\nconfig_file = \"nope.json5\"\n", "zenoh.config_file", "not found"),
])
def test_bad_network_values_name_the_field(tmp_path, extra, field, words):
    with pytest.raises(MissionFileError) as e:
        _load(tmp_path, extra)
    assert e.value.field == field
    assert words in e.value.reason
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name, text, words", [
    ("z.json5", "{ mode: 'peer', listen: { endpoints: [ }\n", "line 1, column"),
    ("z.txt", "{}\n", "Unsupported file type"),
])
def test_a_zenoh_file_zenoh_refuses_is_a_mission_error(tmp_path, name, text, words):
    (tmp_path / name).write_text(text)
    with pytest.raises(MissionFileError) as e:
        _load(tmp_path, f'[zenoh]\nconfig_file = "{name}"\n')
    assert e.value.field == "zenoh.config_file" and words in e.value.reason
    assert "\n" not in str(e.value) and ".rs" not in str(e.value)


def test_zenoh_table(tmp_path):
    (tmp_path / "z.json5").write_text("{}")
    m = _load(tmp_path, """
[zenoh]
mode = "client"
connect = ["tcp/127.0.0.1:7447"]
key_prefix = "fleet/a"
config_file = "z.json5"
""")
    z = m.zenoh
    assert z.mode == "client" and z.connect == ("tcp/127.0.0.1:7447",) and z.listen == ()
    assert z.key_prefix == "fleet/a" and z.config_file == tmp_path / "z.json5"
