"""``gcs signing new-key`` and ``gcs signing provision``: a new key file is 0600 and never
overwritten; bad flags are one line and exit 2; a vehicle that takes the key is exit 0
(one run as a real ``python -m gcs.cli`` process), one that does not is exit 1."""

from __future__ import annotations

import os
import secrets
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from fake_signing_vehicle import FakeSigningVehicle

import gcs
from gcs.cli import main
from gcs.link.codec import M
from gcs.link.signing import load_key


def one_error_line(capsys) -> str:
    out = capsys.readouterr()
    assert out.err.count("\n") == 1 and "Traceback" not in out.err, out.err
    assert out.err.startswith("gcs: error: ")
    return out.err[len("gcs: error: "):].rstrip("\n")


def test_new_key_writes_a_private_key_file_and_prints_only_its_id(tmp_path, capsys):
    path = tmp_path / "fleet.key"
    assert main(["signing", "new-key", str(path)]) == 0
    key = load_key(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    text = path.read_text()
    assert len(text) == 65 and text.endswith("\n")
    out = capsys.readouterr().out
    assert key.key_id in out and key.secret.hex() not in out


def test_new_key_never_overwrites_a_key(tmp_path, capsys):
    path = tmp_path / "fleet.key"
    path.write_text("precious\n")
    assert main(["signing", "new-key", str(path)]) == 2
    assert one_error_line(capsys) == (f"PATH: {path} exists; expected a new file (a key is "
                                      "never overwritten: vehicles or missions may use it)")
    assert path.read_text() == "precious\n"
    assert main(["signing", "new-key", str(tmp_path / "no" / "such" / "dir.key")]) == 2
    assert one_error_line(capsys).startswith("PATH: cannot create ")


@pytest.mark.parametrize("flags, expected", [
    (["--connect", "bogus"], "--connect: expected udpin:HOST:PORT, udpout:HOST:PORT, "
                             "tcp:HOST:PORT or a serial device"),
    (["--connect", "tcp:127.0.0.1:0"], "--connect: expected a host and a port 1..65535"),
    (["--sysid", "0"], "--sysid: expected an integer 1..255, got '0'"),
    (["--sysid", "x"], "--sysid: expected an integer 1..255, got 'x'"),
    (["--timeout", "-1"], "--timeout: expected a number of seconds in (0, 600], got '-1'"),
    (["--timeout", "nan"], "--timeout: expected a number of seconds in (0, 600]"),
    (["--key-file", "missing.key"], "--key-file: key file not found: "),
    (["--key-file", "short.key"], "--key-file: expected 64 hex characters"),
])
def test_bad_provision_flags_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, flags,
                                                     expected):
    monkeypatch.chdir(tmp_path)
    Path("fleet.key").write_text(secrets.token_hex(32) + "\n")
    Path("short.key").write_text("abc\n")
    args = {"--connect": "udpout:127.0.0.1:14550", "--sysid": "1", "--key-file": "fleet.key",
            "--timeout": "1"}
    args.update(zip(flags[::2], flags[1::2], strict=True))
    argv = ["signing", "provision", *[x for kv in args.items() for x in kv]]
    assert main(argv) == 2
    assert one_error_line(capsys).startswith(expected)


def key_file(tmp_path) -> Path:
    path = tmp_path / "fleet.key"
    path.write_text(secrets.token_hex(32) + "\n")
    return path


def test_provision_a_vehicle_that_takes_the_key_in_a_real_process(tmp_path):
    path = key_file(tmp_path)
    key = load_key(path)
    root = str(Path(gcs.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with FakeSigningVehicle() as v:
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "signing", "provision", "--connect",
             f"udpout:127.0.0.1:{v.port}", "--sysid", "1", "--key-file", str(path),
             "--timeout", "10"], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"vehicle 1: signing on with key {key.key_id}: ")
    assert "REQUEST_MESSAGE answered ACCEPTED" in proc.stdout and proc.stderr == ""
    assert v.mav.signing.secret_key == key.secret
    for text in (proc.stdout, proc.stderr):
        assert key.secret.hex() not in text.lower()
    assert (tmp_path / "fleet.key.timestamp").exists()


def test_provision_a_vehicle_that_ignores_the_key_is_exit_1(tmp_path, capsys):
    path = key_file(tmp_path)
    with FakeSigningVehicle(autopilot=M.MAV_AUTOPILOT_PX4, takes_key=False) as v:
        code = main(["signing", "provision", "--connect", f"udpout:127.0.0.1:{v.port}",
                     "--sysid", "1", "--key-file", str(path), "--timeout", "1.5"])
    assert code == 1
    text = one_error_line(capsys)
    assert text.startswith("vehicle 1: signing: the vehicle did not take key ")
    assert "PX4" in text


def test_provision_an_armed_vehicle_is_exit_1(tmp_path, capsys):
    path = key_file(tmp_path)
    with FakeSigningVehicle(armed=True) as v:
        code = main(["signing", "provision", "--connect", f"udpout:127.0.0.1:{v.port}",
                     "--sysid", "1", "--key-file", str(path), "--timeout", "5"])
    assert code == 1
    assert "refused: the vehicle is armed" in one_error_line(capsys)
    assert not v.of_type("SETUP_SIGNING")


def test_provision_with_nobody_there_is_exit_1(tmp_path, capsys):
    path = key_file(tmp_path)
    with FakeSigningVehicle() as v:  # a free port: nothing answers there once it is shut
        port = v.port
    code = main(["signing", "provision", "--connect", f"udpout:127.0.0.1:{port}",
                 "--sysid", "1", "--key-file", str(path), "--timeout", "0.5"])
    assert code == 1
    assert one_error_line(capsys) == "vehicle 1: signing: no heartbeat from it within 0.5 s"
