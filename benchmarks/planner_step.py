"""Planner step latency and memory on 200x200, 1000x1000 and 3000x3000 cell maps.

Run: ``.venv/bin/python -m benchmarks.planner_step [--steps N] [--sizes 200,1000,3000]
[--planners lookahead,lookahead-paper] [--out F.md] [--plot F.png]``

Two planners: ``lookahead`` (the product: the paper's tree, then the endgame sweep
once it pays more) and ``lookahead-paper`` (the tree at every step, as in the paper),
so the tree's cost is measured on every map size even where the product sweeps.
Each (size, planner) runs in a fresh process, whose peak RSS is reported: the
planner, its belief and caches, and the interpreter with numpy and scipy.

The planner flies a real search: after each step the vehicle follows the
planned trajectory for one replanning period and its footprint clears the
belief, so later steps see the fragmented belief of a mission in progress.
Three vehicles share the map (the Voronoi partition is real); the timed
vehicle is number 1. Paper parameters (see gcs.planner.config). One process,
BLAS pinned to one thread, so the numbers are for one core.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

from benchmarks.machine import command_line, emit, header, single_thread

single_thread()

import numpy as np  # noqa: E402

from gcs.clock import perf_timer  # noqa: E402
from gcs.mission.generators import generate_scene  # noqa: E402
from gcs.planner.base import VehicleState  # noqa: E402
from gcs.planner.belief import Belief  # noqa: E402
from gcs.planner.config import SearchSettings  # noqa: E402
from gcs.planner.paper import LookaheadPlanner  # noqa: E402

DT_S = 0.2
_PARTS = ("lookahead tree (all)", "ray gains", "footprint sweeps", "trajectory QP")


def run_size(cells: int, steps: int, seed: int = 1,
             planner: str = "lookahead") -> dict[str, float]:
    scene = generate_scene(
        "blobs", seed, {"width_m": float(cells), "height_m": float(cells), "cell_m": 1.0,
                        "n_blobs": 6, "n_targets": 10},
    )
    settings = SearchSettings()
    if planner == "lookahead-paper":
        settings = replace(settings, endgame="off")
    elif planner != "lookahead":
        raise ValueError(f"planner: expected lookahead or lookahead-paper, got {planner!r}")
    grid = scene.grid
    belief = Belief(grid, scene.prior)
    planner = LookaheadPlanner(grid, settings, vehicle_id=1)
    peers = {2: np.array([0.8 * cells, 0.3 * cells]), 3: np.array([0.5 * cells, 0.85 * cells])}
    p, v, a = np.array([0.3 * cells, 0.3 * cells]), np.zeros(2), np.zeros(2)
    times, modes = [], {}
    t = 0.0
    for _ in range(steps):
        state = VehicleState(id=1, t_s=t, p_xy_m=p, v_xy_mps=v, a_xy_mps2=a)
        t0 = perf_timer()
        plan = planner.step(t, state, peers, belief)
        times.append(perf_timer() - t0)
        modes[plan.mode] = modes.get(plan.mode, 0) + 1
        for _k in range(int(round(settings.step_s / DT_S))):
            t += DT_S
            p, v, a = plan.trajectory.sample(t)
            belief.observe(p[0], p[1], settings.sensor_side_m)
    ms = np.asarray(times) * 1e3
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return {"p50": p50, "p95": p95, "p99": p99, "max": ms.max(), "n": len(ms), "modes": modes,
            "ms": ms.tolist()}


def breakdown(cells: int, steps: int, planner: str = "lookahead") -> dict[str, float]:
    """Mean ms per step spent in the planner's parts, from a second, instrumented run."""
    import gcs.planner.lookahead as lookahead
    import gcs.planner.paper as paper
    import gcs.planner.rays as rays

    spent: dict[str, float] = {}
    patches = [
        (rays.RayCaster, "gains", "ray gains"),
        (lookahead._Window, "edge_boxes", "footprint sweeps"),
        (paper, "expand_tree", "lookahead tree (all)"),
        (paper, "plan_trajectory", "trajectory QP"),
    ]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]

    def timed(fn, label):
        def inner(*a, **k):
            t0 = perf_timer()
            try:
                return fn(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + perf_timer() - t0

        return inner

    for obj, name, label in patches:
        setattr(obj, name, timed(getattr(obj, name), label))
    try:
        run_size(cells, steps, planner=planner)
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)
    return {k: v / steps * 1e3 for k, v in spent.items()}


