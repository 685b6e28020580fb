"""Where the paper suite's time goes: every run timed, summed per method and table.

Run: ``.venv/bin/python -m benchmarks.suite_time [--seeds 1] [--scenes ...]
[--planners ...] [--tables single,multi,scale] [--quick] [--jobs 2] [--out F]``

Issue 9 asks for the whole ``gcs bench --suite paper`` (3 seeds) in under 10 minutes.
This flies the suite's own cases (``gcs.bench.suite.paper_plan`` and ``run_case``, so
exactly what the suite flies, flying on for the expectation included) for ``--seeds``
seeds, times each run in its worker process, and reports the wall time, the sum of the
runs' times (what 2 workers share), that sum per method and per table, the costliest
runs, and the projection to the suite's 3 seeds (seed count scales every case but the
scalability table's, which flies seed 0 only). Nothing is written to the suite's
``runs/``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

from benchmarks.machine import command_line, emit, fly_all, header, single_thread

single_thread()

from gcs.bench.suite import Case, paper_plan, run_case  # noqa: E402

GOAL_S = 600.0
SUITE_SEEDS = 3


def timed(case: Case) -> tuple[float, float]:
    """(wall seconds of the run, its working time in mission seconds)."""
    t0 = time.perf_counter()
    metrics = run_case(case)["metrics"]
    return time.perf_counter() - t0, float(metrics["working_time_s"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.suite_time")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--scenes", default="",
                    help="mission files, comma-separated; default: the suite's")
    ap.add_argument("--planners", default="", help="comma-separated; default: all")
    ap.add_argument("--tables", default="single,multi,scale")
    ap.add_argument("--quick", action="store_true", help="the suite's --quick plan")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    plan = paper_plan(seeds=args.seeds, quick=args.quick,
                      scenes=[s for s in args.scenes.split(",") if s] or None)
    planners = {p for p in args.planners.split(",") if p}
    tables = set(args.tables.split(","))
    cases = [c for c in plan.cases()
             if c.table in tables and (not planners or c.planner in planners)]
    if not cases:
        raise SystemExit("--planners/--tables: no case of the suite is left to fly")
    t0 = time.perf_counter()
    got = fly_all(timed, cases, args.jobs)
    wall = time.perf_counter() - t0
    total = sum(w for w, _ in got.values())
    by_planner: dict[str, float] = defaultdict(float)
    by_table: dict[str, float] = defaultdict(float)
    count: dict[str, int] = defaultdict(int)
    for c, (w, _) in got.items():
        by_planner[c.planner] += w
        by_table[c.table] += w
        count[c.planner] += 1
    # a projection to the suite's seeds: every table but scale flies each seed
    per_seed = sum(w for c, (w, _) in got.items() if c.table != "scale") / plan.seeds
    projected = (per_seed * SUITE_SEEDS + by_table.get("scale", 0.0)) / args.jobs
    rows_p = [f"| {p} | {count[p]} | {s:.0f} | {100 * s / total:.0f}% | {s / count[p]:.1f} |"
              for p, s in sorted(by_planner.items(), key=lambda kv: -kv[1])]
    rows_t = [f"| {t} | {s:.0f} | {100 * s / total:.0f}% |"
              for t, s in sorted(by_table.items(), key=lambda kv: -kv[1])]
    costly = sorted(got.items(), key=lambda kv: -kv[1][0])[:10]
    rows_c = [f"| {c.name} | {w:.1f} | {wt:.0f} |" for c, (w, wt) in costly]
    whole = not (planners or args.scenes or args.quick) and tables >= {"single", "multi", "scale"}
    verdict = ("a part of the suite: no verdict" if not whole else
               "met" if projected <= GOAL_S else f"missed by {projected / GOAL_S:.1f}x")
    text = "\n".join([
        "# Paper suite: where its time goes",
        "",
        header(command_line("benchmarks.suite_time", argv)),
        f"- {len(cases)} runs of the suite's cases ({plan.seeds} seed(s)), {args.jobs} "
        f"worker processes, {wall:.0f} s wall time; each run timed in its worker",
        "",
        f"Sum of the runs' wall times: {total:.0f} s. Projected `gcs bench --suite paper` "
        f"({SUITE_SEEDS} seeds, {args.jobs} workers, these tables and methods): "
        f"{projected:.0f} s; goal {GOAL_S:.0f} s: **{verdict}**.",
        "",
        "| method | runs | run time s (sum) | share | s per run |",
        "|---|---|---|---|---|",
        *rows_p,
        "",
        "| table | run time s (sum) | share |",
        "|---|---|---|",
        *rows_t,
        "",
        "The ten costliest runs:",
        "",
        "| run | wall s | working time s (mission) |",
        "|---|---|---|",
        *rows_c,
        "",
    ])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
