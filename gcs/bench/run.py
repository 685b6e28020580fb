"""The ``gcs bench`` command: run a suite, write ``results.md``, figures and run JSONs."""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.bench import report
from gcs.bench.suite import SuitePlan, paper_plan, run_cases, seeded_mission
from gcs.clock import WallClock
from gcs.mission import load_mission_scene
from gcs.sim import fleet_for


@dataclass(frozen=True, kw_only=True)
class Bound:
    lower_m: float
    upper_m: float
    time_lower_s: float


def oracle_bounds(plan: SuitePlan) -> dict[tuple[str, str], list[Bound]]:
    """The oracle's bounds per (table, scene), one per seed."""
    from gcs.bench.oracle import flight_time_lower_s, multi_vehicle_bound, single_vehicle_bound

    out: dict[tuple[str, str], list[Bound]] = {}
    for s in plan.scenes:
        for k in range(plan.seeds):
            mission = seeded_mission(s, k)
            scene = load_mission_scene(mission)
            side, lim = mission.search.sensor_side_m, mission.search
            for table, n in (("single", 1), ("multi", plan.multi_vehicles)):
                starts = np.array([v.start_xy_m for v in fleet_for(mission, scene, n)])
                b = (single_vehicle_bound(starts[0], scene.targets_xy_m, side) if n == 1
                     else multi_vehicle_bound(starts, scene.targets_xy_m, side))
                t = flight_time_lower_s(b.lower_m, lim.vmax_mps, lim.amax_mps2)
                out.setdefault((table, s), []).append(
                    Bound(lower_m=b.lower_m, upper_m=b.upper_m, time_lower_s=t))
    return out


def _progress(clock: WallClock):
    tty = sys.stderr.isatty()

    def show(done: int, total: int, name: str) -> None:
        el = clock.now()  # wall time of the bench itself, for the operator
        eta = el / done * (total - done)
        line = f"bench [{done}/{total}] {el:5.0f} s elapsed, ~{eta:4.0f} s left  {name}"
        if tty:
            sys.stderr.write("\r" + line[:110].ljust(110))
        elif done == total or done % 10 == 0:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    return show


def bench_paper(*, seeds: int, quick: bool, out: Path, jobs: int | None,
                scenes: list[str] | None, command: str, report_only: bool = False) -> int:
    plan = paper_plan(seeds=seeds, quick=quick, scenes=scenes)
    cases = plan.cases()
    clock = WallClock()
    if report_only:
        runs = load_runs(cases, out)
    else:
        runs = run_cases(cases, out, jobs=jobs, progress=_progress(clock))
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    oracle = oracle_bounds(plan)
    report.success_figure(plan, runs, out / "found_vs_path.png")
    report.scale_figure(runs, out / "scalability.png")
    elapsed = clock.now()
    text = _markdown(plan, runs, oracle, command=command, elapsed_s=elapsed, jobs=jobs,
                     report_only=report_only)
    (out / "results.md").write_text(text)
    print(f"wrote {out / 'results.md'} ({len(cases)} runs in {elapsed:.0f} s)")
    return 0


def load_runs(cases, out: Path) -> list[dict]:
    """The runs of an earlier ``gcs bench`` into ``out`` (for ``--report-only``)."""
    import json

    runs = []
    for case in cases:
        path = out / "runs" / f"{case.name}.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing run; run the suite without --report-only")
        runs.append(json.loads(path.read_text()))
    return runs


def _markdown(plan: SuitePlan, runs, oracle, *, command: str, elapsed_s: float, jobs,
              report_only: bool = False) -> str:
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    seeds = f"{plan.seeds} seed(s) per scene"
    how = (f"{len(runs)} runs, {seeds}, read from runs/ (flown earlier; this report was "
           f"rebuilt in {elapsed_s:.0f} s)" if report_only else
           f"{len(runs)} runs, {seeds}, {jobs or 'all'} worker process(es), "
           f"{elapsed_s:.0f} s wall time")
    parts = [
        "# Paper suite: every method on the same scenes, seeds and limits",
        "",
        f"- date: {date}",
        f"- machine: {_machine()}",
        f"- command: `{command}`",
        f"- {how}",
        "- every method flies the same vehicle limits (Vmax 2 m/s, Amax 2 m/s^2), 5 m "
        "square footprint, detection rate 1 and the same quintic trajectory generator",
        "- path lengths are the mean ± std over the seeds where the method found every "
        "target; [k/n] counts those seeds",
        "",
        "## Table I: one UAV, path length to find every target",
        "",
        *report.table_single(plan, runs, oracle),
        "",
        "Relative to zig-zag (our scenes are not the paper's, so compare these ratios, "
        "not the metres):",
        "",
        *report.table_ratios(plan, runs),
        "",
        "Path when 50%, 80% and 100% of the targets were found (mean over seeds; — where "
        "a seed never got there), and the prior-rank ideal: the area whose prior is at "
        "least the prior under the least likely target, divided by the footprint side. "
        "Any prior-guided sweep must cover it to find every target:",
        "",
        *report.table_shares(plan, runs),
        "",
        "![targets found versus path length](found_vs_path.png)",
        "",
        f"## Table II: {plan.multi_vehicles} UAVs, path of each UAV and working time",
        "",
        *report.table_multi(plan, runs, oracle),
        "",
        "## Expected find-all over the truth's target draws",
        "",
        "A run's find-all depends on where its few targets fell. With detection rate 1 "
        "and no peer network the flight does not depend on the targets, so each run "
        "flies on after its targets are found until every draw of targets from the "
        "scene's truth density would be found (at most 0.1% probability left), and the "
        "find-all expected over the draws is computed exactly from when each cell was "
        "first looked at (`gcs.bench.expected`). Only the scene seeds vary: mean ± std "
        "over them, and the ratio of means to zig-zag's. — [k/n]: in k seeds more than "
        "0.1% of the draws were still unfound when the flight ended (the time budget, a "
        "stalled method, or twice the longer of the time its real targets took and the "
        "time the fleet needs to sweep the map once at Vmax, which bounds the suite's "
        "cost).",
        "",
        *report.table_expected(plan, runs),
        "",
        "## Scalability: the paper's planner with more UAVs",
        "",
        f"Scene {Path(plan.scale_scene).stem}, seed 0.",
        "",
        *report.table_scale(plan, runs),
        "",
        "![scalability](scalability.png)",
        "",
    ]
    return "\n".join(parts)


def _machine() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()}, python " \
           f"{platform.python_version()}, numpy {np.__version__}"