def _child(cells: int, planner: str, steps: int) -> dict:
    """One (size, planner) measured in this process: latency, breakdown, peak RSS."""
    r = run_size(cells, steps, planner=planner)
    r["parts"] = breakdown(cells, steps, planner=planner)
    r["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in r.items()}


def measure(cells: int, planner: str, steps: int) -> dict:
    """``_child`` in a fresh interpreter, so its peak RSS is its own."""
    out = subprocess.run([sys.executable, "-m", "benchmarks.planner_step", "--child",
                          json.dumps([cells, planner, steps])],
                         capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    return json.loads(out.stdout.strip().splitlines()[-1])


GOALS_P99_MS = {200: 5.0, 1000: 30.0}


def plot(results: list[tuple[int, str, dict]], path: Path) -> None:
    """Each (map, planner)'s step latencies as a distribution (share of steps at or under
    a latency, log scale), with the p99 goals marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colours = {n: c for n, c in zip(sorted({n for n, _, _ in results}),
                                    ("tab:blue", "tab:orange", "tab:green", "tab:red"),
                                    strict=False)}
    for n, planner, r in results:
        ms = np.sort(np.asarray(r["ms"]))
        share = np.arange(1, len(ms) + 1) / len(ms)
        ax.step(ms, share, where="post", color=colours.get(n), lw=1.6,
                ls="-" if planner == "lookahead" else "--", label=f"{n}x{n} {planner}")
    for n, goal in GOALS_P99_MS.items():
        if n in colours:
            ax.axvline(goal, color=colours[n], lw=0.8, ls=":")
            ax.text(goal, 0.35, f" p99 goal {n}x{n}", color=colours[n], fontsize=7,
                    rotation=90, va="bottom")
    ax.axhline(0.99, color="grey", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("planner step (ms, one core)")
    ax.set_ylabel("share of steps at or under")
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--sizes", default="200,1000,3000")
    ap.add_argument("--planners", default="lookahead,lookahead-paper")
    ap.add_argument("--out", type=Path, help="write the markdown results here")
    ap.add_argument("--plot", type=Path, help="write the latency distributions here (PNG)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(*json.loads(args.child))))
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    planners = args.planners.split(",")
    rows, parts, results = [], [], []
    for n in sizes:
        for planner in planners:
            r = measure(n, planner, args.steps)
            results.append((n, planner, r))
            goal = GOALS_P99_MS.get(n)
            verdict = "" if goal is None else (
                f"{'met' if r['p99'] <= goal else 'missed'} (<= {goal:g})")
            rows.append(
                f"| {n}x{n} | {planner} | {r['n']} | {r['p50']:.2f} | {r['p95']:.2f} "
                f"| {r['p99']:.2f} | {r['max']:.2f} | {verdict} | {r['rss_mb']:.0f} "
                f"| {', '.join(f'{k} {v}' for k, v in sorted(r['modes'].items()))} |")
            print(rows[-1], flush=True)
            b = r["parts"]
            parts.append(f"| {n}x{n} | {planner} | "
                         + " | ".join(f"{b.get(k, 0.0):.2f}" for k in _PARTS) + " |")
    cmd = command_line("benchmarks.planner_step", argv)
    text = "\n".join(
        [
            "# Planner step latency and memory (one core)",
            "",
            header(cmd.strip()),
            "",
            "p99 goals on one core: 5 ms at 200x200, 30 ms at 1000x1000. Peak RSS is the",
            "whole measuring process (interpreter, numpy, scipy, the planner and its belief).",
            "",
            "| map (cells, 1 m) | planner | steps | p50 ms | p95 ms | p99 ms | max ms "
            "| p99 goal | peak RSS MB | plan modes |",
            "|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Where a step's time goes (mean ms per step, from a second run with each part",
            "timed; the tree includes its ray gains and sweeps):",
            "",
            "| map | planner | " + " | ".join(_PARTS) + " |",
            "|---" * (len(_PARTS) + 2) + "|",
            *parts,
            "",
        ]
    )
    emit(text, args.out)
    if args.plot is not None:
        plot(results, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
