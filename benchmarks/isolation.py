"""Planner isolation: does the setpoint stream keep its deadlines while plans run?

A :class:`SlowPlanner` wraps the real ``lookahead`` planner and first burns ``burn_s``
of CPU inside one GIL-holding C call (the builtin ``sum`` over a ``range``, which never
releases the GIL). Three vehicles fly it with ``gcs run --sim`` at a speed-up under each
way of running plans (``run.planner_workers``):

- ``threads`` (0): plans on threads of the ground's own process;
- ``pool`` (default, one worker per vehicle up to one per core: 2 here);
- ``per-vehicle`` (3): one worker process per vehicle.

Measured per run: every vehicle's setpoint intervals in mission time (report.json, from
the ground's own accounting, cross-checked against the tlogs), the plans made, the plan
latency, failsafes (vehicles that left OFFBOARD), and the peak PSS of the ground and its
planner workers (the vehicle simulators are the same in every option and left out).

    python -m benchmarks.isolation [--runs 1] [--burn-s 2.0] [--speedup 10] [--out MD]
    python -m benchmarks.isolation gcs ARGS...   # gcs ARGS with "slow-lookahead" known
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BURN_ENV = "GCS_BENCH_BURN_S"
OPTIONS = {"threads": 0, "pool": None, "per-vehicle": 3}
_RATE: list[float] = []  # range items summed per CPU second, measured once per process


def burn(seconds: float) -> None:
    """Hold the GIL for at least ``seconds`` of CPU: one C call sized by the fastest of
    three timed calls, topped up by calls of 0.1 s until the CPU time is spent."""
    if not _RATE:
        rates = []
        for _ in range(3):
            t = time.thread_time()
            sum(range(3_000_000))
            rates.append(3_000_000 / max(time.thread_time() - t, 1e-6))
        _RATE.append(max(rates))
    end = time.thread_time() + seconds
    sum(range(int(seconds * _RATE[0])))
    while time.thread_time() < end:
        sum(range(int(0.1 * _RATE[0])))


class SlowPlanner:
    """``inner``'s plans, each after ``burn_s`` of GIL-holding CPU (a test double)."""

    def __init__(self, inner, burn_s: float) -> None:
        self.inner, self.burn_s = inner, burn_s

    def step(self, now_s, state, peers_xy_m, belief):
        burn(self.burn_s)
        return self.inner.step(now_s, state, peers_xy_m, belief)


def register_slow(burn_s: float) -> None:
    """Make "slow-lookahead" a planner name (registry and mission check) in this process."""
    from gcs.planner import config
    from gcs.planner.registry import make_planner, register

    config.PLANNERS = (*config.PLANNERS, "slow-lookahead")
    register("slow-lookahead", lambda ctx: SlowPlanner(make_planner("lookahead", ctx), burn_s))


def mission_text(name: str, workers: int | None, budget_s: float) -> str:
    pool = "" if workers is None else f"planner_workers = {workers}\n"
    return f"""
[mission]
name = "{name}"
time_budget_s = {budget_s}
[scene]
generator = "blobs"
seed = 11
width_m = 60.0
height_m = 40.0
cell_m = 1.0
n_blobs = 3
n_targets = 6
[search]
planner = "slow-lookahead"
lookahead_steps = 5
vmax_mps = 2.0
amax_mps2 = 2.0
sensor_side_m = 5.0
[run]
setpoint_hz = 10.0
{pool}[sim]
seed = 0
[[vehicles]]
id = 1
start = [10.0, 2.5]
[[vehicles]]
id = 2
start = [30.0, 2.5]
[[vehicles]]
id = 3
start = [50.0, 2.5]
"""


def _pss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def _ground_tree(root: int) -> list[int]:
    """``root`` and its descendants, vehicle simulators left out."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if b"vehicle_sim" not in cmd and b"vehicle-sim" not in cmd:
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += children.get(pid, [])
    return out


def fly(mission: Path, out: Path, speedup: float, burn_s: float) -> dict:
    """One ``gcs run --sim`` of ``mission``; its report, and the peak PSS it took."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{BURN_ENV: str(burn_s)})
    proc = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.isolation", "gcs", "run", str(mission), "--sim",
         "--speedup", str(speedup), "--out", str(out)], cwd=ROOT, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak = [0]

    def sample() -> None:
        while proc.poll() is None:
            peak[0] = max(peak[0], sum(_pss_kb(p) for p in _ground_tree(proc.pid)))
            time.sleep(0.5)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    text, _ = proc.communicate(timeout=900)
    sampler.join()
    if proc.returncode not in (0, 1) or not (out / "report.json").exists():
        raise RuntimeError(f"gcs run failed ({proc.returncode}): {text[-800:]}")
    report = json.loads((out / "report.json").read_text())
    report["_peak_pss_mb"] = peak[0] / 1024
    report["_output"] = text
    return report


