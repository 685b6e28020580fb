"""docker-compose.yml, checked offline (no Docker engine): it validates against the
compose spec, every command uses flags its CLI accepts, and it agrees with the mission
file it deploys (ports, starts, origin, Zenoh router endpoint)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

from gcs.mission import load_mission

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker-compose.yml"


def _missing(what: str) -> None:
    """Skip locally; in CI (env CI set) a missing test dependency is a failure."""
    msg = f"{what} is not installed (pip install -e '.[test]')"
    if os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


def _check_jsonschema() -> str:
    here = Path(sys.executable).parent / "check-jsonschema"
    found = str(here) if here.exists() else shutil.which("check-jsonschema")
    if found is None:
        _missing("check-jsonschema")
    return found


@cache
def _compose() -> dict:
    try:
        from ruamel.yaml import YAML  # installed with check-jsonschema
    except ImportError:
        _missing("ruamel.yaml (a dependency of check-jsonschema)")
    return YAML(typ="safe").load(COMPOSE.read_text())


@cache
def _help_flags(*cmd: str) -> frozenset[str]:
    out = subprocess.run([sys.executable, "-m", *cmd, "--help"], capture_output=True,
                         text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return frozenset(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", out.stdout))


def _cli_of(command: list[str]) -> tuple[str, ...]:
    """The ``python -m`` module and subcommands whose --help lists the command's flags."""
    if command[0] == "vehicle-sim":
        return ("vehicle_sim",)
    assert command[0] == "gcs", command
    sub = ["gcs.cli", command[1]]
    if command[1] == "scene":
        sub.append(command[2])
    return tuple(sub)


def _services() -> dict[str, dict]:
    return _compose()["services"]


def _arg(command: list[str], flag: str) -> str:
    return command[command.index(flag) + 1]


def test_compose_file_validates_against_the_compose_spec():
    out = subprocess.run([_check_jsonschema(), "--builtin-schema", "vendor.compose-spec",
                          str(COMPOSE)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_topology_router_and_one_agent_and_sim_per_vehicle():
    services = _services()
    mission = load_mission(ROOT / "missions" / "compose.toml")
    assert len(mission.vehicles) == 3
    assert services["zenohd"]["image"].startswith("eclipse/zenoh")
    for v in mission.vehicles:
        assert f"agent-{v.id}" in services and f"vehicle-sim-{v.id}" in services
    assert services["operator"]["command"][:2] == ["gcs", "run"]
    assert (ROOT / services["scene"]["build"]).joinpath("Dockerfile").is_file()


def test_every_command_uses_flags_its_cli_accepts():
    for name, service in _services().items():
        command = service.get("command")
        if not command or command[0] not in ("gcs", "vehicle-sim"):
            continue
        accepted = _help_flags(*_cli_of(command))
        used = {tok for tok in command if tok.startswith("--")}
        assert used <= accepted, f"{name}: {sorted(used - accepted)} not in --help"


def test_mission_files_load_and_exist_in_the_image():
    dockerfile = (ROOT / "Dockerfile").read_text()
    for name, service in _services().items():
        for tok in service.get("command") or []:
            if tok.endswith(".toml"):
                assert (ROOT / tok).is_file(), f"{name}: {tok}"
                assert load_mission(ROOT / tok).vehicles, name
                assert f"COPY {tok.split('/')[0]} " in dockerfile, name


def test_services_agree_with_the_mission():
    services = _services()
    mission = load_mission(ROOT / "missions" / "compose.toml")
    assert mission.network is not None and mission.network.bus == "zenoh"
    assert mission.zenoh.mode == "client"
    router = services["zenohd"]["command"]
    router_port = _arg(router, "--listen").rsplit(":", 1)[1]
    assert mission.zenoh.connect == (f"tcp/zenohd:{router_port}",)
    origin = ",".join(repr(float(x)) for x in mission.origin)
    for v in mission.vehicles:
        agent = services[f"agent-{v.id}"]["command"]
        assert _arg(agent, "--vehicle") == str(v.id)
        assert _arg(agent, "--mission") == "missions/compose.toml"
        sim = services[f"vehicle-sim-{v.id}"]["command"]
        assert _arg(sim, "--sysid") == str(v.id)
        port = v.connection.rsplit(":", 1)[1]
        assert v.connection.startswith("udpin:0.0.0.0:")
        assert _arg(sim, "--connect") == f"udpout:agent-{v.id}:{port}"
        assert _arg(sim, "--start") == f"{v.start_xy_m[0]!r},{v.start_xy_m[1]!r}"
        assert _arg(sim, "--home") == origin
        # the field of view that gives the footprint search.sensor_side_m at run.search_alt_m
        fov = mission.run.sim_fov_deg(mission.search.sensor_side_m)
        assert abs(float(_arg(sim, "--fov")) - fov) < 0.01
        assert _arg(sim, "--scene") == _arg(services["scene"]["command"], "--output")


def test_router_image_matches_the_zenoh_binding():
    from importlib.metadata import version

    tag = _services()["zenohd"]["image"].split(":", 1)[1]
    assert tag == version("eclipse-zenoh")
