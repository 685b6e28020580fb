"""The full stack at speed-up on generated real-terrain scenes: does `gcs run --sim` keep
its setpoint deadlines at 10, 20 and 30x, and how close is it to `gcs simulate`?

Each run generates a fresh scene (the ``intertidal`` generator, a tidal-flat DEM with
crab-like targets, ``--side-m`` metres square, seed ``--seed0 + run``), flies three
vehicles with ``gcs run --sim --speedup K`` (real vehicle-sim processes, real UDP and
Zenoh on 127.0.0.1) and reads, per vehicle: the setpoint intervals in mission time (the
report's own accounting), gaps over 0.5 s, and whether the vehicle left its search mode
on its own (a failsafe, from its tlog). The run's working time is compared with
`gcs simulate` of the same mission (fast time, the same planner and seeds).

    python -m benchmarks.full_stack_terrain [--speedups 10,20,30] [--runs 3]
        [--side-m 150] [--targets 12] [--budget-s 1500] [--out F.md]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.full_stack import failsafe_t
from benchmarks.machine import PAPER_SEARCH_TABLE, command_line, emit, header
from gcs.mission import load_mission, load_mission_scene
from gcs.sim import fleet_for, simulate

ROOT = Path(__file__).resolve().parents[1]


def mission_text(name: str, seed: int, side_m: float, n_targets: int, budget_s: float) -> str:
    xs = [side_m * f for f in (1 / 6, 1 / 2, 5 / 6)]
    vehicles = "".join(f"[[vehicles]]\nid = {k + 1}\nstart = [{x:.1f}, 2.5]\n\n"
                       for k, x in enumerate(xs))
    return f"""[mission]
name = "{name}"
time_budget_s = {budget_s}

[scene]
generator = "intertidal"
seed = {seed}
width_m = {side_m}
height_m = {side_m}
cell_m = 1.0
n_targets = {n_targets}
n_channels = 3
prior_mode = "coarse"

{PAPER_SEARCH_TABLE}
[sim]
seed = 0

{vehicles}"""


def fly(mission: Path, speedup: float, out: Path) -> tuple[dict, str]:
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(mission), "--sim",
                           "--speedup", str(speedup), "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True)
    if not (out / "report.json").exists():
        raise RuntimeError(f"gcs run failed ({proc.returncode}): {proc.stderr[-800:]}")
    return json.loads((out / "report.json").read_text()), proc.stdout


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedups", default="10,20,30")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--side-m", type=float, default=150.0)
    ap.add_argument("--targets", type=int, default=12)
    ap.add_argument("--budget-s", type=float, default=1500.0)
    ap.add_argument("--seed0", type=int, default=301)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    rows, totals = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(args.runs):
            seed = args.seed0 + run
            mission = Path(tmp) / f"terrain{seed}.toml"
            mission.write_text(mission_text(f"terrain{seed}", seed, args.side_m,
                                            args.targets, args.budget_s))
            m = load_mission(mission)
            scene = load_mission_scene(m)
            ideal = simulate(grid=scene.grid, prior=scene.prior,
                             targets_xy_m=scene.targets_xy_m, settings=m.search,
                             vehicles=fleet_for(m, scene, None), time_budget_s=m.time_budget_s,
                             dt_s=m.sim.dt_s, seed=m.sim.seed).metrics
            for k in [float(s) for s in args.speedups.split(",")]:
                out = Path(tmp) / f"out{seed}-{k:g}"
                r, _ = fly(mission, k, out)
                t0 = r["run"]["search_start_tlog_s"]
                fs = 0
                for v in r["vehicle_runs"]:
                    s = v["setpoints"]
                    end = t0 + (v["search_end_t_s"] or 0.0)
                    failed = failsafe_t(out / f"vehicle{v['id']}.tlog", t0, end,
                                        v["autopilot"]) is not None
                    fs += failed
                    rows.append(f"| {k:g} | {seed} | {v['id']} | {s['n']} | "
                                f"{1e3 * s['p50_s']:.0f} | {1e3 * s['p99_s']:.0f} | "
                                f"{1e3 * s['max_s']:.0f} | {s['gaps_over_0_5_s']} | "
                                f"{'yes' if failed else 'no'} |")
                    print(rows[-1], flush=True)
                gap = r["working_time_s"] / ideal["working_time_s"] - 1.0
                totals.append((k, seed, r, ideal, gap, fs))
                print(f"speed-up {k:g} seed {seed}: found {r['targets_found']}/"
                      f"{r['targets_total']}, working {r['working_time_s']:.0f} s vs "
                      f"{ideal['working_time_s']:.0f} s ({100 * gap:+.1f}%), failsafes {fs}, "
                      f"wall {r['run']['wall_s']:.0f} s", flush=True)
    summary = [f"| {k:g} | {seed} | {r['run']['wall_s']:.0f} | {r['targets_found']}/"
               f"{r['targets_total']} | {r['working_time_s']:.1f} | "
               f"{ideal['working_time_s']:.1f} | {100 * gap:+.1f}% | {fs} |"
               for k, seed, r, ideal, gap, fs in totals]
    text = "\n".join([
        "# Full stack on generated real-terrain scenes: deadlines and working time", "",
        header(command_line("benchmarks.full_stack_terrain", argv).strip()), "",
        f"Three vehicles (PX4 profile) on `intertidal` scenes of {args.side_m:g} m x "
        f"{args.side_m:g} m with {args.targets} targets, one fresh scene per run (seeds "
        f"{args.seed0}..{args.seed0 + args.runs - 1}), {args.runs} run(s) per speed-up, "
        "setpoints at 15 Hz. Intervals are the report's accounting, in ms of mission "
        "time; a failsafe is the vehicle leaving OFFBOARD on its own during the search "
        "(its tlog).", "",
        "| speed-up | seed | vehicle | setpoints | p50 ms | p99 ms | max ms | gaps > 0.5 s "
        "| failsafe |", "|---|---|---|---|---|---|---|---|---|", *rows, "",
        "| speed-up | seed | wall s | found | working time s | gcs simulate s | gap "
        "| failsafes |", "|---|---|---|---|---|---|---|---|", *summary, ""])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
