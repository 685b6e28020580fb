import signal

import numpy as np
import pytest
from vsim_helpers import Client, free_udp_ports, sim_process

from vehicle_sim.cli import main


@pytest.mark.parametrize("argv, flag", [
    (["--sysid", "0"], "--sysid"),
    (["--sysid", "250", "--count", "2"], "--sysid"),
    (["--count", "0"], "--count"),
    (["--profile", "apm"], "--profile"),
    (["--connect", "tcp:localhost:5760"], "--connect"),
    (["--connect", "udpin:127.0.0.1:notaport"], "--connect"),
    (["--speedup", "0"], "--speedup"),
    (["--speedup", "fast"], "--speedup"),
    (["--home", "47.1,8.5"], "--home"),
    (["--home", "47.1,200,0"], "--home"),
    (["--scene", "/nonexistent/scene.npz"], "--scene"),
    (["--param", "COM_OF_LOSS_T"], "--param"),
    (["--param", "NOPE=1"], "--param"),
    (["--param", "COM_OF_LOSS_T=-5"], "--param"),
    (["--gps-noise", "-1"], "--gps-noise"),
    (["--fov", "180"], "--fov"),
    (["--start", "1,2", "--count", "2"], "--start"),
])
def test_bad_flags_are_one_line_exit_2(argv, flag, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"vehicle-sim: error: {flag}: ")
    assert "Traceback" not in err


def test_bad_scene_names_the_array(tmp_path, capsys):
    p = tmp_path / "s.npz"
    np.savez(p, prior=np.ones((4, 4)), cell_size=np.float64(1), targets=np.array([[9.0, 1.0]]))
    assert main(["--scene", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vehicle-sim: error: --scene: ") and "targets" in err


def test_unknown_flag_is_one_line_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--frobnicate"])
    assert e.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.integration
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_count_gives_each_vehicle_its_port_and_signals_stop_cleanly(sig):
    base = free_udp_ports(2)
    proc = sim_process("--sysid", "5", "--count", "2", "--connect", f"udpin:127.0.0.1:{base}",
                       "--speedup", "5")
    try:
        clients = [Client(base), Client(base + 1)]
        for k, c in enumerate(clients):
            assert c.connect(5 + k).autopilot == 12
        for c in clients:
            c.close()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert f"sysid 5 px4 on udpin:127.0.0.1:{base}" in out
    assert f"sysid 6 px4 on udpin:127.0.0.1:{base + 1}" in out
    assert "stopped at" in out and "Traceback" not in err


@pytest.mark.integration
def test_port_in_use_is_a_clean_error():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        proc = sim_process("--connect", f"udpin:127.0.0.1:{port}")
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert err.startswith("vehicle-sim: error: --connect: ") and "Traceback" not in err
