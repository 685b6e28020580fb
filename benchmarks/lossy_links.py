"""Working time and total path of a 3-vehicle search against drop rate and latency.

Run: ``.venv/bin/python -m benchmarks.lossy_links [--scenes F,...] [--drops 0,0.2,...]
[--latencies 0,0.2,1] [--seeds N] [--jobs 2] [--out F.md] [--plot F.png]``

Every cell flies ``gcs simulate``'s fast-time simulator (ideal kinematics, the real
Searcher/Planner code) with the seeded link emulator of ``gcs.peers.linkmodel`` on
every directed link: independent loss ``drop_probability`` and a fixed ``latency_s``
(no jitter, bandwidth or range limit). Peer states and the coverage/detection CRDT
summaries both go through it. The peer timeout and extrapolation are the mission
defaults of ``[network]``. All reported metrics are in simulated time, so they do not
depend on the machine's load; only the wall time in the header does. Each cell is
flown with ``--seeds`` emulator seeds (the mission's scene and sim seeds are fixed);
the cells with no loss or total loss are flown once: with no jitter nothing in them
is random.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from benchmarks.machine import header, single_thread

single_thread()

import numpy as np  # noqa: E402

from gcs.clock import perf_timer  # noqa: E402
from gcs.mission import load_mission, load_mission_scene  # noqa: E402
from gcs.mission.network import NetworkSpec  # noqa: E402
from gcs.peers.linkmodel import LinkParams, NetworkModel  # noqa: E402
from gcs.sim import fleet_for, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENES = tuple(str(ROOT / "missions" / f"scene{k}.toml") for k in (1, 2, 3))
N_VEHICLES = 3


@dataclass(frozen=True, kw_only=True)
class Cell:
    mission: str
    drop_probability: float
    latency_s: float
    seed: int


@dataclass(frozen=True, kw_only=True)
class Outcome:
    cell: Cell
    scene: str
    working_time_s: float
    total_path_m: float
    targets_found: int
    targets_total: int
    found_known_by_vehicle: tuple[int, ...]
    messages_sent: int
    messages_delivered: int
    wall_s: float


def network_for(cell: Cell) -> NetworkSpec:
    """The emulated links of one cell: the same parameters on every directed link."""
    link = LinkParams(drop_probability=cell.drop_probability, latency_s=cell.latency_s)
    return NetworkSpec(model=NetworkModel(default=link, seed=cell.seed))


def run_cell(cell: Cell) -> Outcome:
    mission = load_mission(cell.mission)
    scene = load_mission_scene(mission)
    t0 = perf_timer()
    result = simulate(
        grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
        settings=mission.search, vehicles=fleet_for(mission, scene, N_VEHICLES),
        time_budget_s=mission.time_budget_s, dt_s=mission.sim.dt_s, seed=mission.sim.seed,
        mission_name=mission.name, network=network_for(cell),
    )
    m, net = result.metrics, result.metrics["network"]
    known = tuple(net["found_known_by_vehicle"][k] for k in sorted(net["found_known_by_vehicle"]))
    return Outcome(
        cell=cell, scene=mission.name, working_time_s=m["working_time_s"],
        total_path_m=m["total_path_length_m"], targets_found=m["targets_found"],
        targets_total=m["targets_total"], found_known_by_vehicle=known,
        messages_sent=net["messages_sent"], messages_delivered=net["messages_delivered"],
        wall_s=perf_timer() - t0,
    )


def grid_cells(scenes: Sequence[str], drops: Sequence[float], latencies: Sequence[float],
               seeds: int) -> list[Cell]:
    """Every (scene, drop, latency, seed); at drop 1 nothing arrives, so one latency.
    The lossless reference (drop 0, latency 0) is always flown, for the ratios."""
    cells = []
    for mission in scenes:
        if 0.0 not in drops or 0.0 not in latencies:
            cells.append(Cell(mission=mission, drop_probability=0.0, latency_s=0.0, seed=0))
        for drop in drops:
            lats = latencies[:1] if drop >= 1.0 else latencies
            for lat in lats:
                # no loss (and no jitter) or total loss: nothing random, fly once
                n = 1 if drop in (0.0, 1.0) else seeds
                cells += [Cell(mission=mission, drop_probability=drop, latency_s=lat, seed=s)
                          for s in range(n)]
    return cells


def run_all(cells: Sequence[Cell], jobs: int) -> list[Outcome]:
    if jobs <= 1:
        return [run_cell(c) for c in cells]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(run_cell, cells))


@dataclass(frozen=True, kw_only=True)
class Row:
    """One (scene, drop, latency) cell, aggregated over the emulator seeds."""

    scene: str
    drop_probability: float
    latency_s: float
    runs: tuple[Outcome, ...]

    @property
    def working_s(self) -> np.ndarray:
        return np.array([o.working_time_s for o in self.runs])

    @property
    def path_m(self) -> np.ndarray:
        return np.array([o.total_path_m for o in self.runs])

    @property
    def all_found(self) -> bool:
        return all(o.targets_found == o.targets_total for o in self.runs)


def aggregate(outcomes: Sequence[Outcome]) -> list[Row]:
    groups: dict[tuple[str, float, float], list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault((o.scene, o.cell.drop_probability, o.cell.latency_s), []).append(o)
    return [Row(scene=k[0], drop_probability=k[1], latency_s=k[2], runs=tuple(v))
            for k, v in groups.items()]


def lossless(rows: Sequence[Row], scene: str) -> Row | None:
    for r in rows:
        if r.scene == scene and r.drop_probability == 0.0 and r.latency_s == 0.0:
            return r
    return None


def _spread(x: np.ndarray, fmt: str) -> str:
    if len(x) == 1:
        return format(x[0], fmt)
    return f"{x.mean():{fmt}} [{x.min():{fmt}}-{x.max():{fmt}}]"


def _ratio(x: np.ndarray, base: Row | None, attr: str) -> str:
    if base is None:
        return "-"
    return f"{x.mean() / getattr(base, attr).mean():.2f}"


def table(rows: Sequence[Row]) -> list[str]:
    out = ["| scene | drop | latency s | runs | working time s | x lossless | total path m "
           "| x lossless | targets found | delivered/sent |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        base = lossless(rows, r.scene)
        found = sorted({f"{o.targets_found}/{o.targets_total}" for o in r.runs})
        sent = sum(o.messages_sent for o in r.runs)
        got = sum(o.messages_delivered for o in r.runs)
        out.append(
            f"| {r.scene} | {r.drop_probability:g} | {r.latency_s:g} | {len(r.runs)} "
            f"| {_spread(r.working_s, '.1f')} | {_ratio(r.working_s, base, 'working_s')} "
            f"| {_spread(r.path_m, '.0f')} | {_ratio(r.path_m, base, 'path_m')} "
            f"| {', '.join(found)} | {got / max(sent, 1):.2f} |"
        )
    return out


def checks(rows: Sequence[Row]) -> list[str]:
    """The issue's two acceptance questions, answered from the measurements."""
    out = []
    for scene in sorted({r.scene for r in rows}):
        base = lossless(rows, scene)
        for r in rows:
            if r.scene != scene:
                continue
            if r.drop_probability >= 1.0:
                known = sorted({o.found_known_by_vehicle for o in r.runs})
                out.append(f"- {scene}, 100% loss: every target found by the team in "
                           f"{sum(o.targets_found == o.targets_total for o in r.runs)}/"
                           f"{len(r.runs)} runs; targets each vehicle knows (its own "
                           f"detections only): {'; '.join(map(str, known))}")
            if r.drop_probability == 0.5 and r.latency_s == 0.2 and base is not None:
                q = r.working_s / base.working_s.mean()
                out.append(f"- {scene}, 50% drop + 0.2 s: working time x{q.mean():.2f} of "
                           f"lossless (runs {', '.join(f'{v:.2f}' for v in q)}); within "
                           f"1.25x: {'yes' if q.mean() <= 1.25 else 'no'} on the mean, "
                           f"{int((q <= 1.25).sum())}/{len(q)} runs")
    return out


