"""Real-target find-all on fresh scene seeds: does a 3-seed ranking hold on 40 more?

Run: ``.venv/bin/python -m benchmarks.find_all_seeds [--scenes scene1,scene2,scene3,
rough,adversarial] [--seeds 20:60] [--vehicles 1,3] [--planners lookahead,zigzag]
[--extra scene3:1:manjanna,...] [--jobs 2] [--out F]``

The paper suite flies scene seeds 0..2, and a run's find-all depends on where its
10-20 targets fell: one target left in a last remnant moves a 3-seed mean by a third.
This flies each (scene, fleet, planner) on the generator seeds base + k for k in
``--seeds`` (20.. are seeds no setting was chosen or looked at on), exactly as the
suite does (``gcs.bench.suite.run_case``: same missions, limits and time budget), and
reports per scene and fleet the real-target find-all (one UAV: path; more: working
time) as mean ± std over the seeds where every target was found [k/n], the same
run's expectation over target draws (gcs.bench.expected), and for each other planner
how many seeds `lookahead` needed less (a seed where the other did not find every
target counts as ours). ``--extra`` adds a planner to one (scene, fleet) only, for a
baseline that beat `lookahead` there in the suite and is too slow to fly everywhere.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks.machine import (
    command_line,
    emit,
    fly_all,
    header,
    int_list,
    seed_span,
    single_thread,
)

single_thread()

import numpy as np  # noqa: E402

from gcs.bench.suite import Case, run_case  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OURS = "lookahead"


def measure(case: Case) -> tuple[float, float]:
    """(real find-all or NaN if a target was missed, expected find-all or NaN)."""
    m = run_case(case)["metrics"]
    key = "total_path_length_m" if case.vehicles == 1 else "working_time_s"
    real = m[key] if m["targets_found"] == m["targets_total"] else np.nan
    e = m.get("expected_find_all") or {}
    expected = e.get("path_m" if case.vehicles == 1 else "time_s")
    return real, np.nan if expected is None else expected


def parse_extra(text: str) -> list[tuple[str, int, str]]:
    out = []
    for item in filter(None, text.split(",")):
        try:
            scene, n, planner = item.split(":")
            out.append((scene, int(n), planner))
        except ValueError:
            raise SystemExit(f"--extra: expected scene:vehicles:planner, got {item!r}") \
                from None
    return out


def _mean_std(xs: np.ndarray, *, counted: bool = True) -> str:
    """Mean ± std over the finite values, with [finite/all] if ``counted``."""
    ok = xs[np.isfinite(xs)]
    count = f" [{len(ok)}/{len(xs)}]" if counted else ""
    if len(ok) == 0:
        return f"—{count}"
    spread = f" ± {np.std(ok):.0f}" if len(ok) > 1 else ""
    return f"{np.mean(ok):.0f}{spread}{count}"


def _paired_difference(d: np.ndarray) -> str:
    """Mean ± standard error of per-seed differences (— if fewer than two)."""
    if len(d) < 2:
        return "—"
    return f"{np.mean(d):+.0f} ± {np.std(d, ddof=1) / np.sqrt(len(d)):.0f}"


def case_of(missions_dir: Path, scene: str, vehicles: int, planner: str, seed: int) -> Case:
    """The suite's case for one (scene, fleet, planner, seed)."""
    return Case(table="single" if vehicles == 1 else "multi",
                mission=str(missions_dir / f"{scene}.toml"), planner=planner,
                vehicles=vehicles, seed=seed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.find_all_seeds")
    ap.add_argument("--scenes", default="scene1,scene2,scene3,rough,adversarial")
    ap.add_argument("--missions-dir", type=Path, default=ROOT / "missions")
    ap.add_argument("--seeds", type=seed_span, default="20:60",
                    help="seed indices first:stop (20:60)")
    ap.add_argument("--vehicles", type=int_list, default="1,3")
    ap.add_argument("--planners", default=f"{OURS},zigzag", help=f"first must be {OURS}")
    ap.add_argument("--extra", default="", help="scene:vehicles:planner,... (one cell each)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    seeds = args.seeds
    first, stop = seeds.start, seeds.stop
    scenes = args.scenes.split(",")
    fleets = args.vehicles
    planners = args.planners.split(",")
    if planners[0] != OURS:
        raise SystemExit(f"--planners: the first must be {OURS}, got {planners[0]!r}")
    cells = {(s, n): list(planners) for s in scenes for n in fleets}
    for s, n, p in parse_extra(args.extra):
        if (s, n) not in cells:
            raise SystemExit(f"--extra: {s}:{n} is not among --scenes x --vehicles")
        cells[(s, n)].append(p)
    cases = [case_of(args.missions_dir, s, n, p, k)
             for (s, n), ps in cells.items() for p in ps for k in seeds]
    got = fly_all(measure, cases, args.jobs)
    rows = []
    for (s, n), ps in cells.items():
        def per(p: str, which: int, s=s, n=n) -> np.ndarray:
            return np.array([got[case_of(args.missions_dir, s, n, p, k)][which]
                             for k in seeds])
        ours = per(OURS, 0)
        for p in ps:
            real, expected = per(p, 0), per(p, 1)
            if p == OURS:
                wins = ""
            else:
                shorter = np.where(np.isfinite(real), ours < real, np.isfinite(ours))
                wins = f"{int(shorter.sum())}/{len(seeds)}"
            both = np.isfinite(ours) & np.isfinite(real)  # paired: the seeds both found all
            ratio = ours[both].mean() / real[both].mean() if both.any() else np.nan
            diff = "" if p == OURS else _paired_difference(ours[both] - real[both])
            unit = "path m" if n == 1 else "time s"
            name = f"**{p}**" if p == OURS else p
            rows.append(f"| {s} | {n} | {unit} | {name} | {_mean_std(real)} | "
                        f"{'' if p == OURS else f'{ratio:.2f} ({int(both.sum())})'} | {diff} | "
                        f"{wins} | "
                        f"{_mean_std(expected, counted=False)} |")
    text = "\n".join([
        "# Real-target find-all on fresh scene seeds",
        "",
        header(command_line("benchmarks.find_all_seeds", argv)),
        f"- scene seeds {first}..{stop - 1} (the paper suite flies 0..2; no setting was "
        f"chosen on these), one run per (scene, fleet, planner, seed) as in `gcs bench "
        f"--suite paper`, {args.jobs} workers",
        "",
        "Find-all with the scene's real targets (one UAV: path; more: working time), mean "
        "± std over the seeds where every target was found [k/n]; `lookahead`'s mean over "
        "the other's on the (count of) seeds where both found every target (below 1: ours "
        "is shorter); ours minus the other's on the same seeds, mean ± its standard error "
        "(below 0: ours is shorter; more than two standard errors from 0 is unlikely to be "
        "the luck of the target draws); on how many seeds ours was shorter (a "
        "seed where the other missed a target counts as ours); and the same runs' "
        "find-all expected over the truth's target draws, mean ± std over the seeds:",
        "",
        "| scene | UAVs | measure | planner | real find-all | ours / this | ours − this "
        "| ours shorter on | expected find-all |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