def summarise(report: dict, out: Path) -> dict:
    """The worst vehicle's intervals, the fleet's plans, failsafes (from the tlogs)."""
    from benchmarks.full_stack import failsafe_t, setpoint_times

    runs = report["vehicle_runs"]
    sp = [v["setpoints"] for v in runs]
    t0 = report["run"]["search_start_tlog_s"]
    failsafes = sum(failsafe_t(out / f"vehicle{v['id']}.tlog", t0,
                               t0 + (v["search_end_t_s"] or 0.0)) is not None for v in runs)
    tlog_max = 0.0
    for v in runs:  # the search's setpoints, and the end of the search as the last
        t = setpoint_times(out / f"vehicle{v['id']}.tlog")
        end = t0 + (v["search_end_t_s"] or 0.0)
        t = np.append(t[(t >= t0) & (t <= end)], end)
        tlog_max = max(tlog_max, float(np.diff(t).max()) if len(t) > 1 else end - t0)
    return {"p99_s": max(s["p99_s"] for s in sp), "max_s": max(s["max_s"] for s in sp),
            "gaps": sum(s["gaps_over_0_5_s"] for s in sp),
            "plans": sum(sum(v["plan_modes"].values()) for v in runs),
            "latency_p50_s": float(np.median([v["plan_latency"]["p50_s"] for v in runs
                                              if v["plan_latency"]["p50_s"] is not None]
                                             or [np.nan])),
            "tlog_max_s": tlog_max, "failsafes": failsafes, "found": report["targets_found"],
            "pss_mb": report["_peak_pss_mb"], "workers": report["run"]["planner_workers"],
            "verdict": report["run"]["stream_verdict"]}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["gcs"]:
        register_slow(float(os.environ.get(BURN_ENV, "2.0")))
        from gcs.cli import main as gcs_main

        return gcs_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m benchmarks.isolation")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--burn-s", type=float, default=2.0)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--budget-s", type=float, default=120.0)
    ap.add_argument("--work", type=Path, default=Path("/tmp/gcs-isolation"))
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/planner_isolation.md")
    args = ap.parse_args(argv)
    rows = []
    for name, workers in OPTIONS.items():
        for k in range(args.runs):
            work = args.work / f"{name}-{k}"
            work.mkdir(parents=True, exist_ok=True)
            mission = work / "mission.toml"
            mission.write_text(mission_text(f"iso-{name}", workers, args.budget_s))
            s = summarise(fly(mission, work / "out", args.speedup, args.burn_s), work / "out")
            rows.append((name, k, s))
            print(name, k, s, flush=True)
    write_table(args, argv, rows)
    return 0


def write_table(args, argv, rows) -> None:
    from benchmarks.machine import command_line, header

    load = os.getloadavg()
    lines = ["# Planner isolation: setpoint deadlines while plans run", "",
             header(command_line("benchmarks.isolation", argv).strip()),
             f"- load average at the end: {load[0]:.2f}", "",
             f"Three vehicles (PX4 profile), `--speedup {args.speedup:g}`, "
             f"each plan after {args.burn_s:g} s of GIL-holding CPU, setpoints at 10 Hz "
             f"(period 0.1 s), {args.runs} run(s) per option. Intervals are mission "
             "time, the worst vehicle's; PSS is the peak of the ground process plus its "
             "planner workers (the simulators are left out).", "",
             "| option | workers | run | interval p99 (s) | max (s) | max in tlog (s) | "
             "gaps > 0.5 s | plans | plan latency p50 (s) | failsafes | found | PSS (MB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, k, s in rows:
        lines.append(f"| {name} | {s['workers']} | {k + 1} | {s['p99_s']:.3f} | "
                     f"{s['max_s']:.2f} | {s['tlog_max_s']:.2f} | {s['gaps']} | {s['plans']} | "
                     f"{s['latency_p50_s']:.1f} | {s['failsafes']} | {s['found']} | "
                     f"{s['pss_mb']:.0f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
