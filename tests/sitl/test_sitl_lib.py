"""gcs.sitl without real firmware: homes, connection strings, checks, process hygiene
(with stand-in firmware scripts)."""

from __future__ import annotations

import os
import socket
import stat
import time
from pathlib import Path

import pytest
from sitl_helpers import FIRST_INSTANCE

from gcs.geo import GeoOrigin
from gcs.mission import load_mission
from gcs.sitl import (
    Home,
    SitlError,
    SitlFleet,
    SitlNotFound,
    SitlPortBusy,
    SitlStartError,
    check_binaries,
    instance_ports,
    mission_homes,
    px4_root,
    sitl_dir,
)

ROOT = Path(__file__).resolve().parents[2]
N = FIRST_INSTANCE


def fake_ardupilot(tmp_path: Path, body: str) -> Path:
    """A folder that looks like the SITL folder, with ``arducopter`` a shell script."""
    root = tmp_path / "fake-sitl"
    root.mkdir()
    (root / "copter.parm").write_text("")
    exe = root / "arducopter"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return root


def test_homes_are_the_mission_origin_moved_by_each_start_point():
    mission = load_mission(ROOT / "missions" / "demo.toml")
    geo = GeoOrigin(lat_deg=mission.origin[0], lon_deg=mission.origin[1],
                    alt_m=mission.origin[2])
    homes = mission_homes(mission)
    assert len(homes) == len(mission.vehicles)
    for v, h in zip(mission.vehicles, homes, strict=True):
        e, n, u = geo.wgs84_to_enu(h.lat_deg, h.lon_deg, h.alt_m)
        assert (e, n, u) == pytest.approx((*v.start_xy_m, 0.0), abs=1e-6)


def test_for_mission_uses_vehicle_ids_folders_and_instance_ports(tmp_path):
    mission = load_mission(ROOT / "missions" / "demo.toml")
    ap = SitlFleet.for_mission(mission, autopilot="ardupilot", base_dir=tmp_path,
                               first_instance=2)
    assert [i.sysid for i in ap] == [v.id for v in mission.vehicles]
    assert [i.workdir.name for i in ap] == [f"vehicle-{v.id}" for v in mission.vehicles]
    assert [ap.ground_connection(k) for k in range(3)] == [
        "tcp:127.0.0.1:5780", "tcp:127.0.0.1:5790", "tcp:127.0.0.1:5800"]
    assert ap.companion_connection(1) == "tcp:127.0.0.1:5792"
    udp = SitlFleet.for_mission(mission, autopilot="ardupilot", base_dir=tmp_path, udp=True)
    assert udp.ground_connection(1) == "udpin:127.0.0.1:15770"
    assert "SERIAL0 (ground)" not in {p.what for p in udp.ports(0)}
    px4 = SitlFleet.for_mission(mission, autopilot="px4", base_dir=tmp_path, first_instance=4)
    assert [px4.ground_connection(k) for k in range(3)] == [
        "udpin:127.0.0.1:14544", "udpin:127.0.0.1:14545", "udpin:127.0.0.1:14546"]
    assert px4.companion_connection(2) == "udpin:127.0.0.1:14036"
    assert {p.port for p in instance_ports("px4", 4)} == {18574, 14584, 14284, 13034, 19454}
    assert SitlFleet.for_mission(mission, base_dir=tmp_path).autopilot == "px4"  # default


@pytest.mark.parametrize("kw,expected", [
    (dict(autopilot="betaflight"), "autopilot"),
    (dict(count=0), "count"),
    (dict(speedup=0), "speedup"),
    (dict(speedup=1000), "speedup"),
    (dict(count=2, sysids=[3, 3]), "sysids"),
    (dict(count=2, homes=[(47.0, 8.0, 400.0)]), "homes"),
    (dict(params={"bad name": 1}), "params"),
    (dict(params={"SIM_WIND_SPD": "fast"}), "SIM_WIND_SPD"),
    (dict(autopilot="px4", first_instance=9, count=2), "0..9"),
])
def test_bad_settings_are_one_line_errors(tmp_path, kw, expected):
    kw = {"autopilot": "ardupilot", "base_dir": tmp_path, **kw}
    with pytest.raises(SitlError, match=expected) as e:
        SitlFleet(kw.pop("autopilot"), kw.pop("count", None), **kw)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_missing_binaries_say_where_to_get_them(tmp_path, monkeypatch, autopilot):
    monkeypatch.setenv("GCS_SITL_DIR", str(tmp_path / "nowhere"))
    assert sitl_dir() == tmp_path / "nowhere"
    with pytest.raises(SitlNotFound) as e:
        check_binaries(autopilot)
    text = str(e.value)
    assert "\n" not in text and "GCS_SITL_DIR" in text and "build it from" in text
    with pytest.raises(SitlNotFound):
        SitlFleet(autopilot, 1, base_dir=tmp_path / "out").start()
    assert not (tmp_path / "out").exists()  # nothing created, nothing started


def test_default_sitl_dir_is_next_to_the_repository(monkeypatch):
    monkeypatch.delenv("GCS_SITL_DIR", raising=False)
    assert sitl_dir() == ROOT.parent / "shared" / "sitl"


def test_a_busy_port_is_named_before_anything_starts(tmp_path):
    root = fake_ardupilot(tmp_path, "exit 0\n")
    port = 5762 + 10 * N
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("0.0.0.0", port))
        s.listen()
        fleet = SitlFleet("ardupilot", 1, base_dir=tmp_path / "out", first_instance=N,
                          sitl_root=root)
        with pytest.raises(SitlPortBusy, match=f"port {port}/tcp") as e:
            fleet.start()
    assert "SERIAL1" in str(e.value) and "\n" not in str(e.value)
    assert fleet.instances[0].process is None


