"""``gcs bench --suite paper``: every method on the same scenes, seeds and limits.

Runs are independent fast-time simulations (gcs.sim), spread over worker
processes. For seed k a scene made by a generator is regenerated with
generator seed ``base + k`` (new terrain, prior and targets); a scene read
from a file is the same for every seed. Each run's metrics use the schema of
gcs.metrics and are written to ``OUT/runs/``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from gcs.bench.expected import scene_strata
from gcs.clock import perf_timer
from gcs.mission import Mission, load_mission, load_mission_scene

PAPER_SCENES = (
    "missions/scene1.toml", "missions/scene2.toml", "missions/scene3.toml",
    # beyond the paper: a poorer prior, and one that is wrong about part of the truth
    "missions/rough.toml", "missions/adversarial.toml",
)
SINGLE_METHODS = (
    "zigzag", "spiral", "global-max", "local-max", "heuristic-local-max",
    "voronoi-global-max", "voronoi-hlm", "yao", "manjanna", "lookahead-paper", "lookahead",
)
MULTI_METHODS = (
    "zigzag", "yao", "manjanna", "voronoi-global-max", "voronoi-hlm", "lookahead-paper",
    "lookahead",
)
FLEET_SIZES = (1, 2, 3, 4, 6, 8, 12, 16)
QUICK_FLEET_SIZES = (1, 2, 3)


@dataclass(frozen=True, kw_only=True)
class Case:
    """One simulated run of the suite."""

    table: str  # "single", "multi" or "scale"
    mission: str
    planner: str
    vehicles: int
    seed: int  # index of the seed, 0..seeds-1

    @property
    def name(self) -> str:
        scene = Path(self.mission).stem
        return f"{self.table}_{scene}_{self.planner}_n{self.vehicles}_s{self.seed}"


@dataclass(frozen=True, kw_only=True)
class SuitePlan:
    scenes: tuple[str, ...]
    seeds: int
    single: tuple[str, ...]
    multi: tuple[str, ...]
    fleet_sizes: tuple[int, ...]
    scale_scene: str
    multi_vehicles: int = 3

    def cases(self) -> list[Case]:
        out = [
            Case(table="single", mission=m, planner=p, vehicles=1, seed=k)
            for m in self.scenes for k in range(self.seeds) for p in self.single
        ]
        out += [
            Case(table="multi", mission=m, planner=p, vehicles=self.multi_vehicles, seed=k)
            for m in self.scenes for k in range(self.seeds) for p in self.multi
        ]
        out += [
            Case(table="scale", mission=self.scale_scene, planner="lookahead", vehicles=n, seed=0)
            for n in self.fleet_sizes
        ]
        return out


def paper_plan(*, seeds: int, quick: bool, scenes: Sequence[str] | None = None) -> SuitePlan:
    chosen = tuple(scenes) if scenes else PAPER_SCENES
    return SuitePlan(
        scenes=chosen,
        seeds=1 if quick else seeds,
        single=SINGLE_METHODS,
        multi=MULTI_METHODS,
        fleet_sizes=QUICK_FLEET_SIZES if quick else FLEET_SIZES,
        scale_scene=chosen[min(1, len(chosen) - 1)],
    )


def seeded_mission(path: str, seed_index: int) -> Mission:
    """The mission with its generator seed advanced by ``seed_index``."""
    mission = load_mission(path)
    if mission.scene.generator is None:
        return mission
    scene = replace(mission.scene, seed=mission.scene.seed + seed_index)
    return replace(mission, scene=scene)


def run_case(case: Case) -> dict:
    """Fly one case; returns {"case", "scene_seed", "metrics"}."""
    from gcs.sim import fleet_for, simulate

    mission = seeded_mission(case.mission, case.seed)
    scene = load_mission_scene(mission)
    vehicles = fleet_for(mission, scene, case.vehicles)
    settings = replace(mission.search, planner=case.planner)
    spec = mission.scene
    truth = None if settings.detection_probability < 1.0 else scene_strata(
        spec.generator, spec.seed, spec.params, len(scene.targets_xy_m))
    result = simulate(
        grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
        settings=settings, vehicles=vehicles, time_budget_s=mission.time_budget_s,
        dt_s=mission.sim.dt_s, seed=mission.sim.seed, mission_name=mission.name,
        timer=perf_timer, truth=truth,
    )
    return {"case": asdict(case), "scene_seed": mission.scene.seed, "metrics": result.metrics}


def run_cases(
    cases: Sequence[Case],
    out_dir: Path,
    *,
    jobs: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[dict]:
    """Run every case (in ``jobs`` processes), write each run's JSON, return them in order."""
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    jobs = jobs or os.cpu_count() or 1
    results: list[dict | None] = [None] * len(cases)
    order = sorted(range(len(cases)), key=lambda i: _cost_hint(cases[i]), reverse=True)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_case, cases[i]): i for i in order}
        for done, fut in enumerate(as_completed(futures), start=1):
            i = futures[fut]
            results[i] = fut.result()
            (runs_dir / f"{cases[i].name}.json").write_text(json.dumps(results[i], indent=1))
            if progress is not None:
                progress(done, len(cases), cases[i].name)
    return [r for r in results if r is not None]


def _cost_hint(case: Case) -> float:
    """Longest first keeps both workers busy to the end."""
    slow = {"zigzag": 3.0, "spiral": 3.0, "local-max": 2.0}
    return case.vehicles * 0.5 + slow.get(case.planner, 1.0) + (case.table == "scale") * 4
