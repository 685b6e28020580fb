"""Fleets on one machine: N `gcs agent --sim` processes (each with its vehicle-sim child)
at 1x mission time, peers through a Zenoh router, setpoints checked from the tlogs.

Run: ``.venv/bin/python -m benchmarks.scale [--vehicles 8,32] [--search-s 60]
[--map-m SIDE] [--out F]``

Per fleet size N: a generated blobs mission on a square map (side 40 m x sqrt(N) unless
``--map-m``; 1 m cells), N vehicles along the southern edge, a search budget of
``--search-s`` seconds; `[network] bus = "zenoh"`, every agent a Zenoh client of one
router (a router-mode Python session standing in for zenohd). Agents are separate OS
processes, so the GIL never serialises them. Measured:

- missed setpoint deadlines: SET_POSITION_TARGET_LOCAL_NED intervals over 1.5 periods
  during the search, from every tlog (goal: under 1%);
- CPU per vehicle: user + system time of its agent and its vehicle-sim, sampled from
  /proc every second, over the run's wall time (% of one core);
- Zenoh traffic per vehicle: payload bytes published and received per second of search;
- the planner step (p50/p99 over the fleet's steps) against N: flat or not;
- peak RSS per agent process (its own report).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.full_stack import setpoint_times, stream_stats
from benchmarks.machine import PAPER_SEARCH_TABLE, command_line, emit, header

ROOT = Path(__file__).resolve().parents[1]
TICKS = os.sysconf("SC_CLK_TCK")
SETPOINT_HZ = 15.0  # the missions' default [run] setpoint_hz


def mission_text(n: int, side_m: float, search_s: float, endpoint: str) -> str:
    starts = "\n".join(f"[[vehicles]]\nid = {k + 1}\nstart = [{(k + 0.5) * side_m / n:.2f}, 2.5]"
                       for k in range(n))
    return f"""[mission]