def test_a_firmware_that_ignores_sigterm_is_killed(tmp_path):
    # SIG_IGN survives exec, so the sleeps ignore SIGTERM too: only SIGKILL ends them
    root = fake_ardupilot(tmp_path, "trap '' TERM\necho 'SERIAL2 on TCP port 1'\n"
                                    "while :; do sleep 0.1; done\n")
    fleet = SitlFleet("ardupilot", 2, base_dir=tmp_path / "out", first_instance=N, udp=True,
                      sitl_root=root, stop_timeout_s=1.0)
    fleet.start()
    pids = [i.pid for i in fleet]
    assert all(i.alive() for i in fleet)
    assert [os.getpgid(p) for p in pids] == pids  # each in its own process group
    t0 = time.monotonic()
    fleet.stop()
    assert 0.9 < time.monotonic() - t0 < 5
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    log = fleet.instances[0].log_path.read_text()
    assert log.startswith("$ ") and "--sysid 1" in log and "-I " + str(N) in log


def test_a_firmware_that_dies_while_booting_is_reported_with_its_log(tmp_path):
    root = fake_ardupilot(tmp_path, "echo 'boom: no such airframe'\nexit 3\n")
    fleet = SitlFleet("ardupilot", 1, base_dir=tmp_path / "out", first_instance=N, udp=True,
                      sitl_root=root)
    with pytest.raises(SitlStartError, match="code 3.*boom: no such airframe") as e:
        fleet.start()
    assert "\n" not in str(e.value)


def test_extra_params_go_to_a_parm_file_after_the_defaults(tmp_path):
    root = fake_ardupilot(tmp_path, "echo \"$@\"\necho 'SERIAL2 on TCP port 1'\nsleep 30\n")
    fleet = SitlFleet("ardupilot", 1, base_dir=tmp_path / "out", first_instance=N, udp=True,
                      sitl_root=root, params={"SIM_WIND_SPD": 3, "FS_GCS_ENABLE": 0.5},
                      homes=[Home(47.1, 8.2, 430.0, 90.0)], sysids=[12], speedup=7.5)
    with fleet:
        parm = fleet.instances[0].workdir / "extra.parm"
        assert parm.read_text() == "SIM_WIND_SPD 3\nFS_GCS_ENABLE 0.5\n"
        argv = fleet.instances[0].argv
    assert argv[argv.index("--defaults") + 1].endswith(f"copter.parm,{parm.resolve()}")
    assert argv[argv.index("--home") + 1] == "47.10000000,8.20000000,430.000,90"
    assert argv[argv.index("--speedup") + 1] == "7.5"
    assert argv[argv.index("--serial0") + 1] == f"udpclient:127.0.0.1:{15760 + 10 * N}"


def test_a_used_working_folder_is_refused(tmp_path):
    root = fake_ardupilot(tmp_path, "sleep 30\n")
    (tmp_path / "out" / "ardupilot-" f"{N}").mkdir(parents=True)
    (tmp_path / "out" / f"ardupilot-{N}" / "console.log").write_text("old run\n")
    with pytest.raises(SitlError, match="previous run"):
        SitlFleet("ardupilot", 1, base_dir=tmp_path / "out", first_instance=N,
                  sitl_root=root).start()


def test_px4_root_links_flattened_module_files_to_px4(tmp_path):
    shared = tmp_path / "px4"
    (shared / "bin").mkdir(parents=True)
    (shared / "etc").mkdir()
    (shared / "bin" / "px4").write_bytes(b"\x7fELF...")
    (shared / "bin" / "px4-param").write_text("px4")  # a flattened symlink
    (shared / "bin" / "px4-commander").write_text("px4\n")
    (shared / "bin" / "px4-alias.sh").write_text("alias x=y\n")
    root = px4_root(shared, tmp_path / "root")
    assert (root / "bin" / "px4").resolve() == (shared / "bin" / "px4").resolve()
    for name in ("px4-param", "px4-commander"):
        assert os.readlink(root / "bin" / name) == "px4"
    assert not (root / "bin" / "px4-alias.sh").is_symlink()
    assert (root / "bin" / "px4-alias.sh").read_text() == "alias x=y\n"
    assert (root / "etc").resolve() == (shared / "etc").resolve()
    px4_root(shared, tmp_path / "root")  # again: idempotent


def test_async_with_spawns_awaits_the_boot_and_stops(tmp_path):
    import asyncio

    root = fake_ardupilot(tmp_path, "sleep 0.3\necho 'SERIAL2 on TCP port 1'\nsleep 30\n")
    fleet = SitlFleet("ardupilot", 2, base_dir=tmp_path / "out", first_instance=N, udp=True,
                      sitl_root=root)

    async def fly() -> list[int]:
        ticks = 0

        async def ticker() -> None:  # the loop keeps running while the fleet boots
            nonlocal ticks
            while True:
                ticks += 1
                await asyncio.sleep(0.02)

        t = asyncio.create_task(ticker())
        async with fleet:
            assert all(i.alive() and i.ready_wall is not None for i in fleet)
            pids = [i.pid for i in fleet]
        t.cancel()
        assert ticks >= 5
        return pids

    for pid in asyncio.run(fly()):
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
