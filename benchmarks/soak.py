"""Soak: a long `gcs run --sim` (default 2 h of mission time at speed-up) on lossy peer
links, watched from outside for growth in memory, threads and open files.

Run: ``.venv/bin/python -m benchmarks.soak [--hours 2] [--speedup 20] [--out F]``

Three vehicles search a 600 m x 600 m map (2 m cells) with many targets, so the search
runs for the whole budget; the peer bus drops 20% of messages in Gilbert-Elliott
bursts. The vehicles' batteries do not drain (VSIM_BAT_DRAIN 0) and PX4's setpoint-loss
timeout is 10 s (COM_OF_LOSS_T), so the run is about leaks, not failsafe timing on a
shared machine. Every few wall seconds the ground process's RSS, thread count and open
file descriptors are read from /proc. Reported: samples over the run, the RSS slope over
the second half of the search (a linear fit, MB per hour of mission time), threads and
descriptors at the start and end of the search, tasks and threads left when the runner
returned (report.json), and whether any vehicle-sim outlived the run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.machine import PAPER_SEARCH_TABLE, command_line, emit, header

ROOT = Path(__file__).resolve().parents[1]


def mission_text(hours: float) -> str:
    vehicles = "\n".join(f"[[vehicles]]\nid = {k}\nstart = [{x:.1f}, 2.5]\n"
                         "sim_params = { VSIM_BAT_DRAIN = 0.0, COM_OF_LOSS_T = 10.0 }"
                         for k, x in ((1, 100.0), (2, 300.0), (3, 500.0)))
    return f"""[mission]
name = "soak"
time_budget_s = {hours * 3600.0:.1f}
[scene]
generator = "blobs"
seed = 11
width_m = 600.0
height_m = 600.0
cell_m = 2.0
n_blobs = 12
n_targets = 400
{PAPER_SEARCH_TABLE}[network]
bus = "zenoh"
drop_probability = 0.1
[network.burst]
p_good_to_bad = 0.05
p_bad_to_good = 0.5
loss_good = 0.0
loss_bad = 1.0
{vehicles}
"""


def sample(pid: int) -> dict | None:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
        threads = len(os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return None
    rss = next(int(line.split()[1]) for line in status.splitlines()
               if line.startswith("VmRSS:")) / 1024.0
    return {"rss_mb": rss, "fds": fds, "threads": threads}


def sims_alive(out: Path) -> int:
    scene = str(out / "scene.npz").encode()
    n = 0
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                argv = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            n += b"vehicle_sim" in argv and scene in argv
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--every-s", type=float, default=2.0, help="wall seconds between samples")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        mission = tmp_path / "soak.toml"
        mission.write_text(mission_text(args.hours))
        out = tmp_path / "out"
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
                                 "--speedup", str(args.speedup), "--out", str(out)], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rows = []
        while proc.poll() is None:
            s = sample(proc.pid)
            if s is not None:
                rows.append({"mission_s": (time.monotonic() - t0) * args.speedup, **s})
            time.sleep(args.every_s)  # a benchmark sampling /proc, not a test
        wall = time.monotonic() - t0
        left = sims_alive(out)
        report = json.loads((out / "report.json").read_text())
    runs = report["vehicle_runs"]
    search_s = max(v["search_end_t_s"] or 0.0 for v in runs)
    a = np.array([[r["mission_s"], r["rss_mb"], r["threads"], r["fds"]] for r in rows])
    # the search is the middle of the run (take-off before it, landing after it)
    start = a[0, 0] + 0.1 * search_s
    in_search = a[(a[:, 0] >= start) & (a[:, 0] <= start + 0.85 * search_s)]
    if len(in_search) < 4:  # a smoke run too short to fit: use every sample
        in_search = a
    second = in_search[in_search[:, 0] >= in_search[0, 0] + 0.5 * (in_search[-1, 0]
                                                                  - in_search[0, 0])]
    slope = (float(np.polyfit(second[:, 0] / 3600.0, second[:, 1], 1)[0])
             if len(second) >= 2 else float("nan"))
    marks = np.linspace(0, len(in_search) - 1, 7).astype(int)
    table = [f"| {in_search[k, 0]:.0f} | {in_search[k, 1]:.1f} | {in_search[k, 2]:.0f} | "
             f"{in_search[k, 3]:.0f} |" for k in marks]
    cmd = command_line("benchmarks.soak", argv)
    ends = ", ".join(f"{v['id']}: {v['error'] or v['end_reason']}" for v in runs)
    text = "\n".join([
        "# Soak: a long gcs run --sim on lossy links", "", header(cmd.strip()), "",
        f"- {args.hours:g} h budget at speed-up {args.speedup:g}: {wall:.0f} s wall, search "
        f"{search_s:.0f} s of mission time, {report['targets_found']}/"
        f"{report['targets_total']} targets, {report['total_path_length_m']:.0f} m flown by "
        f"the three; end: {ends}",
        f"- {len(rows)} samples of the ground process (every {args.every_s:g} s wall)",
        f"- RSS slope over the second half of the search: {slope:+.1f} MB per mission hour "
        f"(RSS {second[0, 1]:.1f} -> {second[-1, 1]:.1f} MB)",
        f"- threads {in_search[0, 2]:.0f} -> {in_search[-1, 2]:.0f}, open descriptors "
        f"{in_search[0, 3]:.0f} -> {in_search[-1, 3]:.0f} (start -> end of the search)",
        f"- when the runner returned: {report['run']['tasks_left']} asyncio task(s) and "
        f"{report['run']['threads_left']} thread(s) besides its own; vehicle-sim processes "
        f"alive after the run: {left}", "",
        "| mission s | RSS MB | threads | fds |", "|---|---|---|---|", *table, ""])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
