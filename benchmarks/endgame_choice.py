"""How the endgame picks its next lane segment: rollout against the greedy rate, on
held-out scene seeds, by the find-all expected over the truth's target draws.

Run: ``.venv/bin/python -m benchmarks.endgame_choice [--scenes scene1,scene2,scene3,
adversarial] [--seeds 10:13] [--vehicles 1,3] [--rollouts 0,8] [--jobs 2] [--out F]``

For each shipped scene (mission file in ``missions/``), generator seeds base + k for
k in the ``--seeds`` range (the paper suite flies k = 0..2, so 10.. are seeds no
setting was chosen on), every fleet size and every ``endgame_rollout`` value, one
fast-time flight of ``lookahead`` gives the expected find-all over target draws
(gcs.bench.expected): one UAV's path, a fleet's working time. Reported per scene and
fleet: the mean over seeds per setting, each setting's change against the first one,
and on how many seeds it was shorter.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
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

from gcs.bench.expected import scene_strata  # noqa: E402
from gcs.bench.suite import seeded_mission  # noqa: E402
from gcs.mission import load_mission_scene  # noqa: E402
from gcs.sim import fleet_for, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def fly(args: tuple[str, int, int, int]) -> float | None:
    """Expected find-all (path with one vehicle, working time with more) of one case."""
    mission_path, seed_index, vehicles, rollout = args
    m = seeded_mission(mission_path, seed_index)
    scene = load_mission_scene(m)
    spec = m.scene
    truth = scene_strata(spec.generator, spec.seed, spec.params, len(scene.targets_xy_m))
    if truth is None:
        raise SystemExit(f"{mission_path}: a generated scene is needed (its truth is known)")
    r = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                 settings=replace(m.search, planner="lookahead", endgame_rollout=rollout),
                 vehicles=fleet_for(m, scene, vehicles), time_budget_s=m.time_budget_s,
                 dt_s=m.sim.dt_s, seed=m.sim.seed, mission_name=m.name, truth=truth)
    e = r.metrics["expected_find_all"]
    return e["path_m"] if vehicles == 1 else e["time_s"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.endgame_choice")
    ap.add_argument("--scenes", default="scene1,scene2,scene3,adversarial")
    ap.add_argument("--missions-dir", type=Path, default=ROOT / "missions")
    ap.add_argument("--seeds", type=seed_span, default="10:13",
                    help="seed indices first:stop (10:13)")
    ap.add_argument("--vehicles", type=int_list, default="1,3")
    ap.add_argument("--rollouts", type=int_list, default="0,8",
                    help="endgame_rollout values; first: base")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    first, stop = args.seeds.start, args.seeds.stop
    scenes = args.scenes.split(",")
    fleets, rollouts = args.vehicles, args.rollouts
    cases = [(str(args.missions_dir / f"{s}.toml"), k, n, r)
             for s in scenes for n in fleets for k in range(first, stop) for r in rollouts]
    got = {c: np.nan if v is None else v for c, v in fly_all(fly, cases, args.jobs).items()}
    names = [f"rollout {r}" if r > 1 else "greedy (0)" for r in rollouts]
    rows = []
    for s in scenes:
        for n in fleets:
            path = str(args.missions_dir / f"{s}.toml")
            per = np.array([[got[(path, k, n, r)] for r in rollouts]
                            for k in range(first, stop)])  # (seeds, settings)
            base = per[:, 0]
            cells = [f"{np.nanmean(per[:, 0]):.0f}"]
            for j in range(1, len(rollouts)):
                change = np.nanmean(per[:, j]) / np.nanmean(base) - 1.0
                wins = int(np.sum(per[:, j] < base))
                cells.append(f"{np.nanmean(per[:, j]):.0f} ({change:+.1%}, shorter on "
                             f"{wins}/{len(base)})")
            unit = "path m" if n == 1 else "time s"
            rows.append(f"| {s} | {n} | {unit} | " + " | ".join(cells) + " |")
    text = "\n".join([
        "# The endgame's segment choice: rollout against the greedy rate",
        "",
        header(command_line("benchmarks.endgame_choice", argv)),
        f"- held-out scene seeds {first}..{stop - 1} (the paper suite flies 0..2), "
        f"`lookahead`, one run per (scene, seed, fleet, setting), {args.jobs} workers",
        "",
        "Expected find-all over the truth's target draws (one UAV: path; more: working "
        "time), mean over the seeds:",
        "",
        "| scene | UAVs | measure | " + " | ".join(names) + " |",
        "|---" * (len(names) + 3) + "|",
        *rows,
        "",
    ])
    emit(text, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
