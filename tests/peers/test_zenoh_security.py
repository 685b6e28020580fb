"""Zenoh credentials through the mission's zenoh JSON5 file: a router (standing in for
zenohd) that demands user/password or TLS admits agents whose file carries them, and
refuses a rogue session without them, which therefore cannot publish a state any
agent hears. Real sessions on loopback (integration)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zenoh
from test_run import two_vehicle_mission
from test_zenoh_bus import _ports

from gcs.clock import ManualClock
from gcs.peers import PeerBusError
from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus, zenoh_config
from gcs.searcher import PeerState

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]


def _state(vid: int, seq: int) -> PeerState:
    return PeerState(id=vid, t_s=0.0, seq=seq, p_xy_m=np.array([float(vid), 0.0]),
                     v_xy_mps=np.zeros(2))


def _hears(sender: ZenohPeerBus, receiver: ZenohPeerBus, vid: int) -> bool:
    """Publish ``vid``'s state until ``receiver`` counts one more (bounded: 200 tries)."""
    before = receiver.stats.received
    for k in range(200):
        sender.publish(_state(vid, k + 1))
        receiver.pump()
        if receiver.stats.received > before:
            return True
        subprocess.run([sys.executable, "-c", "pass"], check=True)  # let Zenoh work
    return False


def _router(conf: Path, endpoint: str) -> zenoh.Session:
    return zenoh.open(zenoh_config(ZenohBusConfig(vehicle_id=0, mission="sec", mode="router",
                                                  listen=(endpoint,), config_file=conf)))


def _client(vid: int, endpoint: str, conf: Path | None) -> ZenohPeerBus:
    return ZenohPeerBus(ZenohBusConfig(vehicle_id=vid, mission="sec", mode="client",
                                       connect=(endpoint,), config_file=conf), ManualClock())


def _json5(path: Path, body: str) -> Path:
    path.write_text("{\n  scouting: { multicast: { enabled: false } },\n" + body + "\n}\n")
    return path


def _admits_agents_and_refuses_a_rogue(router_conf: Path, agent_conf: Path,
                                       rogue_confs: list[Path | None], endpoint: str):
    router = _router(router_conf, endpoint)
    try:
        with _client(1, endpoint, agent_conf) as a, _client(2, endpoint, agent_conf) as b:
            assert _hears(a, b, 1)  # the agents' credentials are accepted
            for conf in rogue_confs:
                rogue = _client(66, endpoint, conf)
                with pytest.raises(PeerBusError) as e:
                    rogue.open()
                assert "cannot open a client session" in str(e.value)
                assert "\n" not in str(e.value)
            assert _hears(a, b, 1)  # and the agents still talk
            assert {m.id for m in b.drain(2)} == {1}  # nothing from the rogue, ever
    finally:
        router.close()


def test_user_password_admits_agents_and_refuses_a_rogue(tmp_path):
    (port,) = _ports(1)
    endpoint = f"tcp/127.0.0.1:{port}"
    (tmp_path / "users.txt").write_text("agent:s3cret-agent\nmonitor:s3cret-monitor\n")
    router = _json5(tmp_path / "router.json5", '  transport: { auth: { usrpwd: { user: '
                    '"router", password: "r", dictionary_file: "' + str(tmp_path / "users.txt")
                    + '" } } },')
    agent = _json5(tmp_path / "agent.json5", '  transport: { auth: { usrpwd: { user: "agent", '
                   'password: "s3cret-agent" } } },')
    wrong = _json5(tmp_path / "wrong.json5", '  transport: { auth: { usrpwd: { user: "agent", '
                   'password: "guess" } } },')
    _admits_agents_and_refuses_a_rogue(router, agent, [None, wrong], endpoint)


def _openssl() -> str:
    exe = shutil.which("openssl")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("openssl is needed to make the test certificates")
        pytest.skip("openssl not installed (CI fails instead)")
    return exe


def _certificates(d: Path) -> None:
    """A throwaway CA, and certificates signed by it for the router (localhost) and an
    agent (mutual TLS: the router checks the agent's certificate too)."""
    ssl = _openssl()
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*args: str) -> None:
        subprocess.run([ssl, *args], check=True, capture_output=True, cwd=d)

    run("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=search-test-ca")
    (d / "san.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for name in ("router", "agent"):
        run("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj",
            "/CN=localhost")
        run("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", "san.cnf")


def _tls(path: Path, **keys: Path | bool) -> Path:
    body = ", ".join(f"{k}: {json.dumps(v if isinstance(v, bool) else str(v))}"
                     for k, v in keys.items())
    return _json5(path, "  transport: { link: { tls: { " + body + " } } },")


def test_mutual_tls_admits_agents_with_a_certificate_and_refuses_a_rogue(tmp_path):
    """The router demands a client certificate signed by the mission's CA: a rogue that
    trusts the CA (its certificate is public) but has no certificate of its own is
    refused, as is one with no TLS settings at all."""
    _certificates(tmp_path)
    (port,) = _ports(1)
    endpoint = f"tls/localhost:{port}"
    ca = tmp_path / "ca.pem"
    router = _tls(tmp_path / "router.json5", root_ca_certificate=ca, enable_mtls=True,
                  listen_private_key=tmp_path / "router.key",
                  listen_certificate=tmp_path / "router.pem")
    agent = _tls(tmp_path / "agent.json5", root_ca_certificate=ca, enable_mtls=True,
                 connect_private_key=tmp_path / "agent.key",
                 connect_certificate=tmp_path / "agent.pem")
    trusts_ca_only = _tls(tmp_path / "rogue.json5", root_ca_certificate=ca, enable_mtls=True)
    _admits_agents_and_refuses_a_rogue(router, agent, [None, trusts_ca_only], endpoint)


def test_gcs_monitor_refused_by_the_router_is_one_line_and_exit_1(tmp_path):
    """The operator's view of a refusal: one line naming the session and what to check."""
    (port,) = _ports(1)
    endpoint = f"tcp/127.0.0.1:{port}"
    (tmp_path / "users.txt").write_text("agent:s3cret-agent\n")
    router = _json5(tmp_path / "router.json5", '  transport: { auth: { usrpwd: { user: '
                    '"router", password: "r", dictionary_file: "' + str(tmp_path / "users.txt")
                    + '" } } },')
    _json5(tmp_path / "nocreds.json5", "")
    mission = two_vehicle_mission(tmp_path / "m.toml", "sec", tables=(
        f'[zenoh]\nmode = "client"\nconnect = ["{endpoint}"]\nconfig_file = "nocreds.json5"\n'))
    session = _router(router, endpoint)
    try:
        proc = subprocess.run([sys.executable, "-m", "gcs.cli", "monitor", str(mission),
                               "--duration", "5"], capture_output=True, text=True, timeout=60,
                              cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    finally:
        session.close()
    assert proc.returncode == 1, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("gcs: error: zenoh: cannot open a client session") and \
        "credentials" in line and "Traceback" not in proc.stderr
