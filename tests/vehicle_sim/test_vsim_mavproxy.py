"""MAVProxy (a real third-party ground station) sees the vehicle and reports its mode."""

import os
import queue
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from vehicle_sim.clock import ScaledClock, wall_seconds
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import VehicleConfig

pytestmark = pytest.mark.integration
_BESIDE = Path(sys.executable).parent / "mavproxy.py"  # the venv's, found without PATH
MAVPROXY = str(_BESIDE) if _BESIDE.exists() else shutil.which("mavproxy.py")
# `python3 dev setup` installs it; in CI a missing MAVProxy is a failure, not a skip
_SKIP = MAVPROXY is None and not os.environ.get("CI")


class Lines:
    """MAVProxy's stdout, line by line, read on a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.q: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc) -> None:
        for line in proc.stdout:
            self.q.put(line.rstrip("\n"))

    def wait_for(self, text: str, timeout_s: float = 15.0) -> str:
        end = wall_seconds() + timeout_s
        while (left := end - wall_seconds()) > 0:
            try:
                line = self.q.get(timeout=left)
            except queue.Empty:
                break
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; it printed: {self.seen[-20:]}")


@pytest.mark.skipif(_SKIP, reason="MAVProxy is not installed (python3 dev setup installs it)")
@pytest.mark.parametrize("profile, first_mode, command, next_mode", [
    ("px4", "LOITER", "long DO_SET_MODE 1 4 6", "LAND"),
    ("ardupilot", "STABILIZE", "mode GUIDED", "GUIDED"),
])
def test_mavproxy_detects_the_vehicle_and_reports_its_mode(tmp_path, profile, first_mode,
                                                           command, next_mode):
    cfg = SimConfig(vehicles=[VehicleConfig(sysid=1, profile=profile)],
                    conns=[ConnSpec(mode="udpin", host="127.0.0.1", port=0)])
    sim = SimThread(cfg, ScaledClock(2.0))
    proc = subprocess.Popen(
        [MAVPROXY, f"--master=udpout:127.0.0.1:{sim.ports()[0]}", f"--state-basedir={tmp_path}",
         "--logfile", str(tmp_path / "mav.tlog")],
        cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    try:
        out = Lines(proc)
        out.wait_for("Detected vehicle 1:1")
        out.wait_for(f"Mode {first_mode}")
        proc.stdin.write(command + "\n")
        proc.stdin.flush()
        out.wait_for(f"Mode {next_mode}")
        assert sim.running.vehicles[0].autopilot.mode.value in ("land", "offboard")
        assert not any("fence breach" in line for line in out.seen)
    finally:
        proc.kill()
        proc.wait(5)
        sim.stop()