name = "scale{n}"
time_budget_s = {search_s}
[scene]
generator = "blobs"
seed = 5
width_m = {side_m:.1f}
height_m = {side_m:.1f}
cell_m = 1.0
n_blobs = {max(2, min(64, n))}
n_targets = {max(10, 4 * n)}
n_starts = {n}
{PAPER_SEARCH_TABLE}[network]
bus = "zenoh"
[zenoh]
mode = "client"
connect = ["{endpoint}"]
{starts}
"""


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def _children(pids: set[int]) -> dict[int, int]:
    """{child pid: parent pid} for the live children of ``pids``."""
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError, IndexError, ValueError):
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                if ppid in pids:
                    out[int(d.name)] = ppid
    return out


@contextlib.contextmanager
def router(name: str):
    import zenoh

    from gcs.peers.zenoh_bus import ZenohBusConfig, zenoh_config

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    session = zenoh.open(zenoh_config(ZenohBusConfig(vehicle_id=0, mission=name,
                                                     mode="router", listen=(endpoint,))))
    try:
        yield endpoint
    finally:
        session.close()


def run_fleet(n: int, search_s: float, side_m: float | None, tmp: Path,
              speedup: float = 1.0) -> dict:
    side = side_m or 40.0 * math.sqrt(n)
    with router(f"scale{n}") as endpoint:
        mission = tmp / "mission.toml"
        mission.write_text(mission_text(n, side, search_s, endpoint))
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        procs = {k: subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "agent", "--mission", str(mission), "--vehicle",
             str(k), "--sim", "--speedup", str(speedup), "--out", str(tmp / f"out{k}")],
            cwd=ROOT, env=env,
            stdout=subprocess.DEVNULL, stderr=open(tmp / f"agent{k}.err", "w"))  # noqa: SIM115
            for k in range(1, n + 1)}
        owner = {p.pid: k for k, p in procs.items()}
        cpu: dict[int, float] = {}
        t0 = time.monotonic()
        while any(p.poll() is None for p in procs.values()):
            live = {p.pid for p in procs.values() if p.poll() is None}
            for child, parent in _children(live).items():
                owner.setdefault(child, owner[parent])
            for pid in owner:
                c = _cpu_s(pid)
                if c is not None:
                    cpu[pid] = max(cpu.get(pid, 0.0), c)
            time.sleep(1.0)  # a benchmark sampling /proc, not a test
        wall = time.monotonic() - t0
    per_vehicle_cpu = {k: 0.0 for k in procs}
    for pid, c in cpu.items():
        per_vehicle_cpu[owner[pid]] += c
    late, gap_ms, steps50, steps99, rss, tx, rx, ok = [], [], [], [], [], [], [], 0
    for k, p in procs.items():
        out = tmp / f"out{k}"
        if p.returncode != 0 or not (out / "report.json").exists():
            err = (tmp / f"agent{k}.err").read_text()[-300:]
            print(f"vehicle {k}: exit {p.returncode}: {err}", file=sys.stderr)
            continue
        r = json.loads((out / "report.json").read_text())
        (v,) = r["vehicle_runs"]
        ok += v["error"] is None
        t = setpoint_times(out / f"vehicle{k}.tlog")
        t_start = r["run"]["search_start_tlog_s"]
        t = t[(t >= t_start) & (t <= t_start + (v["search_end_t_s"] or 0.0))]
        if len(t) > 2:
            stream = stream_stats(t, SETPOINT_HZ)
            late.append(stream["late_share"])
            gap_ms.append(stream["max_ms"])
        st = r["planner_step_ms"]
        steps50.append(st["p50"])
        steps99.append(st["p99"])
        rss.append(r["run"]["peak_rss_mb"])
        bus = v["peer_bus"] or {}
        dur = max(v["search_end_t_s"] or 1.0, 1.0)
        tx.append(bus.get("published_bytes", 0) / dur)
        rx.append(bus.get("received_bytes", 0) / dur)
    return {"n": n, "side_m": side, "ok": ok, "wall_s": wall,
            "late_mean": float(np.mean(late)) if late else float("nan"),
            "late_max": float(np.max(late)) if late else float("nan"),
            "gap_max_ms": float(np.max(gap_ms)) if gap_ms else float("nan"),
            "cpu_pct": 100 * float(np.mean(list(per_vehicle_cpu.values()))) / wall,
            "step_p50": float(np.median(steps50)) if steps50 else float("nan"),
            "step_p99": float(np.median(steps99)) if steps99 else float("nan"),
            "rss_med": float(np.median(rss)) if rss else float("nan"),
            "rss_max": float(np.max(rss)) if rss else float("nan"),
            "tx_bps": float(np.mean(tx)) if tx else 0.0,
            "rx_bps": float(np.mean(rx)) if rx else 0.0}


def row(r: dict) -> str:
    return (f"| {r['n']} | {r['side_m']:.0f} m | {r['ok']}/{r['n']} | {r['wall_s']:.0f} | "
            f"{100 * r['late_mean']:.2f}% | {100 * r['late_max']:.2f}% | {r['gap_max_ms']:.0f} | "
            f"{r['cpu_pct']:.1f}% | {r['tx_bps'] / 1e3:.1f} / {r['rx_bps'] / 1e3:.1f} | "
            f"{r['step_p50']:.1f} / {r['step_p99']:.1f} | "
            f"{r['rss_med']:.0f} / {r['rss_max']:.0f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", default="8,32")
    ap.add_argument("--search-s", type=float, default=60.0)
    ap.add_argument("--map-m", type=float, help="map side (default 40 m x sqrt(N))")
    ap.add_argument("--speedup", type=float, default=1.0,
                    help="mission time per wall second (the goal is stated at 1x)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    rows = []
    for n in [int(s) for s in args.vehicles.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            rows.append(row(run_fleet(n, args.search_s, args.map_m, Path(tmp), args.speedup)))
        print(rows[-1], flush=True)
    cmd = command_line("benchmarks.scale", argv)
    text = "\n".join([
        "# Fleet scale on one machine (agents as processes)", "",
        header(cmd.strip()), "",
        f"Mission time at {args.speedup:g}x wall time. Search budget {args.search_s:g} s "
        f"per run, setpoints at {SETPOINT_HZ:g} Hz; late = intervals "
        "over 1.5 periods during the search (goal: under 1%); CPU = agent + vehicle-sim "
        "per vehicle, % of one core over the run; Zenoh = payload kB/s per vehicle "
        "(published / received); step = planner ms (median over vehicles of p50 / p99); "
        "RSS = peak MB per agent process (median / max).", "",
        "| vehicles | map | ok | wall s | late (mean) | late (worst) | longest gap ms "
        "| CPU / vehicle | Zenoh kB/s tx / rx | step p50 / p99 ms | RSS MB |",
        "|---|---|---|---|---|---|---|---|---|---|---|", *rows, ""])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