def plot(rows: Sequence[Row], path: Path) -> None:
    """Working time against drop rate, one line per latency, one panel per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = sorted({r.scene for r in rows})
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        mine = [r for r in rows if r.scene == scene]
        full = [r for r in mine if r.drop_probability >= 1.0]
        for lat in sorted({r.latency_s for r in mine}):
            line = sorted((r for r in mine if r.latency_s == lat and r.drop_probability < 1.0),
                          key=lambda r: r.drop_probability)
            line += full  # at 100% loss latency does not matter: one shared point
            xs = [r.drop_probability for r in line]
            ys = [r.working_s.mean() for r in line]
            lo = [r.working_s.mean() - r.working_s.min() for r in line]
            hi = [r.working_s.max() - r.working_s.mean() for r in line]
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=f"latency {lat:g} s")
        ax.set_title(scene)
        ax.set_xlabel("drop probability")
        ax.set_ylabel("working time (s, simulated)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _floats(text: str) -> list[float]:
    return [float(s) for s in text.split(",") if s]


def report(rows: Sequence[Row], outcomes: Sequence[Outcome], command: str,
           wall_s: float, jobs: int) -> str:
    return "\n".join([
        "# Lossy links: 3-vehicle search against drop rate and latency (fast time)",
        "",
        header(command),
        f"- {len(outcomes)} runs in {len(rows)} cells, {jobs} worker process(es), "
        f"{wall_s:.0f} s wall (shared machine; the metrics below are simulated time)",
        "- each cell: mean [min-max] over its emulator seeds; ratios are of the means",
        "",
        *table(rows),
        "",
        *checks(rows),
        "",
    ])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=",".join(SCENES), help="mission files, comma-separated")
    ap.add_argument("--drops", default="0,0.2,0.5,0.8,1")
    ap.add_argument("--latencies", default="0,0.2,1")
    ap.add_argument("--seeds", type=int, default=3, help="emulator seeds per lossy cell")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--out", type=Path, help="write the markdown results here")
    ap.add_argument("--plot", type=Path, help="write a PNG of working time vs drop rate")
    args = ap.parse_args(argv)
    cells = grid_cells([s for s in args.scenes.split(",") if s], _floats(args.drops),
                       _floats(args.latencies), args.seeds)
    t0 = perf_timer()
    outcomes = run_all(cells, args.jobs)
    rows = aggregate(outcomes)
    flags = argv if argv is not None else sys.argv[1:]
    text = report(rows, outcomes, ("python -m benchmarks.lossy_links " + " ".join(flags)).strip(),
                  perf_timer() - t0, args.jobs)
    if args.plot:
        plot(rows, args.plot)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
