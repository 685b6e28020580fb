"""Fast-time simulation throughput: how much faster than mission time `gcs simulate` flies.

Run: ``.venv/bin/python -m benchmarks.sim_throughput [--scenes scene1,scene2,scene3]
[--vehicles 3] [--repeats 3] [--suite] [--out F]``

Each scene's 3-vehicle paper mission (its seed) is flown ``--repeats`` times in this
process, planner timing off (as ``gcs bench`` flies). Reported: the mission time
flown (the simulated end of the search), the wall time per run (min and median), and
their ratio, the speed-up over real time (goal: at least 200x). ``--suite`` also
times a whole ``gcs bench --suite paper --seeds 3`` in a child process (goal: under
10 minutes), into a temporary directory.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.machine import command_line, emit, header, single_thread

single_thread()

import numpy as np  # noqa: E402

from gcs.clock import perf_timer  # noqa: E402
from gcs.mission import load_mission, load_mission_scene  # noqa: E402
from gcs.sim import fleet_for, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GOAL_SPEEDUP = 200.0
GOAL_SUITE_S = 600.0


def fly(mission_path: Path, vehicles: int) -> tuple[float, float, dict]:
    """(mission seconds flown, wall seconds, metrics) of one fast-time run."""
    m = load_mission(mission_path)
    scene = load_mission_scene(m)
    fleet = fleet_for(m, scene, vehicles)
    t0 = perf_timer()
    r = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                 settings=m.search, vehicles=fleet, time_budget_s=m.time_budget_s,
                 dt_s=m.sim.dt_s, seed=m.sim.seed, mission_name=m.name, timer=None)
    wall = perf_timer() - t0
    flown = max(float(tr[-1, 0]) for tr in r.tracks.values())
    return flown, wall, r.metrics


def time_suite(seeds: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = perf_timer()
        subprocess.run([sys.executable, "-m", "gcs.cli", "bench", "--suite", "paper",
                        "--seeds", str(seeds), "--out", tmp], check=True, cwd=ROOT,
                       stdout=subprocess.DEVNULL)
        return perf_timer() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="scene1,scene2,scene3")
    ap.add_argument("--vehicles", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--missions-dir", type=Path, default=ROOT / "missions")
    ap.add_argument("--suite", action="store_true", help="also time gcs bench --suite paper")
    ap.add_argument("--suite-seeds", type=int, default=3)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    rows = []
    for name in args.scenes.split(","):
        path = args.missions_dir / f"{name}.toml"
        walls, flown, metrics = [], 0.0, {}
        for _ in range(args.repeats):
            flown, wall, metrics = fly(path, args.vehicles)
            walls.append(wall)
        best, med = min(walls), float(np.median(walls))
        ratio = flown / med
        rows.append(f"| {name} | {args.vehicles} | {flown:.0f} | {metrics['targets_found']}/"
                    f"{metrics['targets_total']} | {len(walls)} | {best:.2f} | {med:.2f} | "
                    f"{ratio:.0f}x | {'met' if ratio >= GOAL_SPEEDUP else 'missed'} |")
        print(rows[-1], flush=True)
    lines = ["# Fast-time simulation throughput", "",
             header(command_line("benchmarks.sim_throughput", argv)), "",
             f"Goal: a {args.vehicles}-vehicle paper mission at least {GOAL_SPEEDUP:.0f}x "
             "faster than mission time (speed-up = mission time / median wall time).", "",
             "| scene | vehicles | mission s | found | runs | wall s (min) | wall s (median) "
             "| speed-up | goal |", "|---|---|---|---|---|---|---|---|---|", *rows, ""]
    if args.suite:
        wall = time_suite(args.suite_seeds)
        verdict = "met" if wall <= GOAL_SUITE_S else f"missed by {wall - GOAL_SUITE_S:.0f} s"
        lines += [f"`gcs bench --suite paper --seeds {args.suite_seeds}` (all methods, "
                  f"scenes and fleet sizes, default jobs): {wall:.0f} s wall; goal under "
                  f"{GOAL_SUITE_S:.0f} s: {verdict}.", ""]
        print(lines[-2], flush=True)
    text = "\n".join(lines)
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
